"""CHOIS and HOI-Diff results in the layouts the peers write (see peer_corpus), against the motions
that produced them."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from metrics.fs import foot_sliding
from tests.zerohoi_env.formats.conftest import asymmetric_object, known_motion, object_track
from tests.zerohoi_env.formats.peer_corpus import hoidiff_rows, hoidiff_track, posed, smplx_like_body, write_chois_results
from zerohoi_env import rotations as rot
from zerohoi_env.formats import MotionImportError, align_motion, load_chois, load_hoidiff
from zerohoi_env.formats.common import HAND_OFFSET_M, LOWEST_JOINT_HEIGHT_M
from zerohoi_env.motion import HOIMotion, MotionFormatError


def _vertex_error_m(motion: HOIMotion, local_verts: np.ndarray, mesh: trimesh.Trimesh, pos, quat) -> float:
    want = np.stack([posed(mesh, pos[i], quat[i]).vertices for i in range(len(pos))])
    return float(np.abs(motion.object_vertices(local_verts) - want).max())


@pytest.fixture
def chois_root(tmp_path):
    """A CHOIS single-window results folder: one predicted sequence with its ground truth."""
    _, _, joints = known_motion(14, seed=3)
    _, _, gt_joints = known_motion(14, seed=4)
    mesh = asymmetric_object()
    pred, gt = object_track(14, seed=1), object_track(14, seed=2)
    write_chois_results(tmp_path, "sub16_largebox_005", "largebox", joints, mesh, pred, gt, gt_joints=gt_joints)
    return tmp_path, joints, gt_joints, mesh, pred, gt


def test_chois_results_folder_finds_npz_two_levels_down_and_the_mesh_folder_by_pattern(chois_root):
    root, joints, _, mesh, (pos, quat), _ = chois_root
    (m,) = load_chois(root)
    assert np.abs(m.joints - joints).max() <= 2e-3 and m.fps == 30.0
    assert m.meta["mesh_folder"].endswith("sub16_largebox_005_largebox_sidx_0_eidx_13_sample_cnt_0/objs_step_10_bs_idx_0")
    first = np.asarray(trimesh.load(root / m.meta["mesh_folder"] / "00000_object.ply", process=False).vertices)
    assert _vertex_error_m(m, first, mesh, pos, quat) <= 1e-3
    # FS of the import is CHOIS's FS of the joints that produced it (the float32 file aside).
    assert foot_sliding(m.joints, 30.0) == pytest.approx(foot_sliding(joints.astype(np.float32).astype(np.float64), 30.0), abs=1e-9)


def test_chois_ground_truth_meshes_are_refused_with_predictions_and_read_with_ground_truth(chois_root):
    root, _, gt_joints, mesh, _, (gt_pos, gt_quat) = chois_root
    gt_folder = next(root.rglob("objs_step_10_bs_idx_0_gt"))
    npz = root / "res_npz_files" / "chois" / "sub16_largebox_005.npz"
    with pytest.raises(MotionImportError, match="ground-truth object meshes.*--ground-truth"):
        load_chois(npz, mesh_dir=gt_folder)
    (m,) = load_chois(root, ground_truth=True)
    assert m.meta["source"].endswith("gt/sub16_largebox_005.npz") and m.meta["ground_truth"] is True
    assert np.abs(m.joints - gt_joints).max() <= 2e-3
    first = np.asarray(trimesh.load(gt_folder / "00000_object.ply", process=False).vertices)
    assert _vertex_error_m(m, first, mesh, gt_pos, gt_quat) <= 1e-3


def test_chois_template_given_as_a_trimesh_gives_poses_relative_to_it(chois_root):
    root, _, _, mesh, (pos, quat), _ = chois_root
    (m,) = load_chois(root, object_mesh=mesh)
    assert m.object_mesh is mesh
    np.testing.assert_allclose(m.object_pos, pos, atol=1e-5)
    assert np.degrees(rot.angle_between(m.object_rot, quat)).max() < 1e-3


def test_chois_several_result_sets_and_a_mesh_dir_without_the_sequence_are_named(chois_root, tmp_path_factory):
    root, joints, _, mesh, pred, _ = chois_root
    write_chois_results(root, "sub16_largebox_005", "largebox", joints, mesh, pred, set_name="chois_wo_guidance")
    with pytest.raises(MotionImportError, match="several CHOIS result sets.*chois_wo_guidance"):
        load_chois(root)
    empty = tmp_path_factory.mktemp("empty")
    with pytest.raises(MotionImportError, match="no per-frame meshes for sub16_largebox_005"):
        load_chois(root / "res_npz_files" / "chois", mesh_dir=empty)
    with pytest.raises(MotionImportError, match="holds no CHOIS results"):
        load_chois(empty)


def test_chois_long_sequence_meshes_need_the_smplx_regressor_and_then_give_the_joints(tmp_path):
    _, _, joints = known_motion(10, seed=5)
    mesh = asymmetric_object()
    pos, quat = object_track(10, seed=6)
    write_chois_results(tmp_path, "sub17_woodchair_055", "woodchair", joints, mesh, (pos, quat), with_npz=False)
    with pytest.raises(MotionImportError, match="long-sequence mode saves no npz.*joint_regressor"):
        load_chois(tmp_path)
    _, _, regressor = smplx_like_body(joints)
    (tmp_path / "models").mkdir()
    np.savez(tmp_path / "models" / "SMPLX_MALE.npz", J_regressor=regressor)
    (m,) = load_chois(tmp_path, joint_regressor=tmp_path / "models" / "SMPLX_MALE.npz", object_mesh=mesh)
    assert np.abs(m.joints - joints).max() <= 2e-3
    assert _vertex_error_m(m, np.asarray(mesh.vertices), mesh, pos, quat) <= 1e-3


def _hoidiff_corpus(tmp_path, version: str, n: int = 2, frames: int = 21):
    """A results.npy as ``local_generate_obj.py`` saves it, with the meshes where that version looks."""
    mesh = asymmetric_object()
    mesh.apply_translation((0.08, -0.05, 0.09))  # the vertex mean is 13 cm off the origin
    if version == "2024":
        mesh_path = tmp_path / "object_mesh" / "boxmedium" / "boxmedium_f1000.ply"
        mesh_dir = tmp_path / "object_mesh"
        centre = np.asarray(mesh.vertices).mean(axis=0)
    else:
        mesh_path = tmp_path / "dataset" / "behave_t2m" / "object_mesh" / "boxmedium" / "boxmedium.obj"
        mesh_dir = tmp_path / "dataset"
        centre = np.zeros(3)
    mesh_path.parent.mkdir(parents=True)
    mesh.export(mesh_path)
    rows, tracks, truth = [], [], []
    for k in range(n):
        _, _, joints = known_motion(frames, seed=k)
        joints[..., 2] += LOWEST_JOINT_HEIGHT_M - joints[..., 2].min()  # our floor convention
        pos, quat = object_track(frames, seed=k + 5)
        rows.append(hoidiff_rows(joints, LOWEST_JOINT_HEIGHT_M))
        tracks.append(hoidiff_track(pos, quat, centre, LOWEST_JOINT_HEIGHT_M))
        truth.append((joints, pos, quat))
    seqs = ["Date03_Sub04_boxmedium", "Date03_Sub05_boxmedium"][:n]
    data = {
        "motion": np.stack(rows).astype(np.float32),
        "motion_obj": np.stack(tracks).astype(np.float32),
        "text": ["a person lifts a box"] * n,
        "lengths": np.full(n, frames),
        "num_samples": n,
        "num_repetitions": 1,
        "obj_name": seqs if version == "2024" else [seqs],
    }
    if version == "head":
        data["dataset"] = ["behave"] * n
    np.save(tmp_path / "results.npy", data, allow_pickle=True)
    return tmp_path / "results.npy", mesh_dir, mesh, truth


@pytest.mark.parametrize("version", ["2024", "head"])
def test_hoidiff_versions_import_with_their_mesh_lookup_centring_and_floor(tmp_path, version):
    path, mesh_dir, mesh, truth = _hoidiff_corpus(tmp_path, version)
    motions = load_hoidiff(path, mesh_dir=mesh_dir)
    assert len(motions) == 2
    local = np.asarray(trimesh.load(motions[0].object_mesh, process=False).vertices)
    for m, (joints, pos, quat) in zip(motions, truth):
        assert m.meta["hoidiff_version"] == version and m.meta["object"] == "boxmedium"
        assert m.meta["object_centred_on_vertex_mean"] is (version == "2024")
        assert m.meta["floor_shift_m"] == LOWEST_JOINT_HEIGHT_M
        back = m.resample(20.0)  # the file's rate, so that frames correspond
        assert np.abs(back.joints[:, :22] - joints[:, :22]).max() <= 2e-3
        assert _vertex_error_m(back, local, mesh, pos, quat) <= 1e-3


def test_hoidiff_head_file_read_as_2024_puts_the_object_off_by_the_centring(tmp_path):
    path, mesh_dir, mesh, _ = _hoidiff_corpus(tmp_path, "head", n=1)
    (m,) = load_hoidiff(path, mesh_dir=mesh_dir, hoidiff_version="head")
    (wrong,) = load_hoidiff(path, object_mesh=mesh, hoidiff_version="2024")
    offset = np.linalg.norm(wrong.object_pos - m.object_pos, axis=-1)
    np.testing.assert_allclose(offset, np.linalg.norm(np.asarray(mesh.vertices).mean(axis=0)), atol=1e-5)
    assert offset.min() > 0.12


def test_hoidiff_names_map_to_meshes_as_each_version_does(tmp_path):
    path, mesh_dir, _, _ = _hoidiff_corpus(tmp_path / "a", "2024")
    m = load_hoidiff(path, mesh_dir=mesh_dir)
    assert [x.meta["obj_name"] for x in m] == ["Date03_Sub04_boxmedium", "Date03_Sub05_boxmedium"]
    assert m[0].object_mesh.endswith("object_mesh/boxmedium/boxmedium_f1000.ply")
    path, mesh_dir, _, _ = _hoidiff_corpus(tmp_path / "b", "head")
    m = load_hoidiff(path, mesh_dir=mesh_dir)  # obj_name: one list per repetition, plus "dataset"
    assert [x.meta["repetition"] for x in m] == [0, 0] and m[0].meta["dataset"] == "behave"
    assert m[0].object_mesh.endswith("behave_t2m/object_mesh/boxmedium/boxmedium.obj")
    with pytest.raises(MotionImportError, match="no mesh for object 'boxmedium'"):
        load_hoidiff(path, mesh_dir=mesh_dir, hoidiff_version="2024")


def test_hoidiff_floor_and_hand_points_follow_our_convention_and_are_recorded(tmp_path):
    path, _, _, _ = _hoidiff_corpus(tmp_path, "2024", n=1)
    (m,) = load_hoidiff(path)
    assert m.joints[..., 2].min() == pytest.approx(LOWEST_JOINT_HEIGHT_M, abs=1e-3)
    assert "guessed" in m.meta["hand_points"]
    fore = m.joints[:, 20] - m.joints[:, 18]
    np.testing.assert_allclose(np.linalg.norm(m.joints[:, 22] - m.joints[:, 20], axis=-1), HAND_OFFSET_M, atol=1e-4)
    assert np.all(np.einsum("ti,ti->t", fore, m.joints[:, 22] - m.joints[:, 20]) > 0)


def _rigidly_moved(motion: HOIMotion, r: np.ndarray, t: np.ndarray) -> HOIMotion:
    q = rot.from_matrix(r)
    return HOIMotion(
        fps=motion.fps,
        joints=motion.joints @ r.T + t,
        object_pos=motion.object_pos @ r.T + t,
        object_rot=rot.multiply(q, motion.object_rot),
    )


def test_procrustes_recovers_a_known_rigid_transform_to_a_millimetre():
    _, _, joints = known_motion(20, seed=7)
    pos, quat = object_track(20)
    reference = HOIMotion(fps=30.0, joints=joints, object_pos=pos, object_rot=quat)
    r = rot.to_matrix(rot.from_axis_angle(np.array([0.3, -0.2, 1.9])))
    peer = _rigidly_moved(reference, r, np.array([2.0, -1.5, 0.4]))
    aligned = align_motion(peer, reference, "procrustes")
    assert np.abs(aligned.joints - joints).max() <= 1e-3 and np.abs(aligned.object_pos - pos).max() <= 1e-3
    np.testing.assert_allclose(np.array(aligned.meta["align"]["rotation"]), r.T, atol=1e-6)


def test_first_frame_alignment_matches_heading_and_pelvis_and_keeps_heights():
    _, _, joints = known_motion(20, seed=8)
    pos, quat = object_track(20)
    reference = HOIMotion(fps=30.0, joints=joints, object_pos=pos, object_rot=quat)
    yaw = 2.4
    r = rot.to_matrix(rot.from_axis_angle(np.array([0.0, 0.0, yaw])))
    peer = _rigidly_moved(reference, r, np.array([-3.0, 1.0, 0.0]))
    aligned = align_motion(peer, reference, "first-frame")
    assert np.abs(aligned.joints - joints).max() <= 1e-6
    assert aligned.meta["frame"] == "task"
    with pytest.raises(MotionFormatError, match="align"):
        align_motion(peer, reference, "icp")
