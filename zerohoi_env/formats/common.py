"""What every reader shares: the axis conventions, the frame rate, the floor, the two hand joints,
mesh lookup, numeric checks of foreign arrays and the one error type."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from zerohoi_env import rotations as rot
from zerohoi_env.motion import HOIMotion, MotionFormatError
from zerohoi_env.objects import MESH_SUFFIXES
from zerohoi_env.skeleton import (
    ANKLE_HEIGHT_M,
    L_ANKLE,
    L_ELBOW,
    L_HAND,
    L_WRIST,
    NUM_BODIES,
    R_ANKLE,
    R_ELBOW,
    R_HAND,
    R_WRIST,
    REST_OFFSETS,
    forward_kinematics,
    rest_pose,
)
from zerohoi_env.task_index import REFERENCE_FPS

Y_UP_TO_Z_UP = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
"""Rotation from the HumanML3D frame (y up, facing +z, +x the body's left) to ours (z up, facing
+x, +y left): ours = M @ theirs, i.e. (x, y, z) -> (z, x, y). A proper rotation (det +1).
The SMPL canonical frame (AMASS bodies, HumanML3D, HOI-Diff) and BVH files share that y-up frame."""
Y_UP_TO_Z_UP_QUAT = rot.from_matrix(Y_UP_TO_Z_UP)


class MotionImportError(MotionFormatError):
    """A motion file that cannot be imported; the message names the file and the problem."""


AXES = ("z", "y")
"""Up-axis conventions the importers accept: ``z`` (ours, CHOIS) and ``y`` (HumanML3D / HOI-Diff)."""

HAND_OFFSET_M = float(np.linalg.norm(REST_OFFSETS[L_HAND]))
"""Wrist-to-hand-point distance of our skeleton (the base of the middle finger), metres."""


def to_z_up(points: np.ndarray, up: str) -> np.ndarray:
    """Points (..., 3) in the ``up`` convention to ours (z up)."""
    if up not in AXES:
        raise ValueError(f"up: expected one of {AXES}, got {up!r}")
    points = np.asarray(points, dtype=np.float64)
    return points if up == "z" else points @ Y_UP_TO_Z_UP.T


def add_hand_joints(joints: np.ndarray) -> np.ndarray:
    """(T, 22, 3) body joints to (T, 24, 3): the hand points 22/23 extend each forearm
    (elbow -> wrist) beyond the wrist by our skeleton's hand offset (8.6 cm)."""
    joints = np.asarray(joints, dtype=np.float64)
    if joints.ndim != 3 or joints.shape[1:] != (22, 3):
        raise ValueError(f"joints: expected shape (T, 22, 3), got {joints.shape}")
    out = np.empty((joints.shape[0], NUM_BODIES, 3))
    out[:, :22] = joints
    for elbow, wrist, hand in ((L_ELBOW, L_WRIST, L_HAND), (R_ELBOW, R_WRIST, R_HAND)):
        fore = joints[:, wrist] - joints[:, elbow]
        length = np.linalg.norm(fore, axis=-1, keepdims=True)
        if np.any(length < 1e-6):
            raise ValueError(f"joints: zero-length forearm (joints {elbow} and {wrist} coincide) at frame {int(np.argmin(length))}")
        out[:, hand] = joints[:, wrist] + fore / length * HAND_OFFSET_M
    return out


def as_24_joints(joints: np.ndarray, name: str = "joints") -> np.ndarray:
    """(T, 24, 3) as given, or (T, 22, 3) completed with :func:`add_hand_joints`."""
    joints = np.asarray(joints, dtype=np.float64)
    if joints.ndim == 3 and joints.shape[1:] == (NUM_BODIES, 3):
        return joints
    if joints.ndim == 3 and joints.shape[1:] == (22, 3):
        return add_hand_joints(joints)
    raise ValueError(f"{name}: expected shape (T, 24, 3) or (T, 22, 3), got {joints.shape}")


def find_mesh(mesh_dir: str | os.PathLike, name: str) -> Path:
    """``mesh_dir/<name>.<ext>`` or ``mesh_dir/<name>/<name>.<ext>`` (BEHAVE's layout)."""
    mesh_dir = Path(mesh_dir)
    if not mesh_dir.is_dir():
        raise MotionImportError(f"mesh_dir: {mesh_dir} is not a folder")
    for folder in (mesh_dir, mesh_dir / name):
        for suffix in MESH_SUFFIXES:
            candidate = folder / f"{name}{suffix}"
            if candidate.is_file():
                return candidate
    raise MotionImportError(f"mesh_dir: no mesh for object {name!r} in {mesh_dir} (looked for {name}.obj/.ply/... and {name}/{name}.*)")


def numeric_array(value, name: str, ndim: int | None = None) -> np.ndarray:
    """``value`` as a finite float64 array, or :class:`MotionImportError` naming ``name``: foreign
    files hold whatever their writer put there (strings, ragged lists, objects, NaN)."""
    try:
        arr = np.asarray(value)
        kind = arr.dtype.kind
        arr = arr.astype(np.float64) if kind in "biuf" else None
    except (TypeError, ValueError, OverflowError) as exc:
        raise MotionImportError(f"{name}: not a numeric array ({type(exc).__name__}: {exc})") from None
    if arr is None:
        raise MotionImportError(f"{name}: expected numbers, got an array of dtype {np.asarray(value).dtype}")
    if ndim is not None and arr.ndim != ndim:
        raise MotionImportError(f"{name}: expected {ndim} dimensions, got shape {arr.shape}")
    if not np.isfinite(arr).all():
        raise MotionImportError(f"{name}: holds NaN or inf")
    return arr


def _rest_lowest_joint_height() -> float:
    root, local = rest_pose(1)
    joints, _ = forward_kinematics(root, local)
    return float(joints[0, :, 2].min())


LOWEST_JOINT_HEIGHT_M = _rest_lowest_joint_height()
"""Height of the lowest joint (the toes) of our standing rest pose, 2.8 cm: the floor convention of
this project and of CHOIS (the toe joints sit above the floor, not on it). Readers of sources that
put the lowest joint at height 0 (HumanML3D, HOI-Diff) lift their motions by this much."""


def at_reference_fps(motion: HOIMotion) -> HOIMotion:
    """The motion at the references' 30 fps; a rate within 0.01 % of it (a BVH 'Frame Time:
    0.0333333') is taken as 30 fps rather than resampled."""
    if abs(motion.fps - REFERENCE_FPS) <= 1e-4 * REFERENCE_FPS:
        return motion if motion.fps == REFERENCE_FPS else motion.replace(fps=REFERENCE_FPS)
    return motion.resample(REFERENCE_FPS)


def on_floor(root_pos: np.ndarray, local_rot: np.ndarray) -> np.ndarray:
    """Root positions shifted up or down so that the lowest ankle over the motion stands at our
    standing ankle height (the sources' root offsets and units differ)."""
    joints, _ = forward_kinematics(root_pos, local_rot)
    lowest = joints[:, [L_ANKLE, R_ANKLE], 2].min()
    out = np.array(root_pos, dtype=np.float64, copy=True)
    out[:, 2] += ANKLE_HEIGHT_M - lowest
    return out
