"""Vectorised contact readout: the force the object exerts on each body, and floor contacts.

MuJoCo keeps contacts in ``data.contact`` and their constraint forces in ``data.efc_force``. With
elliptic cones (the model's choice) and condim 3 each contact owns three consecutive rows from
``efc_address``: the contact-frame force (normal, tangent1, tangent2), what ``mj_contactForce``
returns. The frame's rows are (normal, tangent1, tangent2) in world
coordinates and the normal points from geom1 to geom2, so the force is the push of geom1 on
geom2. Everything below is numpy over all contacts at once: no Python loop per contact.
"""

from __future__ import annotations

import numpy as np

from zerohoi_env.sim.model import FLOOR_SLOT, OBJECT_SLOT
from zerohoi_env.skeleton import NUM_BODIES

_FORCE_ROWS = np.arange(3)


def object_forces(data, geom_slot: np.ndarray, out: np.ndarray) -> None:
    """Fill ``out`` (24, 3) with the world force (N) the object exerts on each body."""
    out[:] = 0.0
    if data.ncon == 0:
        return
    con = data.contact
    slots = geom_slot[con.geom]
    is_obj = slots == OBJECT_SLOT
    pick = np.flatnonzero(is_obj[:, 0] | is_obj[:, 1])
    if pick.size == 0:
        return
    # The object's hulls share one body, so exactly one side of each picked contact is the object.
    other = slots[pick].sum(axis=1) - OBJECT_SLOT
    keep = other < NUM_BODIES
    pick, other = pick[keep], other[keep]
    if pick.size == 0:
        return
    local = data.efc_force[con.efc_address[pick, None] + _FORCE_ROWS]
    world = np.einsum("ci,cij->cj", local, con.frame[pick].reshape(-1, 3, 3))
    # Object as geom1: the force acts on the body (geom2) as is; object as geom2: the body (geom1)
    # feels the reaction.
    world[~is_obj[pick, 0]] *= -1.0
    np.add.at(out, other, world)


def floor_contacts(data, geom_slot: np.ndarray) -> np.ndarray:
    """(24,) bool: which bodies touch the floor now."""
    touching = np.zeros(NUM_BODIES, dtype=bool)
    if data.ncon == 0:
        return touching
    slots = geom_slot[data.contact.geom]
    on_floor = slots[(slots == FLOOR_SLOT).any(axis=1)]
    bodies = on_floor.min(axis=1)  # the other side (a body index < 24, or the object's slot 24)
    touching[bodies[bodies < NUM_BODIES]] = True
    return touching
