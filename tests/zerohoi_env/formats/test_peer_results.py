"""CHOIS, HOI-Diff and generic importers on files written here in each project's format."""

from __future__ import annotations

import os
import pickle

import numpy as np
import pytest
import trimesh

from tests.zerohoi_env.formats.conftest import asymmetric_object, known_motion, object_track
from zerohoi_env import rotations as rot
from zerohoi_env.formats import UnsafePickleError, load_chois, load_generic, load_hoidiff
from zerohoi_env.formats.common import HAND_OFFSET_M, LOWEST_JOINT_HEIGHT_M, Y_UP_TO_Z_UP
from zerohoi_env.formats.safe_pickle import load_pickled_npy


def _pose(mesh: trimesh.Trimesh, pos: np.ndarray, quat: np.ndarray) -> trimesh.Trimesh:
    out = mesh.copy()
    out.vertices = np.asarray(mesh.vertices) @ rot.to_matrix(quat).T + pos
    return out


def _write_chois(folder, name, joints, obj_pos=None, obj_rot=None, mesh=None):
    folder.mkdir(parents=True, exist_ok=True)
    np.savez(folder / f"{name}.npz", global_jpos=joints.astype(np.float32))
    if obj_pos is None:
        return None
    seq = folder / "meshes" / name
    seq.mkdir(parents=True)
    for i in range(len(obj_pos)):
        _pose(mesh, obj_pos[i], obj_rot[i]).export(seq / f"{i:05d}_object.ply")
        trimesh.creation.icosphere(subdivisions=1, radius=0.3).export(seq / f"{i:05d}.ply")
    return seq


def test_chois_npz_and_object_meshes_give_joints_and_poses(tmp_path):
    _, _, joints = known_motion(8)
    pos, quat = object_track(8)
    mesh = asymmetric_object()
    seq = _write_chois(tmp_path, "seq_0", joints, pos, quat, mesh)
    (m,) = load_chois(tmp_path / "seq_0.npz", mesh_dir=seq)
    assert m.fps == 30.0 and m.num_frames == 8 and m.meta["method"] == "chois"
    np.testing.assert_allclose(m.joints, joints, atol=1e-6)
    # The local frame is the first mesh's: posing its vertices reproduces every frame's mesh.
    first = trimesh.load(seq / "00000_object.ply", process=False)
    got = m.object_vertices(np.asarray(first.vertices))
    want = np.stack([_pose(mesh, pos[i], quat[i]).vertices for i in range(8)])
    np.testing.assert_allclose(got, want, atol=1e-5)
    assert m.object_mesh == str(seq / "00000_object.ply")


def test_chois_template_without_vertex_correspondence_is_registered_by_icp(tmp_path):
    _, _, joints = known_motion(3)
    pos, quat = object_track(3)
    mesh = asymmetric_object()
    seq = _write_chois(tmp_path, "seq_0", joints, pos, quat, mesh)
    template = tmp_path / "template.ply"
    mesh.subdivide().export(template)
    (m,) = load_chois(tmp_path / "seq_0.npz", object_mesh=template, mesh_dir=seq)
    np.testing.assert_allclose(m.object_pos, pos, atol=1e-3)
    assert np.degrees(rot.angle_between(m.object_rot, quat)).max() < 0.5


def test_chois_folder_of_sequences_and_a_motion_without_object(tmp_path):
    for k in range(2):
        _write_chois(tmp_path, f"seq_{k}", known_motion(6, seed=k)[2])
    motions = load_chois(tmp_path)
    assert [m.meta["source"].endswith(f"seq_{k}.npz") for k, m in enumerate(motions)] == [True, True]
    assert not any(m.has_object for m in motions)
    np.savez(tmp_path / "bad.npz", jpos=np.zeros((4, 24, 3)))
    with pytest.raises(ValueError, match="global_jpos"):
        load_chois(tmp_path / "bad.npz")


def _hoidiff_dict(n=2, frames=10, mesh=None):
    """A HOI-Diff results dict from known z-up joints and object poses (converted to y up)."""
    samples, tracks, truth = [], [], []
    mean = np.asarray(mesh.vertices).mean(axis=0)
    for k in range(n):
        _, _, joints = known_motion(frames, seed=k)
        pos, quat = object_track(frames, seed=k + 5)
        y_up = joints[:, :22] @ Y_UP_TO_Z_UP  # ours = M theirs  =>  theirs = ours @ M
        samples.append(np.transpose(y_up, (1, 2, 0)))
        # HOI-Diff: world_yup = (v - mean) @ R^T + t, chosen here so that it equals our z-up pose.
        r_zup = rot.to_matrix(quat)
        r_yup = Y_UP_TO_Z_UP.T @ r_zup @ Y_UP_TO_Z_UP
        t_yup = (pos + np.einsum("tij,j->ti", r_zup, Y_UP_TO_Z_UP @ mean)) @ Y_UP_TO_Z_UP
        aa = rot.to_axis_angle(rot.from_matrix(r_yup))
        tracks.append(np.concatenate([aa, t_yup], axis=1).T[None])
        truth.append((joints, pos, quat, r_yup, t_yup))
    data = {
        "motion": np.stack(samples).astype(np.float32),
        "motion_obj": np.stack(tracks).astype(np.float32),
        "text": ["a person lifts a box"] * n,
        "lengths": np.array([frames, frames - 2][:n]),
        "obj_name": ["boxlarge"] * n,
        "num_samples": n,
        "num_repetitions": 1,
    }
    return data, truth


def test_hoidiff_results_convert_to_z_up_with_hands_and_object(tmp_path):
    mesh = asymmetric_object()
    mesh.apply_translation((0.05, -0.02, 0.03))  # HOI-Diff centres at the vertex mean: make it matter
    (tmp_path / "meshes").mkdir()
    mesh.export(tmp_path / "meshes" / "boxlarge.obj")
    data, truth = _hoidiff_dict(mesh=mesh)
    np.save(tmp_path / "results.npy", data, allow_pickle=True)
    motions = load_hoidiff(tmp_path / "results.npy", fps=30.0, mesh_dir=tmp_path / "meshes")
    assert [m.num_frames for m in motions] == [10, 8]
    verts = np.asarray(trimesh.load(tmp_path / "meshes" / "boxlarge.obj", process=False).vertices)
    for m, (joints, _, _, r_yup, t_yup) in zip(motions, truth):
        n = m.num_frames
        lift = np.array([0.0, 0.0, LOWEST_JOINT_HEIGHT_M])  # HOI-Diff's floor (lowest joint at 0) to ours
        np.testing.assert_allclose(m.joints[:, :22], joints[:n, :22] + lift, atol=1e-5)
        fore = m.joints[:, 21] - m.joints[:, 19]
        np.testing.assert_allclose(
            m.joints[:, 23], m.joints[:, 21] + HAND_OFFSET_M * fore / np.linalg.norm(fore, axis=-1, keepdims=True), atol=1e-9
        )
        # World points by HOI-Diff's own rule, then rotated to z up.
        want = ((verts - verts.mean(axis=0)) @ np.transpose(r_yup[:n], (0, 2, 1)) + t_yup[:n, None]) @ Y_UP_TO_Z_UP.T + lift
        np.testing.assert_allclose(m.object_vertices(verts), want, atol=1e-4)
        assert m.meta["text"] == "a person lifts a box" and m.object_mesh.endswith("boxlarge.obj")


def test_hoidiff_default_rate_is_resampled_from_20_to_30_fps(tmp_path):
    data, _ = _hoidiff_dict(n=1, frames=21, mesh=asymmetric_object())
    np.save(tmp_path / "results.npy", data, allow_pickle=True)
    (m,) = load_hoidiff(tmp_path / "results.npy")
    assert m.fps == 30.0 and m.num_frames == 31 and not m.has_object  # 1 s at 30 fps; no mesh given


class _Exploit:
    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


def test_hoidiff_file_with_a_forbidden_object_is_refused_unexecuted(tmp_path):
    marker = tmp_path / "pwned"
    data, _ = _hoidiff_dict(n=1, mesh=asymmetric_object())
    data["text"] = [_Exploit(marker)]
    np.save(tmp_path / "results.npy", data, allow_pickle=True)
    with pytest.raises(UnsafePickleError, match="system"):
        load_hoidiff(tmp_path / "results.npy")
    assert not marker.exists()


def test_numpy_1x_pickles_are_admitted(tmp_path):
    payload = np.array({"motion": np.arange(6.0).reshape(2, 3), "n": 3}, dtype=object)
    raw = pickle.dumps(payload, protocol=2)
    raw = raw.replace(b"numpy._core.multiarray", b"numpy.core.multiarray")
    assert b"numpy.core.multiarray\n_reconstruct" in raw
    path = tmp_path / "old.npy"
    with open(path, "wb") as fh:
        np.lib.format.write_array_header_1_0(fh, {"descr": "|O", "fortran_order": False, "shape": ()})
        fh.write(raw)
    got = load_pickled_npy(path)
    np.testing.assert_array_equal(got["motion"], np.arange(6.0).reshape(2, 3))
    assert got["n"] == 3


def test_generic_y_up_22_joints_at_20_fps(tmp_path):
    _, _, joints = known_motion(21)
    np.save(tmp_path / "j.npy", joints[:, :22] @ Y_UP_TO_Z_UP)
    m = load_generic(tmp_path / "j.npy", fps=20.0, up="y")
    assert m.fps == 30.0 and m.num_frames == 31
    np.testing.assert_allclose(m.joints[0, :22], joints[0, :22], atol=1e-9)
    np.testing.assert_allclose(m.joints[-1, :22], joints[-1, :22], atol=1e-9)
    pos, quat = object_track(21)
    np.savez(tmp_path / "h.npz", joints=joints, object_pos=pos, object_rot=rot.to_matrix(quat))
    m = load_generic(tmp_path / "h.npz", fps=30.0 * 21 / 21)
    assert m.num_frames == 21
    np.testing.assert_allclose(m.object_rot, rot.positive_w(quat), atol=1e-9)
    with pytest.raises(ValueError, match="up"):
        load_generic(tmp_path / "j.npy", up="x")
