"""Contact readout: the force the object exerts on each body, and which bodies touch the floor.

Both come from MuJoCo contact sensors declared in the model (``zerohoi_env.sim.model``): one
``netforce`` sensor per body for the object's push on it, one ``found`` sensor per body for the
floor. MuJoCo reduces the contacts in C after each constraint solve, so reading them is one slice
of ``data.sensordata``: no Python loop over contacts, no per-contact arrays. The values belong to
the last physics substep of a policy step (sensors are evaluated before each integration), like
every other kinematic quantity the env reads. ``tests/zerohoi_env/sim/test_model.py`` checks them
against a loop over ``mj_contactForce``.
"""

from __future__ import annotations

import numpy as np

from zerohoi_env.skeleton import NUM_BODIES


def object_forces(sim, data) -> np.ndarray:
    """(24, 3) world force (N) of the object on each body: a view into ``data.sensordata``."""
    adr = sim.object_force_adr
    return data.sensordata[adr : adr + 3 * NUM_BODIES].reshape(NUM_BODIES, 3)


def floor_contacts(sim, data) -> np.ndarray:
    """(24,) bool: which bodies touch the floor."""
    adr = sim.floor_found_adr
    return data.sensordata[adr : adr + NUM_BODIES] > 0.0
