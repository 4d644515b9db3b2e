"""AMASS-style ``.npz`` files to ``HOIMotion``.

``poses`` (T, >= 66) SMPL axis-angles (the first 22 joints are used; the SMPL hand joints 22/23
stay straight), ``trans`` (T, 3), ``mocap_framerate``. AMASS's world is already z up, but SMPL's
body frame is the y-up canonical one, so each local rotation is conjugated by
:data:`~zerohoi_env.formats.common.Y_UP_TO_Z_UP` and the root's by its inverse on the right. The
motion is put on the floor and resampled to 30 fps.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from zerohoi_env import rotations as rot
from zerohoi_env.formats.common import Y_UP_TO_Z_UP_QUAT, MotionImportError, at_reference_fps, on_floor
from zerohoi_env.motion import HOIMotion
from zerohoi_env.skeleton import NUM_BODIES


def load_amass(path: str | Path) -> HOIMotion:
    """Import an AMASS-style npz (see the module doc)."""
    path = Path(path)
    try:
        data = np.load(path, allow_pickle=False)
    except (OSError, ValueError) as exc:
        raise MotionImportError(f"{path}: not a readable npz ({exc})") from None
    for key in ("poses", "trans"):
        if key not in data:
            raise MotionImportError(f"{path}: missing array {key!r} (AMASS npz needs poses, trans, mocap_framerate)")
    poses = np.asarray(data["poses"], dtype=np.float64)
    trans = np.asarray(data["trans"], dtype=np.float64)
    fps_key = next((k for k in ("mocap_framerate", "mocap_frame_rate", "fps") if k in data), None)
    if fps_key is None:
        raise MotionImportError(f"{path}: missing the frame rate (mocap_framerate)")
    fps = float(data[fps_key])
    if poses.ndim != 2 or poses.shape[1] < 66 or trans.shape != (len(poses), 3) or len(poses) < 2:
        raise MotionImportError(f"{path}: poses must be (T, >=66) and trans (T, 3) with T >= 2, got {poses.shape} and {trans.shape}")
    if not (np.all(np.isfinite(poses)) and np.all(np.isfinite(trans)) and fps > 0):
        raise MotionImportError(f"{path}: poses, trans or the frame rate are not finite and positive")
    num = len(poses)
    aa = poses[:, :66].reshape(num, 22, 3)
    q = rot.from_axis_angle(aa)
    local = rot.identity((num, NUM_BODIES))
    qc = np.broadcast_to(Y_UP_TO_Z_UP_QUAT, (num, 4))
    for b in range(1, 22):
        local[:, b] = rot.multiply(rot.multiply(qc, q[:, b]), rot.conjugate(qc))
    local[:, 0] = rot.multiply(q[:, 0], rot.conjugate(qc))
    local = rot.normalize(local)
    motion = HOIMotion(fps=fps, root_pos=on_floor(trans, local), local_rot=local, meta={"source": path.name, "format": "amass"})
    return at_reference_fps(motion)
