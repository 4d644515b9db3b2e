"""Put an imported motion in a task's frame before comparing it with the task's reference.

A peer's motion lives in the peer's frame: CHOIS's is its window's canonicalised first pose,
HOI-Diff's faces +z at the origin. Scoring it against a task reference without moving it there
measures the frames, not the motion (742 mm MPJPE for a motion that matches to the millimetre).
Three modes, ``ALIGN_MODES``:

- ``none``: as imported; tracking metrics against a task are then not comparable.
- ``first-frame``: the rigid motion about the vertical axis (heading yaw plus a horizontal
  translation) that puts the first frame's pelvis and heading on the reference's. Heights stay:
  both floors are already this project's (:mod:`.common`).
- ``procrustes``: the rigid transform (rotation, no reflection, no scale) that best maps every
  joint of the frames both motions have onto the reference's, by the project's one Kabsch
  (:func:`zerohoi_env.rotations.kabsch`). It may tilt the motion when the two disagree about
  the vertical, and it uses the whole reference, so it flatters a method more than
  ``first-frame`` does.

The transform is applied to the human (joints, root, root rotation) and the object alike and is
recorded in ``meta["align"]``.
"""

from __future__ import annotations

import numpy as np

from zerohoi_env import rotations as rot
from zerohoi_env.formats.common import MotionImportError
from zerohoi_env.motion import HOIMotion
from zerohoi_env.skeleton import BODY_NAMES, PELVIS

ALIGN_MODES = ("none", "first-frame", "procrustes")
L_HIP, R_HIP = BODY_NAMES.index("L_Hip"), BODY_NAMES.index("R_Hip")


def heading(joints: np.ndarray) -> np.ndarray:
    """(T,) yaw (radians about +z) each frame faces: the horizontal normal of the right-to-left
    hip axis (our skeleton faces +x with +y on its left)."""
    left = joints[:, L_HIP] - joints[:, R_HIP]
    return np.arctan2(-left[:, 0], left[:, 1])


def transform_motion(motion: HOIMotion, r: np.ndarray, t: np.ndarray) -> HOIMotion:
    """``motion`` moved rigidly by ``x -> r @ x + t`` (human and object)."""
    q = rot.from_matrix(r)
    # Joints are passed even for a motion with rotations: they equal its FK then, and an imported
    # motion's given joints (what the metrics score) must move with it.
    fields: dict = {"joints": motion.joints @ r.T + t}
    if motion.has_rotations:
        local = motion.local_rot.copy()
        local[:, 0] = rot.multiply(q, local[:, 0])
        fields.update(root_pos=motion.root_pos @ r.T + t, local_rot=local)
    if motion.has_object:
        fields.update(object_pos=motion.object_pos @ r.T + t, object_rot=rot.multiply(q, motion.object_rot))
    return motion.replace(**fields)


def _vertical_rigid(yaw: float, src_xy: np.ndarray, dst_xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    c, s = np.cos(yaw), np.sin(yaw)
    r = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    t = np.zeros(3)
    t[:2] = dst_xy - r[:2, :2] @ src_xy
    return r, t


def alignment(motion: HOIMotion, reference: HOIMotion, mode: str) -> tuple[np.ndarray, np.ndarray]:
    """The rigid transform ``(r (3, 3), t (3,))`` that ``mode`` puts ``motion`` in ``reference``'s frame with."""
    if mode not in ALIGN_MODES:
        raise MotionImportError(f"align: expected one of {', '.join(ALIGN_MODES)}, got {mode!r}")
    if mode == "none":
        return np.eye(3), np.zeros(3)
    ref = reference if reference.fps == motion.fps else reference.resample(motion.fps)
    a, b = motion.joints, ref.joints
    if mode == "first-frame":
        yaw = float(heading(b[:1])[0] - heading(a[:1])[0])
        return _vertical_rigid(yaw, a[0, PELVIS, :2], b[0, PELVIS, :2])
    n = min(len(a), len(b))
    r, t, _ = rot.kabsch(a[:n].reshape(-1, 3), b[:n].reshape(-1, 3))
    return r, t


def align_motion(motion: HOIMotion, reference: HOIMotion, mode: str) -> HOIMotion:
    """``motion`` in ``reference``'s frame by ``mode`` (see the module docstring); ``meta["align"]``
    records the mode, the rotation and the translation (metres)."""
    r, t = alignment(motion, reference, mode)
    moved = transform_motion(motion, r, t) if mode != "none" else motion
    meta = dict(moved.meta)
    meta["align"] = {"mode": mode, "rotation": np.round(r, 9).tolist(), "translation_m": np.round(t, 9).tolist()}
    if mode != "none":
        meta["frame"] = "task"
    return moved.replace(meta=meta)


__all__ = ["ALIGN_MODES", "align_motion", "alignment", "heading", "transform_motion"]
