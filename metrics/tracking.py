"""Tracking errors of a motion against its reference, and jitter.

Errors are per frame (arrays of length T) with a ``mean`` summary; both motions must have the
same number of frames and frame rate (resample the reference first when they differ):

- MPJPE: mean over the 24 joints of the Euclidean joint position error, global (not
  root-relative: a tracker that drifts away from its reference is wrong), millimetres.
- root error: the pelvis (joint 0) position error, millimetres.
- object position error: centimetres; object rotation error: the geodesic angle of
  ``q_ref^-1 q``, degrees.
- jitter: mean over frames and joints of the norm of the joint jerk (third finite difference
  times fps^3), m/s^3 (the smoothness measure of physics-based trackers); needs T >= 4.
"""

from __future__ import annotations

import numpy as np

from metrics._validate import finite_array, joints_array, positive
from zerohoi_env import rotations as rot


def _pair(a, b, name_a: str, name_b: str, tail: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray]:
    a = finite_array(a, name_a, (None,) + tail)
    b = finite_array(b, name_b, (None,) + tail)
    if a.shape[0] != b.shape[0]:
        raise ValueError(f"{name_a} has {a.shape[0]} frames but {name_b} has {b.shape[0]}; resample one to match")
    return a, b


def mpjpe_mm(joints: np.ndarray, ref_joints: np.ndarray) -> np.ndarray:
    """(T,) mean per-joint position error, millimetres."""
    a, b = _pair(joints, ref_joints, "joints", "ref_joints", (24, 3))
    return np.linalg.norm(a - b, axis=-1).mean(axis=1) * 1000.0


def root_error_mm(joints: np.ndarray, ref_joints: np.ndarray) -> np.ndarray:
    """(T,) pelvis position error, millimetres."""
    a, b = _pair(joints, ref_joints, "joints", "ref_joints", (24, 3))
    return np.linalg.norm(a[:, 0] - b[:, 0], axis=-1) * 1000.0


def object_position_error_cm(object_pos: np.ndarray, ref_object_pos: np.ndarray) -> np.ndarray:
    """(T,) object position error, centimetres."""
    a, b = _pair(object_pos, ref_object_pos, "object_pos", "ref_object_pos", (3,))
    return np.linalg.norm(a - b, axis=-1) * 100.0


def object_rotation_error_deg(object_rot: np.ndarray, ref_object_rot: np.ndarray) -> np.ndarray:
    """(T,) geodesic angle between object orientations, degrees (0..180)."""
    a, b = _pair(object_rot, ref_object_rot, "object_rot", "ref_object_rot", (4,))
    return np.degrees(rot.angle_between(rot.normalize(a), rot.normalize(b)))


def jerk_per_frame(joints: np.ndarray, fps: float = 30.0) -> np.ndarray:
    """(T-3,) mean joint jerk magnitude of each window of four frames, m/s^3."""
    joints = joints_array(joints, min_frames=4)
    fps = positive(fps, "fps")
    jerk = ((joints[3:] - joints[:-3]) - 3.0 * (joints[2:-1] - joints[1:-2])) * fps**3
    return np.linalg.norm(jerk, axis=-1).mean(axis=1)


def jitter(joints: np.ndarray, fps: float = 30.0) -> float:
    """Mean joint jerk magnitude, m/s^3 (T >= 4)."""
    return float(jerk_per_frame(joints, fps).mean())
