"""Constants of the tracking env, apart from its behaviour: what both ``track.py`` (the Gymnasium
env) and ``kernel.py`` (its compiled post-step) read. Changing one of them changes observation,
reward or termination, and so bumps the env id's version (:mod:`zerohoi_env.envs.registration`)."""

from __future__ import annotations

import numpy as np

from zerohoi_env.sim.model import NUM_HINGES
from zerohoi_env.skeleton import BODY_INDEX, FOOT_JOINTS, HEAD, L_HAND, L_WRIST, NUM_BODIES, R_HAND, R_WRIST

ACTION_MODES = ("residual", "absolute")

KEY_BODIES = np.array([L_HAND, R_HAND, BODY_INDEX["L_Ankle"], BODY_INDEX["R_Ankle"], HEAD])
"""Bodies whose pelvis-relative positions the observation carries."""
HAND_BODIES = np.array([[L_WRIST, L_HAND], [R_WRIST, R_HAND]])
"""The bodies whose object contact forces make each hand's force (left row, right row)."""
FOOT_BODIES = np.array(FOOT_JOINTS)
NON_FOOT_BODIES = np.setdiff1d(np.arange(NUM_BODIES), FOOT_BODIES)
"""Bodies that end the episode ("fall") when low and touching the floor."""


def obs_layout(num_actuated: int = NUM_HINGES) -> tuple[tuple[str, int], ...]:
    """(name, size) of the observation slices in order (the table is in ``HOITrackEnv``'s
    docstring) for a body with ``num_actuated`` PD hinges: 69, or 111 with the articulated hands,
    whose 42 finger hinges follow the body's in the joint blocks. ``kernel.observe`` assembles the
    vector in this order."""
    return (
        ("root_height", 1),
        ("root_rot6d", 6),
        ("object_rot6d", 6),
        ("root_linvel", 3),
        ("object_linvel", 3),
        ("root_angvel", 3),
        ("object_angvel", 3),
        ("key_body_pos", 3 * len(KEY_BODIES)),
        ("object_pos", 3),
        ("hand_contact_force", 6),
        ("target_body_pos", 3 * NUM_BODIES),
        ("target_object_pos", 3),
        ("joint_angles", num_actuated),
        ("joint_vel", num_actuated),
        ("target_joint_angles", num_actuated),
        ("target_root_rot6d", 6),
        ("target_object_rot6d", 6),
        ("progress", 1),
    )


def obs_slices(layout: tuple[tuple[str, int], ...]) -> dict[str, slice]:
    """Each slice name of ``layout`` -> its slice of the observation vector."""
    out, start = {}, 0
    for name, size in layout:
        out[name] = slice(start, start + size)
        start += size
    return out


OBS_LAYOUT = obs_layout()
"""The v0 ids' observation layout (the 69-hinge rigid-hand body); v1's is ``obs_layout(111)``."""
OBS_SLICES = obs_slices(OBS_LAYOUT)
OBS_SIZE = sum(size for _, size in OBS_LAYOUT)

# Status codes of kernel.post_step.
UNSTABLE, RUNNING, FALL, BODY_DEVIATION, OBJECT_DEVIATION = -1, 0, 1, 2, 3
TERMINATIONS: dict[int, str] = {
    UNSTABLE: "unstable",
    FALL: "fall",
    BODY_DEVIATION: "body_deviation",
    OBJECT_DEVIATION: "object_deviation",
}
"""``info["termination"]`` for each terminating status code ("" while running)."""
