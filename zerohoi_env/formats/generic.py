"""Generic joint files to ``HOIMotion``: joints (T, 24, 3) or (T, 22, 3) in ``.npy`` / ``.npz``,
optionally with object poses and a mesh, the axis convention and frame rate given by the caller.

An ``.npz`` holds ``joints`` (or a single array) and optionally ``object_pos`` (T, 3) with
``object_rot`` (T, 4) wxyz quaternions, (T, 3, 3) matrices or (T, 3) axis-angle vectors, all in the
same axis convention as the joints. 22-joint input gets the two hand points added (see
:func:`zerohoi_env.formats.common.add_hand_joints`).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from zerohoi_env import rotations as rot
from zerohoi_env.formats.common import Y_UP_TO_Z_UP_QUAT, as_24_joints, at_reference_fps, to_z_up
from zerohoi_env.io import read_npz_file
from zerohoi_env.motion import HOIMotion
from zerohoi_env.task_index import REFERENCE_FPS


def rotations_to_quat(value: np.ndarray, name: str = "object_rot") -> np.ndarray:
    """(T, 4) wxyz, (T, 3, 3) matrices or (T, 3) axis-angle to (T, 4) unit wxyz."""
    value = np.asarray(value, dtype=np.float64)
    if value.ndim == 2 and value.shape[1] == 4:
        return rot.normalize(value)
    if value.ndim == 3 and value.shape[1:] == (3, 3):
        return rot.from_matrix(value)
    if value.ndim == 2 and value.shape[1] == 3:
        return rot.from_axis_angle(value)
    raise ValueError(f"{name}: expected (T, 4) wxyz, (T, 3, 3) or (T, 3) axis-angle, got shape {value.shape}")


def _read_arrays(path: Path) -> dict[str, np.ndarray]:
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such file")
    if path.suffix == ".npy":
        try:
            return {"joints": np.load(path, allow_pickle=False)}
        except ValueError as exc:
            raise ValueError(f"{path}: not a plain numeric .npy ({exc})") from None
    if path.suffix == ".npz":
        return read_npz_file(path, ValueError)
    raise ValueError(f"{path}: expected a .npy or .npz file")


def load_generic(
    path: str | os.PathLike,
    fps: float = REFERENCE_FPS,
    up: str = "z",
    object_mesh: str | os.PathLike | None = None,
    joints_key: str = "joints",
) -> HOIMotion:
    """A joints file as an ``HOIMotion`` at 30 fps, z up, SMPL 24-joint order."""
    if not (np.isfinite(fps) and fps > 0):
        raise ValueError(f"fps: expected a positive frame rate, got {fps!r}")
    path = Path(path)
    arrays = _read_arrays(path)
    if joints_key not in arrays:
        if len(arrays) != 1:
            raise ValueError(f"{path}: no {joints_key!r} array among {sorted(arrays)} (use joints_key)")
        arrays = {joints_key: next(iter(arrays.values()))}
    joints = to_z_up(as_24_joints(arrays[joints_key], name=f"{path}: {joints_key}"), up)
    fields: dict = {}
    if ("object_pos" in arrays) != ("object_rot" in arrays):
        raise ValueError(f"{path}: object_pos and object_rot: give both or neither")
    if "object_pos" in arrays:
        pos = to_z_up(arrays["object_pos"], up)
        quat = rotations_to_quat(arrays["object_rot"])
        if up == "y":
            quat = rot.multiply(Y_UP_TO_Z_UP_QUAT, quat)
        fields = dict(object_pos=pos, object_rot=quat, object_mesh=None if object_mesh is None else str(object_mesh))
    elif object_mesh is not None:
        raise ValueError(f"object_mesh: {path} has no object_pos/object_rot for the mesh to follow")
    motion = HOIMotion(fps=float(fps), joints=joints, meta={"method": "import", "source": str(path), "source_fps": float(fps)}, **fields)
    return at_reference_fps(motion)
