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


def object_forces_and_floor(data, geom_slot: np.ndarray, forces_out: np.ndarray, floor_out: np.ndarray) -> None:
    """Fill ``forces_out`` (24, 3) with the world force (N) the object exerts on each body and
    ``floor_out`` (24,) with whether each body touches the floor, from the current contacts."""
    forces_out[:] = 0.0
    floor_out[:] = False
    ncon = data.ncon
    if ncon == 0:
        return
    con = data.contact
    slots = geom_slot[con.geom]
    s1, s2 = slots[:, 0], slots[:, 1]
    human1, human2 = s1 < NUM_BODIES, s2 < NUM_BODIES
    floor_bodies = np.concatenate([s1[human1 & (s2 == FLOOR_SLOT)], s2[human2 & (s1 == FLOOR_SLOT)]])
    floor_out[floor_bodies] = True
    obj_first = (s1 == OBJECT_SLOT) & human2
    obj_second = (s2 == OBJECT_SLOT) & human1
    pick = np.flatnonzero((obj_first | obj_second) & (con.efc_address >= 0))
    if pick.size == 0:
        return
    local = data.efc_force[con.efc_address[pick, None] + _FORCE_ROWS]
    world = np.einsum("ci,cij->cj", local, con.frame[pick].reshape(-1, 3, 3))
    # Object as geom1: the force acts on the body (geom2) as is; object as geom2: the body (geom1)
    # feels the reaction.
    first = obj_first[pick]
    sign = np.where(first, 1.0, -1.0)
    bodies = np.where(first, s2[pick], s1[pick])
    np.add.at(forces_out, bodies, world * sign[:, None])
