"""HOI-Diff (neu-vi/HOI-Diff) ``results.npy`` to ``HOIMotion``.

The file is ``np.save`` of a dict: ``motion`` (N, 22, 3, T) HumanML3D joints (y up, facing +z,
metres), ``motion_obj`` (N, 1, 6, T) per frame axis-angle (3) and translation (3) of the object,
``text``, ``lengths``, ``obj_name``, ``num_samples``, ``num_repetitions``. HOI-Diff centres the
mesh at its vertex mean before posing it: ``world = (verts - mean(verts)) @ R^T + t``. We keep
the user's mesh file unchanged and fold the centring into the pose:
``world = R v + (t - R mean)``, then rotate everything into our z-up frame.

The file is read with a restricted unpickler (:mod:`zerohoi_env.formats.safe_pickle`), never with
plain ``pickle``. Frame rate 20 fps unless told; motions are resampled to 30 fps.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from zerohoi_env import rotations as rot
from zerohoi_env.formats.common import Y_UP_TO_Z_UP, add_hand_joints, at_reference_fps, find_mesh
from zerohoi_env.formats.safe_pickle import load_pickled_npy
from zerohoi_env.motion import HOIMotion
from zerohoi_env.objects import read_mesh

HOIDIFF_FPS = 20.0
REQUIRED_KEYS = ("motion", "lengths")


def _per_sample(value, n: int, name: str) -> list:
    if value is None:
        return [None] * n
    if isinstance(value, str):
        return [value] * n
    items = list(np.asarray(value).reshape(-1)) if not isinstance(value, list) else value
    if len(items) == 1:
        return items * n
    if len(items) != n:
        raise ValueError(f"{name}: has {len(items)} entries for {n} samples")
    return items


def object_pose_z_up(motion_obj: np.ndarray, vertex_mean: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """HOI-Diff's (6, T) object track of a mesh with vertex mean ``vertex_mean`` (3,) to our
    ``(object_pos (T, 3), object_rot (T, 4))`` for the uncentred mesh, z up."""
    aa = motion_obj[:3].T
    t = motion_obj[3:].T
    r = rot.to_matrix(rot.from_axis_angle(aa))
    pos_y_up = t - r @ vertex_mean
    r_z_up = Y_UP_TO_Z_UP @ r
    return pos_y_up @ Y_UP_TO_Z_UP.T, rot.from_matrix(r_z_up)


def raw_vertex_mean(mesh_path: str | os.PathLike) -> np.ndarray:
    """Mean of the mesh file's vertices as stored (unprocessed: what HOI-Diff centres on)."""
    mesh = read_mesh(mesh_path, ValueError, process=False)
    return np.asarray(mesh.vertices, dtype=np.float64).mean(axis=0)


def load_hoidiff(
    path: str | os.PathLike,
    object_mesh: str | os.PathLike | None = None,
    fps: float = HOIDIFF_FPS,
    mesh_dir: str | os.PathLike | None = None,
) -> list[HOIMotion]:
    """Every sample of a HOI-Diff ``results.npy`` as an ``HOIMotion`` at 30 fps, z up, 24 joints.

    Args:
        path: the ``results.npy`` file.
        object_mesh: the object mesh for every sample (overrides ``mesh_dir``).
        fps: the file's frame rate (HOI-Diff's default 20).
        mesh_dir: a folder of meshes found by each sample's ``obj_name``.
        Without a mesh the motions carry no object (object metrics say "not available").
    """
    if not (np.isfinite(fps) and fps > 0):
        raise ValueError(f"fps: expected a positive frame rate, got {fps!r}")
    path = Path(path)
    data = load_pickled_npy(path)
    if not isinstance(data, dict):
        raise ValueError(f"{path}: expected a pickled dict (HOI-Diff results), got {type(data).__name__}")
    missing = [k for k in REQUIRED_KEYS if k not in data]
    if missing:
        raise ValueError(f"{path}: missing keys {missing} (found {sorted(data)})")
    human = np.asarray(data["motion"], dtype=np.float64)
    if human.ndim != 4 or human.shape[1:3] != (22, 3):
        raise ValueError(f"{path}: motion: expected shape (N, 22, 3, T), got {human.shape}")
    n, num_frames = human.shape[0], human.shape[3]
    lengths = np.asarray(data["lengths"]).reshape(-1).astype(int)
    if lengths.shape != (n,) or lengths.min() < 2 or lengths.max() > num_frames:
        raise ValueError(f"{path}: lengths: expected {n} lengths in 2..{num_frames}, got {lengths.tolist()}")
    track = data.get("motion_obj")
    if track is not None:
        track = np.asarray(track, dtype=np.float64)
        if track.shape != (n, 1, 6, num_frames):
            raise ValueError(f"{path}: motion_obj: expected shape ({n}, 1, 6, {num_frames}), got {track.shape}")
    names = _per_sample(data.get("obj_name"), n, "obj_name")
    texts = _per_sample(data.get("text"), n, "text")
    meshes: dict[str, np.ndarray] = {}
    motions = []
    for i in range(n):
        length = int(lengths[i])
        joints = add_hand_joints(np.transpose(human[i, :, :, :length], (2, 0, 1)) @ Y_UP_TO_Z_UP.T)
        fields: dict = {}
        mesh_path = None
        if object_mesh is not None:
            mesh_path = str(object_mesh)
        elif mesh_dir is not None and names[i] is not None:
            mesh_path = str(find_mesh(mesh_dir, str(names[i])))
        if track is not None and mesh_path is not None:
            if mesh_path not in meshes:
                meshes[mesh_path] = raw_vertex_mean(mesh_path)
            pos, quat = object_pose_z_up(track[i, 0, :, :length], meshes[mesh_path])
            fields = dict(object_pos=pos, object_rot=quat, object_mesh=mesh_path)
        meta = {
            "method": "hoidiff",
            "source": str(path),
            "sample": i,
            "source_fps": float(fps),
            "text": None if texts[i] is None else str(texts[i]),
            "obj_name": None if names[i] is None else str(names[i]),
        }
        motion = HOIMotion(fps=float(fps), joints=joints, meta=meta, **fields)
        motions.append(at_reference_fps(motion))
    return motions
