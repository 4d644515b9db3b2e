"""A test corpus written the way CHOIS and HOI-Diff write their results, from known motions.

CHOIS: ``trainer_chois.py`` (``prep_res_folders``, ``cond_sample_res``, ``gen_vis_res_generic``):
``res_npz_files/chois/<seq>.npz`` (``seq_name``, ``global_jpos`` float32) and
``objs_single_window_cmp_settings/chois/<seq>_<obj>_sidx_<s>_eidx_<e>_sample_cnt_0/
objs_step_<n>_bs_idx_0[_gt]/%05d.ply, %05d_object.ply``. HOI-Diff: ``sample/local_generate_obj.py``'s
``save_dict`` and ``visualize/vis_utils.py``'s posing (2024: centred on the vertex mean; head: not).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh

from zerohoi_env import rotations as rot
from zerohoi_env.formats.common import Y_UP_TO_Z_UP


def posed(mesh: trimesh.Trimesh, pos: np.ndarray, quat: np.ndarray) -> trimesh.Trimesh:
    out = mesh.copy()
    out.vertices = np.asarray(mesh.vertices) @ rot.to_matrix(quat).T + pos
    return out


def smplx_like_body(joints: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A stand-in SMPL-X body: per frame 55 x 3 vertices (a small triangle around each of 55
    joints, CHOIS's 24 at SMPL-X indices 0-21, 28, 43) and the (55, 165) regressor that averages
    each triangle. Returns (vertices (T, 165, 3), faces (55, 3), regressor)."""
    t = joints.shape[0]
    full = np.repeat(joints[:, 20:21], 55, axis=1)  # unused SMPL-X joints sit at the left wrist
    full[:, :22] = joints[:, :22]
    full[:, 28], full[:, 43] = joints[:, 22], joints[:, 23]
    tri = np.array([[0.01, 0.0, 0.0], [-0.005, 0.008, 0.0], [-0.005, -0.008, 0.001]])
    tri -= tri.mean(axis=0)
    verts = (full[:, :, None, :] + tri).reshape(t, 165, 3)
    regressor = np.zeros((55, 165))
    for j in range(55):
        regressor[j, 3 * j : 3 * j + 3] = 1.0 / 3.0
    faces = np.arange(165).reshape(55, 3)
    return verts, faces, regressor


def write_chois_results(
    root: Path,
    seq: str,
    obj: str,
    joints: np.ndarray,
    mesh: trimesh.Trimesh,
    pred_track: tuple[np.ndarray, np.ndarray],
    gt_track: tuple[np.ndarray, np.ndarray] | None = None,
    gt_joints: np.ndarray | None = None,
    with_npz: bool = True,
    step: str = "10",
    set_name: str = "chois",
) -> Path:
    """One CHOIS sequence in ``root``; returns the prediction's mesh folder."""
    if with_npz:
        npz_dir = root / "res_npz_files" / set_name
        npz_dir.mkdir(parents=True, exist_ok=True)
        np.savez(npz_dir / f"{seq}.npz", seq_name=seq, global_jpos=joints.astype(np.float32))
        if gt_joints is not None:
            (root / "res_npz_files" / "gt").mkdir(parents=True, exist_ok=True)
            np.savez(root / "res_npz_files" / "gt" / f"{seq}.npz", seq_name=seq, global_jpos=gt_joints.astype(np.float32))
    n = len(pred_track[0])
    seq_dir = root / "objs_single_window_cmp_settings" / set_name / f"{seq}_{obj}_sidx_0_eidx_{n - 1}_sample_cnt_0"
    folders = {"": (pred_track, joints)}
    if gt_track is not None:
        folders["_gt"] = (gt_track, joints if gt_joints is None else gt_joints)
    for suffix, ((pos, quat), body_joints) in folders.items():
        out = seq_dir / f"objs_step_{step}_bs_idx_0{suffix}"
        out.mkdir(parents=True)
        verts, faces, _ = smplx_like_body(body_joints)
        for i in range(len(pos)):
            posed(mesh, pos[i], quat[i]).export(out / f"{i:05d}_object.ply")
            trimesh.Trimesh(verts[i], faces, process=False).export(out / f"{i:05d}.ply")
    balls = seq_dir / f"ball_objs_step_{step}_bs_idx_0"
    balls.mkdir()
    trimesh.creation.icosphere(subdivisions=1, radius=0.05).export(balls / "00000_object.ply")
    return seq_dir / f"objs_step_{step}_bs_idx_0"


def hoidiff_rows(joints_z_up: np.ndarray, floor_m: float) -> np.ndarray:
    """Our z-up joints (T, 24, 3) as a HOI-Diff ``motion`` row (22, 3, T): y up, the floor at 0."""
    shifted = joints_z_up[:, :22] - np.array([0.0, 0.0, floor_m])
    return np.transpose(shifted @ Y_UP_TO_Z_UP, (1, 2, 0))  # ours = M theirs  =>  theirs = ours @ M


def hoidiff_track(pos: np.ndarray, quat: np.ndarray, centre: np.ndarray, floor_m: float) -> np.ndarray:
    """Our z-up pose ``world_z = R_z v + p`` of the mesh file's vertices ``v`` as HOI-Diff's (1, 6, T)
    track of that mesh centred on ``centre``: ``world_y = R_y (v - c) + t_y`` is ``world_z``
    rotated to y up with the floor at 0, so ``R_y = M^T R_z`` and ``t_y = M^T (p + R_z c - h)``."""
    r_z = rot.to_matrix(quat)
    r_y = Y_UP_TO_Z_UP.T @ r_z
    t_y = (pos + np.einsum("tij,j->ti", r_z, centre) - np.array([0.0, 0.0, floor_m])) @ Y_UP_TO_Z_UP
    aa = rot.to_axis_angle(rot.from_matrix(r_y))
    return np.concatenate([aa, t_y], axis=1).T[None]
