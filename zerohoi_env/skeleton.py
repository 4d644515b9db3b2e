"""The 24-body humanoid skeleton: names, parents, rest offsets and batched forward kinematics.

Conventions (the whole project uses them): metres, world z up, the zero pose faces +x with +y to
the body's left, arms out sideways (a T-pose). Bodies and joints are in the SMPL 24-joint order,
named as physics humanoids name them, so CHOIS (24 joints), HOI-Diff (the first 22) and AMASS-style
data line up without re-indexing.

The rest offsets are our own rounded, left-right symmetrised numbers for an average adult (about
1.70 m tall), chosen from public physics-humanoid files of the SMPL tree. The hand points 22/23
sit 8.6 cm beyond the wrists, at the base of the middle finger, where CHOIS puts its hand joints,
so that contact metrics compare with its numbers.
"""

from __future__ import annotations

import numpy as np

from zerohoi_env import rotations as rot

BODY_NAMES: tuple[str, ...] = (
    "Pelvis",
    "L_Hip",
    "R_Hip",
    "Torso",
    "L_Knee",
    "R_Knee",
    "Spine",
    "L_Ankle",
    "R_Ankle",
    "Chest",
    "L_Toe",
    "R_Toe",
    "Neck",
    "L_Thorax",
    "R_Thorax",
    "Head",
    "L_Shoulder",
    "R_Shoulder",
    "L_Elbow",
    "R_Elbow",
    "L_Wrist",
    "R_Wrist",
    "L_Hand",
    "R_Hand",
)
NUM_BODIES = len(BODY_NAMES)
BODY_INDEX: dict[str, int] = {name: i for i, name in enumerate(BODY_NAMES)}

PARENTS = np.array([-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19, 20, 21])

PELVIS, L_ANKLE, R_ANKLE, L_TOE, R_TOE, HEAD = 0, 7, 8, 10, 11, 15
L_ELBOW, R_ELBOW, L_WRIST, R_WRIST, L_HAND, R_HAND = 18, 19, 20, 21, 22, 23
FOOT_JOINTS = (L_ANKLE, R_ANKLE, L_TOE, R_TOE)
HAND_JOINTS = (L_HAND, R_HAND)

# Parent-relative joint positions in the zero pose, metres (x forward, y left, z up).
REST_OFFSETS = np.array(
    [
        [0.000, 0.000, 0.000],  # Pelvis (root; its offset is the root position)
        [-0.006, 0.069, -0.091],  # L_Hip
        [-0.006, -0.069, -0.091],  # R_Hip
        [-0.027, 0.000, 0.109],  # Torso
        [-0.007, 0.036, -0.379],  # L_Knee
        [-0.007, -0.036, -0.379],  # R_Knee
        [0.001, 0.000, 0.135],  # Spine
        [-0.043, -0.015, -0.398],  # L_Ankle
        [-0.043, 0.015, -0.398],  # R_Ankle
        [0.025, 0.000, 0.053],  # Chest
        [0.121, 0.026, -0.052],  # L_Toe
        [0.121, -0.026, -0.052],  # R_Toe
        [-0.043, 0.000, 0.214],  # Neck
        [-0.036, 0.080, 0.120],  # L_Thorax
        [-0.036, -0.080, 0.120],  # R_Thorax
        [0.051, 0.000, 0.065],  # Head
        [-0.009, 0.094, 0.032],  # L_Shoulder
        [-0.009, -0.094, 0.032],  # R_Shoulder
        [-0.024, 0.257, -0.013],  # L_Elbow
        [-0.024, -0.257, -0.013],  # R_Elbow
        [-0.003, 0.252, 0.008],  # L_Wrist
        [-0.003, -0.252, 0.008],  # R_Wrist
        [-0.013, 0.084, -0.007],  # L_Hand
        [-0.013, -0.084, -0.007],  # R_Hand
    ]
)

ANKLE_HEIGHT_M = 0.08
"""Height of the ankle joints above the floor when standing (the sole is this far below)."""

STANDING_ROOT_HEIGHT_M = float(ANKLE_HEIGHT_M - (REST_OFFSETS[1, 2] + REST_OFFSETS[4, 2] + REST_OFFSETS[7, 2]))
"""Pelvis height of the zero pose with the soles on the floor (0.948 m)."""

CHILDREN: tuple[tuple[int, ...], ...] = tuple(tuple(int(c) for c in np.flatnonzero(PARENTS == b)) for b in range(NUM_BODIES))

LABEL_PARTS: tuple[str, ...] = (
    "Pelvis",
    "L_Knee",
    "L_Ankle",
    "L_Toe",
    "R_Knee",
    "R_Ankle",
    "R_Toe",
    "Torso",
    "Chest",
    "Neck",
    "Head",
    "L_Shoulder",
    "L_Elbow",
    "L_Wrist",
    "R_Shoulder",
    "R_Elbow",
    "R_Wrist",
)
"""The 17 body parts the source paper's contact labels name (appendix, 'Text Prompt for LLM')."""

LABEL_PART_BODIES: dict[str, tuple[str, ...]] = {
    "Pelvis": ("Pelvis",),
    "L_Knee": ("L_Knee",),
    "R_Knee": ("R_Knee",),
    "L_Ankle": ("L_Ankle",),
    "R_Ankle": ("R_Ankle",),
    "L_Toe": ("L_Toe",),
    "R_Toe": ("R_Toe",),
    "Torso": ("Torso", "Spine"),
    "Chest": ("Chest", "L_Thorax", "R_Thorax"),
    "Neck": ("Neck",),
    "Head": ("Head",),
    "L_Shoulder": ("L_Shoulder",),
    "R_Shoulder": ("R_Shoulder",),
    "L_Elbow": ("L_Elbow",),
    "R_Elbow": ("R_Elbow",),
    "L_Wrist": ("L_Wrist", "L_Hand"),
    "R_Wrist": ("R_Wrist", "R_Hand"),
}
"""Which of our bodies each labelled part covers. The paper's humanoid has finger bodies and a
spine split differently; ours has no fingers, so a wrist label covers the palm (Wrist) and the
finger block (Hand). The thighs (L_Hip, R_Hip) are covered by no label, as in the paper's list."""


def body_index(name: str) -> int:
    """Index of a body by name, with an error that lists the valid names."""
    try:
        return BODY_INDEX[name]
    except KeyError:
        raise KeyError(f"unknown body {name!r}; bodies are {', '.join(BODY_NAMES)}") from None


def rest_pose(num_frames: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Root positions (T, 3) and local rotations (T, 24, 4) of the zero pose standing at the origin."""
    root = np.zeros((num_frames, 3))
    root[:, 2] = STANDING_ROOT_HEIGHT_M
    return root, rot.identity((num_frames, NUM_BODIES))


def forward_kinematics(root_pos: np.ndarray, local_rot: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Global joint positions and rotations from the root position and local rotations.

    Args:
        root_pos: (T, 3) or (3,) pelvis position in metres.
        local_rot: (T, 24, 4) or (24, 4) wxyz rotation of each body relative to its parent; index 0
            is the global root orientation.

    Returns:
        ``(joints, global_rot)``: (T, 24, 3) metres and (T, 24, 4) wxyz (unbatched in, unbatched out).
    """
    root_pos = np.asarray(root_pos, dtype=np.float64)
    local_rot = np.asarray(local_rot, dtype=np.float64)
    single = root_pos.ndim == 1
    if single:
        root_pos, local_rot = root_pos[None], local_rot[None]
    if root_pos.ndim != 2 or root_pos.shape[1] != 3:
        raise ValueError(f"root_pos must have shape (T, 3), got {root_pos.shape}")
    if local_rot.shape != (root_pos.shape[0], NUM_BODIES, 4):
        raise ValueError(f"local_rot must have shape ({root_pos.shape[0]}, {NUM_BODIES}, 4), got {local_rot.shape}")
    num_frames = root_pos.shape[0]
    joints = np.empty((num_frames, NUM_BODIES, 3))
    global_rot = np.empty((num_frames, NUM_BODIES, 4))
    joints[:, 0] = root_pos
    global_rot[:, 0] = local_rot[:, 0]
    # PARENTS is topologically sorted (every parent index is smaller than its child's).
    for b in range(1, NUM_BODIES):
        p = PARENTS[b]
        joints[:, b] = joints[:, p] + rot.rotate(global_rot[:, p], REST_OFFSETS[b])
        global_rot[:, b] = rot.multiply(global_rot[:, p], local_rot[:, b])
    if single:
        return joints[0], global_rot[0]
    return joints, global_rot


def local_from_global(global_rot: np.ndarray) -> np.ndarray:
    """Parent-relative rotations (..., 24, 4) from global ones; index 0 (the root) stays global."""
    global_rot = np.asarray(global_rot, dtype=np.float64)
    local = np.empty_like(global_rot)
    local[..., 0, :] = global_rot[..., 0, :]
    local[..., 1:, :] = rot.relative(global_rot[..., PARENTS[1:], :], global_rot[..., 1:, :])
    return local


def rest_joints() -> np.ndarray:
    """(24, 3) joint positions of the zero pose standing at the origin."""
    root, local = rest_pose(1)
    return forward_kinematics(root, local)[0][0]
