"""CHOIS (lijiaman/chois_release) results to ``HOIMotion``.

What CHOIS writes, read from ``trainer_chois.py`` (``prep_res_folders``, ``cond_sample_res``,
``gen_vis_res_generic``) and ``scripts/test_chois_single_window.sh`` /
``scripts/test_chois_long_seq_in_scene.sh``::

    <save_res_folder>/
      res_npz_files/chois/<seq_name>.npz     np.savez(seq_name=str, global_jpos=(T, 24, 3) float32)
      objs_single_window_cmp_settings/chois/
        <seq_name>_<obj_name>_sidx_<s>_eidx_<e>_sample_cnt_<k>/
          objs_step_<milestone>_bs_idx_<b>/      %05d.ply (human), %05d_object.ply (object)
          objs_step_<milestone>_bs_idx_<b>_gt/   the same for the ground truth
          ball_objs_step_..._bs_idx_<b>/         waypoint spheres (never read)

``chois`` is ``chois_wo_guidance`` / ``chois_wo_l_geo`` for the ablations, and the root folders get
``_unseen_obj`` for unseen objects (the npz stem is then ``<seq_name>_<obj_name>``). The
long-sequence mode writes the mesh folders only, no npz: its joints come from the human meshes
and an SMPL-X joint regressor that the user supplies (``joint_regressor``; CHOIS's body model is
SMPL-X, whose licence keeps it out of this project).

``global_jpos`` is SMPL-X's 22 body joints plus the two middle-finger base joints (SMPL-X joints
28 and 43) as 22/23, metres, z up, 30 fps, in the frame of the window's canonicalised first pose
(not any task's frame: see :mod:`zerohoi_env.formats.align`). The toes stand about 3 cm above
the floor, this project's convention (:data:`~zerohoi_env.formats.common.LOWEST_JOINT_HEIGHT_M`),
so no floor shift is applied.

The object is only in the per-frame meshes. Those are the same template posed per frame, so each
frame's rigid pose is recovered by aligning its vertices to the first frame's (Kabsch on
corresponding vertices, exact); with a template given (``object_mesh``) whose vertices do not
correspond, each frame is registered to the template by ICP. Without a template the object's
local frame is the first frame's world frame: the motion's ``object_mesh`` is then the first
``_object.ply`` and its frame-0 pose is the identity. The ``_gt`` folders hold the ground truth:
pairing them with predicted joints would score a prediction with the true object, so they are
read only with ``ground_truth=True``, and then together with the ``gt`` npz files.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np
import trimesh

from zerohoi_env import rotations as rot
from zerohoi_env.formats.common import MotionImportError, as_24_joints, numeric_array
from zerohoi_env.io import read_npz_file
from zerohoi_env.motion import HOIMotion

CHOIS_FPS = 30.0
OBJECT_SUFFIX = "_object.ply"
SEQ_FOLDER = re.compile(r"^(?P<tag>.+)_sidx_(?P<s>-?\d+)_eidx_(?P<e>-?\d+)_sample_cnt_(?P<k>\d+)$")
"""A per-sequence mesh folder: ``<seq_name>_<obj_name>_sidx_<s>_eidx_<e>_sample_cnt_<k>``."""
MESH_FOLDER = re.compile(r"^objs_step_(?P<step>[^/]+?)_bs_idx_(?P<b>\d+)(?P<gt>_gt)?$")
"""A per-frame mesh folder inside it: ``objs_step_<milestone>_bs_idx_<b>`` (``_gt``: ground truth)."""
GT_VARIANT = "gt"
SMPLX_JOINTS_24 = tuple(range(22)) + (28, 43)
"""SMPL-X joints that make CHOIS's 24: the body's 22 and the left/right middle-finger bases."""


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
        raise MotionImportError(f"mesh_dir: {mesh_dir} is not a folder")
    files = sorted(mesh_dir.glob(f"*{OBJECT_SUFFIX}"), key=lambda p: p.name)
    if not files:
        raise MotionImportError(f"mesh_dir: {mesh_dir} holds no per-frame object meshes (%05d{OBJECT_SUFFIX})")
    return files


def human_frames(mesh_dir: Path) -> list[Path]:
    """The ``%05d.ply`` human meshes of a CHOIS mesh folder, in frame order."""
    files = sorted((p for p in mesh_dir.glob("*.ply") if re.fullmatch(r"\d+\.ply", p.name)), key=lambda p: p.name)
    if not files:
        raise MotionImportError(f"{mesh_dir}: holds no per-frame human meshes (%05d.ply)")
    return files


def _read_mesh(path: Path) -> trimesh.Trimesh:
    try:
        mesh = trimesh.load(path, force="mesh", process=False)
    except Exception as exc:  # trimesh raises many types for unreadable files
        raise MotionImportError(f"{path}: unreadable mesh ({type(exc).__name__}: {exc})") from None
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.vertices) < 3:
        raise MotionImportError(f"{path}: holds no mesh geometry")
    verts = np.asarray(mesh.vertices)
    if not np.isfinite(verts).all():
        raise MotionImportError(f"{path}: vertices hold NaN or inf")
    return mesh


def _template(template) -> tuple[trimesh.Trimesh, str | trimesh.Trimesh]:
    """The template mesh and what the motion records as its ``object_mesh`` (the path, or the
    in-memory mesh itself)."""
    if isinstance(template, trimesh.Trimesh):
        if len(template.vertices) < 3:
            raise MotionImportError("object_mesh: the given mesh has fewer than 3 vertices")
        return template, template
    if not isinstance(template, (str, os.PathLike)):
        raise MotionImportError(f"object_mesh: expected a mesh path or a trimesh.Trimesh, got {type(template).__name__}")
    if not Path(template).is_file():
        raise MotionImportError(f"object_mesh: {template}: no such mesh file")
    return _read_mesh(Path(template)), str(template)


def recover_object_poses(mesh_dir: str | os.PathLike, template=None) -> tuple[np.ndarray, np.ndarray, str | trimesh.Trimesh]:
    """Per-frame object poses ``(object_pos (T, 3), object_rot (T, 4) wxyz, mesh)`` from a CHOIS
    folder of posed object meshes, relative to ``template`` (a path or a ``trimesh.Trimesh``) or
    to the first frame; ``mesh`` is what the motion's ``object_mesh`` becomes."""
    files = object_frames(mesh_dir)
    frames = [_read_mesh(f) for f in files]
    if template is None:
        reference, mesh_ref = np.asarray(frames[0].vertices, dtype=np.float64), str(files[0])
    else:
        mesh, mesh_ref = _template(template)
        reference = np.asarray(mesh.vertices, dtype=np.float64)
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
    return pos, quat, mesh_ref


def _read_joints(path: Path) -> np.ndarray:
    members = read_npz_file(path, MotionImportError)
    if "global_jpos" not in members:
        raise MotionImportError(
            f"{path}: no 'global_jpos' array (a CHOIS result npz holds global_jpos (T, 24, 3)); found {sorted(members)}"
        )
    joints = as_24_joints(numeric_array(members["global_jpos"], f"{path}: global_jpos"), name=f"{path}: global_jpos")
    if joints.shape[0] < 2:
        raise MotionImportError(f"{path}: global_jpos has {joints.shape[0]} frames; a motion needs at least 2")
    return joints


def read_joint_regressor(source) -> np.ndarray:
    """A joint regressor (J, V) from an array or a file: an ``.npz`` with ``J_regressor`` (an
    SMPL-X model file) or a plain ``.npy``; J is 24 (CHOIS's joints) or 55 (SMPL-X's, of which
    :data:`SMPLX_JOINTS_24` are kept)."""
    if isinstance(source, (str, os.PathLike)):
        path = Path(source)
        if not path.is_file():
            raise MotionImportError(f"joint_regressor: {path}: no such file")
        if path.suffix == ".npz":
            members = read_npz_file(path, MotionImportError)
            if "J_regressor" not in members:
                raise MotionImportError(f"joint_regressor: {path} has no 'J_regressor' array; found {sorted(members)}")
            value = members["J_regressor"]
        else:
            try:
                value = np.load(path, allow_pickle=False)
            except (ValueError, OSError, EOFError) as exc:
                raise MotionImportError(f"joint_regressor: {path}: not a plain numeric .npy ({exc})") from None
    else:
        value = source
    matrix = numeric_array(value, "joint_regressor", ndim=2)
    if matrix.shape[0] == 55:
        matrix = matrix[list(SMPLX_JOINTS_24)]
    elif matrix.shape[0] != 24:
        raise MotionImportError(f"joint_regressor: expected 24 or 55 (SMPL-X) rows, got shape {matrix.shape}")
    return matrix


def joints_from_meshes(mesh_dir: Path, regressor: np.ndarray) -> np.ndarray:
    """(T, 24, 3) joints of the ``%05d.ply`` human meshes through ``regressor`` (24, V)."""
    verts = []
    for f in human_frames(mesh_dir):
        v = np.asarray(_read_mesh(f).vertices, dtype=np.float64)
        if v.shape[0] != regressor.shape[1]:
            raise MotionImportError(f"{f}: {v.shape[0]} vertices, the joint regressor expects {regressor.shape[1]}")
        verts.append(v)
    return np.einsum("jv,tvi->tji", regressor, np.stack(verts))


# ---------------------------------------------------------------------- the layout of a results folder
def _is_gt(folder: Path) -> bool:
    match = MESH_FOLDER.match(folder.name)
    return bool(match and match.group("gt"))


def _mesh_folders(seq_folder: Path, ground_truth: bool) -> list[Path]:
    return sorted(p for p in seq_folder.iterdir() if p.is_dir() and MESH_FOLDER.match(p.name) and _is_gt(p) == ground_truth)


def _seq_folders(root: Path) -> list[Path]:
    return sorted(p for p in root.rglob("*") if p.is_dir() and SEQ_FOLDER.match(p.name))


def _npz_files(path: Path, ground_truth: bool) -> list[Path]:
    """The npz results under a CHOIS results folder: ``res_npz_files*/<variant>/*.npz``, the
    ``gt`` variant only with ``ground_truth``; one variant at a time."""
    variants: dict[Path, list[Path]] = {}
    for res in sorted(p for p in path.glob("res_npz_files*") if p.is_dir()):
        for folder in sorted([res] + [p for p in res.iterdir() if p.is_dir()]):
            if (folder.name == GT_VARIANT) != ground_truth:
                continue
            files = sorted(folder.glob("*.npz"))
            if files:
                variants[folder] = files
    if len(variants) > 1:
        names = ", ".join(str(v.relative_to(path)) for v in variants)
        raise MotionImportError(f"{path}: holds several CHOIS result sets ({names}); give the one to import (chois:{path}/<set>)")
    return next(iter(variants.values()), [])


def _mesh_folder_for(stem: str, roots: list[Path], ground_truth: bool, required: bool) -> Path | None:
    """The per-frame mesh folder of the sequence ``stem``: a folder of ``%05d_object.ply`` given
    directly, ``<root>/<stem>/``, or ``<root>/**/<stem>_*_sidx_*_eidx_*_sample_cnt_*/objs_step_*``."""
    candidates: list[Path] = []
    for root in roots:
        if any(root.glob(f"*{OBJECT_SUFFIX}")):
            if _is_gt(root) != ground_truth:
                which = "ground-truth" if _is_gt(root) else "predicted"
                raise MotionImportError(
                    f"mesh_dir: {root} holds CHOIS's {which} object meshes, which do not belong with "
                    f"{'the ground truth' if ground_truth else 'predicted joints'}"
                    + ("" if ground_truth else " (pass ground_truth=True / --ground-truth to score the ground truth)")
                )
            candidates.append(root)
            continue
        if (root / stem).is_dir() and any((root / stem).glob(f"*{OBJECT_SUFFIX}")):
            candidates.append(root / stem)
            continue
        for seq in _seq_folders(root):
            tag = SEQ_FOLDER.match(seq.name).group("tag")
            if tag == stem or tag.startswith(stem + "_"):
                candidates.extend(f for f in _mesh_folders(seq, ground_truth) if any(f.glob(f"*{OBJECT_SUFFIX}")))
    if len(candidates) > 1:
        listed = "\n  ".join(str(c) for c in candidates)
        raise MotionImportError(f"{stem}: several CHOIS mesh folders match; give the one to use as mesh_dir:\n  {listed}")
    if not candidates and required:
        raise MotionImportError(
            f"mesh_dir: no per-frame meshes for {stem} under {', '.join(map(str, roots))} (looked for "
            f"{stem}_<obj>_sidx_<s>_eidx_<e>_sample_cnt_<k>/objs_step_<n>_bs_idx_<b>{'_gt' if ground_truth else ''}/)"
        )
    return candidates[0] if candidates else None


def _motion(joints: np.ndarray, meta: dict, meshes: Path | None, object_mesh) -> HOIMotion:
    fields: dict = {}
    if meshes is not None:
        pos, quat, mesh_ref = recover_object_poses(meshes, object_mesh)
        if len(pos) > len(joints):
            raise MotionImportError(f"{meshes}: {len(pos)} object meshes for {len(joints)} frames of {meta['source']}")
        if len(pos) < len(joints):
            # CHOIS pads its windows and writes meshes for the sequence's actual length only.
            meta["frames_trimmed_to_meshes"] = [len(joints), len(pos)]
            joints = joints[: len(pos)]
        fields = dict(object_pos=pos, object_rot=quat, object_mesh=mesh_ref)
        meta["mesh_folder"] = str(meshes)
    elif object_mesh is not None:
        raise MotionImportError("object_mesh: a CHOIS template needs mesh_dir (the per-frame meshes give the object's poses)")
    return HOIMotion(fps=CHOIS_FPS, joints=joints, meta=meta, **fields)


def load_chois(
    path: str | os.PathLike,
    object_mesh: str | os.PathLike | trimesh.Trimesh | None = None,
    mesh_dir: str | os.PathLike | None = None,
    ground_truth: bool = False,
    joint_regressor=None,
) -> list[HOIMotion]:
    """CHOIS results as joints-only ``HOIMotion``s at 30 fps, z up, SMPL 24-joint order.

    Args:
        path: one ``<seq>.npz``, a folder of them, or the results folder CHOIS writes
            (``res_npz_files/<set>/`` and ``objs_single_window_cmp_settings/<set>/``, found
            there), or a long-sequence results folder (meshes only; needs ``joint_regressor``).
        object_mesh: the object template (a mesh file or a ``trimesh.Trimesh``); poses are then
            relative to it.
        mesh_dir: where the per-frame ``.ply`` files are: one sequence's folder, or any folder
            above the ``<seq>_<obj>_sidx_..`` folders (searched). Defaults to the results folder.
            Without meshes the motions carry no object (object metrics say "not available").
        ground_truth: read CHOIS's ground truth (``gt`` npz, ``objs_step_*_gt`` meshes) instead of
            its predictions.
        joint_regressor: SMPL-X ``J_regressor`` (an SMPL-X model ``.npz``, a ``.npy`` or an array)
            for results without npz files.
    """
    path = Path(path)
    roots = [] if mesh_dir is None else [Path(mesh_dir)]
    for root in roots:
        if not root.is_dir():
            raise MotionImportError(f"mesh_dir: {root} is not a folder")
    if path.is_file():
        files = [path]
    elif path.is_dir():
        files = sorted(path.glob("*.npz")) or _npz_files(path, ground_truth)
        if not roots and not any(path.glob("*.npz")):
            roots = [path]
    else:
        raise MotionImportError(f"{path}: no such file or folder")
    if not files:
        return _load_meshes_only(path, roots or [path], object_mesh, ground_truth, joint_regressor)
    motions = []
    for f in files:
        meta = {"method": "chois", "source": str(f), "source_fps": CHOIS_FPS, "ground_truth": bool(ground_truth), "frame": "peer"}
        meshes = _mesh_folder_for(f.stem, roots, ground_truth, required=mesh_dir is not None) if roots else None
        motions.append(_motion(_read_joints(f), meta, meshes, object_mesh))
    return motions


def _load_meshes_only(path: Path, roots: list[Path], object_mesh, ground_truth: bool, joint_regressor) -> list[HOIMotion]:
    folders = [f for root in roots for seq in _seq_folders(root) for f in _mesh_folders(seq, ground_truth)]
    if not folders:
        raise MotionImportError(
            f"{path}: holds no CHOIS results: no <seq>.npz, no res_npz_files/<set>/*.npz and no "
            f"<seq>_<obj>_sidx_<s>_eidx_<e>_sample_cnt_<k>/objs_step_<n>_bs_idx_<b>{'_gt' if ground_truth else ''}/ mesh folders"
        )
    if joint_regressor is None:
        raise MotionImportError(
            f"{path}: CHOIS wrote meshes but no joints here (its long-sequence mode saves no npz); give the SMPL-X "
            "joint regressor (joint_regressor= / --joint-regressor: an SMPL-X model .npz) to recover the joints from the human meshes"
        )
    regressor = read_joint_regressor(joint_regressor)
    motions = []
    for folder in folders:
        meta = {
            "method": "chois",
            "source": str(folder),
            "source_fps": CHOIS_FPS,
            "ground_truth": bool(ground_truth),
            "frame": "peer",
            "joints_from": "human meshes through the given SMPL-X joint regressor",
        }
        motions.append(_motion(joints_from_meshes(folder, regressor), meta, folder, object_mesh))
    return motions
