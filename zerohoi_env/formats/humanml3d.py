"""HumanML3D joint files to ``HOIMotion``: ``new_joints`` arrays (T, 22, 3), y up, 20 fps.

The file holds positions only; the skeleton rotations come from the project's one joints-to-
rotations solver, :func:`zerohoi_env.formats.retarget.retarget` (the two hand points are added
first, as for HOI-Diff). The motion is put on the floor and resampled to 30 fps.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from zerohoi_env.formats.common import Y_UP_TO_Z_UP, MotionImportError, as_24_joints, at_reference_fps, on_floor
from zerohoi_env.formats.retarget import retarget
from zerohoi_env.motion import HOIMotion

HUMANML3D_FPS = 20.0


def load_humanml3d(path: str | Path, fps: float = HUMANML3D_FPS) -> HOIMotion:
    """Import HumanML3D joints (.npy, (T, 22, 3), y up) recorded at ``fps``."""
    path = Path(path)
    try:
        joints = np.load(path, allow_pickle=False)
    except (OSError, ValueError) as exc:
        raise MotionImportError(f"{path}: not a readable .npy array ({exc})") from None
    joints = np.asarray(joints, dtype=np.float64)
    if joints.ndim != 3 or joints.shape[1] not in (22, 24) or joints.shape[2] != 3 or len(joints) < 2:
        raise MotionImportError(f"{path}: HumanML3D joints must be (T, 22, 3) with T >= 2, got {joints.shape}")
    if not np.all(np.isfinite(joints)):
        raise MotionImportError(f"{path}: joints contain NaN or inf")
    try:
        ours = as_24_joints(joints @ Y_UP_TO_Z_UP.T, name=str(path))
    except ValueError as exc:
        raise MotionImportError(str(exc)) from None
    root_pos, local = retarget(ours)
    motion = HOIMotion(fps=fps, root_pos=on_floor(root_pos, local), local_rot=local, meta={"source": path.name, "format": "humanml3d"})
    return at_reference_fps(motion)
