"""CHOIS (lijiaman/chois_release) results to ``HOIMotion``.

CHOIS writes one ``<seq>.npz`` per sequence holding ``global_jpos`` (T, 24, 3): SMPL-X's 22 body
joints plus the two middle-finger base joints as 22/23, metres, z up, 30 fps. The object is only in
the optional per-frame meshes it writes (``%05d.ply`` human, ``%05d_object.ply`` object). Those are
the same template posed per frame, so each frame's rigid pose is recovered by aligning its vertices
to the first frame's (Kabsch on corresponding vertices, exact); with a template given
(``object_mesh``) whose vertices do not correspond, each frame is registered to the template by
ICP. Without a template the object's local frame is the first frame's world frame: the motion's
``object_mesh`` is then the first ``_object.ply`` and its frame-0 pose is the identity.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import trimesh

from zerohoi_env import rotations as rot
from zerohoi_env.formats.common import as_24_joints
from zerohoi_env.io import read_npz_file
from zerohoi_env.motion import HOIMotion

CHOIS_FPS = 30.0
OBJECT_SUFFIX = "_object.ply"


def _principal_axes(points: np.ndarray) -> np.ndarray:
    centred = points - points.mean(axis=0)
    _, vecs = np.linalg.eigh(centred.T @ centred)
    if np.linalg.det(vecs) < 0:
        vecs[:, 0] = -vecs[:, 0]
    return vecs


def register_icp(
    source: np.ndarray, target: trimesh.Trimesh, initial: np.ndarray | None = None, samples: int = 600, seed: int = 0
) -> np.ndarray:
    """Rigid pose (4, 4) of source points (N, 3) onto a mesh without vertex correspondence:
    ICP (point to closest surface point, no reflection, no scale) from ``initial`` or, without
    one, from the four proper principal-axis alignments, keeping the lowest residual."""
    rng = np.random.default_rng(seed)
    pts = source[rng.choice(len(source), size=min(samples, len(source)), replace=False)]
    if initial is not None:
        starts = [initial]
    else:
        a, b = _principal_axes(source), _principal_axes(np.asarray(target.vertices))
        starts = []
        for flip in ((1, 1, 1), (-1, -1, 1), (-1, 1, -1), (1, -1, -1)):
            start = np.eye(4)
            start[:3, :3] = b @ np.diag(flip) @ a.T
            start[:3, 3] = np.asarray(target.vertices).mean(axis=0) - start[:3, :3] @ source.mean(axis=0)
            starts.append(start)
    best = None
    for start in starts:
        matrix, _, cost = trimesh.registration.icp(
            pts, target, initial=start, threshold=1e-9, max_iterations=60, reflection=False, scale=False
        )
        if best is None or cost < best[1]:
            best = (matrix, cost)
    return best[0]


def object_frames(mesh_dir: str | os.PathLike) -> list[Path]:
    """The ``%05d_object.ply`` files of a CHOIS mesh folder, in frame order."""
    mesh_dir = Path(mesh_dir)
    if not mesh_dir.is_dir():
        raise FileNotFoundError(f"mesh_dir: {mesh_dir} is not a folder")
    files = sorted(mesh_dir.glob(f"*{OBJECT_SUFFIX}"), key=lambda p: p.name)
    if not files:
        raise ValueError(f"mesh_dir: {mesh_dir} holds no per-frame object meshes (%05d{OBJECT_SUFFIX})")
    return files


def _read_mesh(path: Path) -> trimesh.Trimesh:
    try:
        mesh = trimesh.load(path, force="mesh", process=False)
    except Exception as exc:  # trimesh raises many types for unreadable files
        raise ValueError(f"{path}: unreadable mesh ({type(exc).__name__}: {exc})") from None
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.vertices) < 3:
        raise ValueError(f"{path}: holds no mesh geometry")
    return mesh


def recover_object_poses(mesh_dir: str | os.PathLike, template: str | os.PathLike | None = None) -> tuple[np.ndarray, np.ndarray, str]:
    """Per-frame object poses ``(object_pos (T, 3), object_rot (T, 4) wxyz, mesh path)`` from a
    CHOIS folder of posed object meshes, relative to ``template`` or to the first frame."""
    files = object_frames(mesh_dir)
    frames = [_read_mesh(f) for f in files]
    if template is None:
        reference, mesh_path = np.asarray(frames[0].vertices, dtype=np.float64), str(files[0])
    else:
        reference, mesh_path = np.asarray(_read_mesh(Path(template)).vertices, dtype=np.float64), str(template)
    pos = np.empty((len(frames), 3))
    quat = np.empty((len(frames), 4))
    previous = None
    for i, mesh in enumerate(frames):
        verts = np.asarray(mesh.vertices, dtype=np.float64)
        if verts.shape == reference.shape:
            r, t, _ = rot.kabsch(reference, verts)
        else:
            # Frames are consecutive: the previous frame's pose starts the next ICP.
            previous = register_icp(reference, mesh, initial=previous)
            r, t = previous[:3, :3], previous[:3, 3]
        pos[i], quat[i] = t, rot.from_matrix(r)
    return pos, quat, mesh_path


def _read_joints(path: Path) -> np.ndarray:
    members = read_npz_file(path, ValueError)
    if "global_jpos" not in members:
        raise ValueError(f"{path}: no 'global_jpos' array (a CHOIS result npz holds global_jpos (T, 24, 3)); found {sorted(members)}")
    return as_24_joints(members["global_jpos"], name=f"{path}: global_jpos")


def load_chois(
    path: str | os.PathLike,
    object_mesh: str | os.PathLike | None = None,
    mesh_dir: str | os.PathLike | None = None,
) -> list[HOIMotion]:
    """CHOIS results as joints-only ``HOIMotion``s at 30 fps, z up, SMPL 24-joint order.

    Args:
        path: one ``<seq>.npz`` or a folder of them (sorted by name).
        object_mesh: the object template (mesh file); poses are then relative to it.
        mesh_dir: the folder of per-frame ``.ply`` files of that sequence; for a folder of npz
            files, a folder holding one sub-folder per sequence named like the npz's stem.
            Without it the motions carry no object (object metrics say "not available").
    """
    path = Path(path)
    if path.is_dir():
        files = sorted(path.glob("*.npz"))
        if not files:
            raise FileNotFoundError(f"{path}: holds no CHOIS .npz results")
    elif path.is_file():
        files = [path]
    else:
        raise FileNotFoundError(f"{path}: no such file or folder")
    motions = []
    for f in files:
        joints = _read_joints(f)
        fields: dict = {}
        seq_meshes = None
        if mesh_dir is not None:
            seq_meshes = Path(mesh_dir)
            if len(files) > 1 or (seq_meshes / f.stem).is_dir():
                seq_meshes = seq_meshes / f.stem
        if seq_meshes is not None:
            pos, quat, mesh_path = recover_object_poses(seq_meshes, object_mesh)
            if len(pos) != len(joints):
                raise ValueError(f"{seq_meshes}: {len(pos)} object meshes for {len(joints)} frames of {f.name}")
            fields = dict(object_pos=pos, object_rot=quat, object_mesh=mesh_path)
        elif object_mesh is not None:
            raise ValueError("object_mesh: a CHOIS template needs mesh_dir (the per-frame meshes give the object's poses)")
        meta = {"method": "chois", "source": str(f), "source_fps": CHOIS_FPS}
        motions.append(HOIMotion(fps=CHOIS_FPS, joints=joints, meta=meta, **fields))
    return motions
