"""Imported motions in evaluate: frames (not comparable unless aligned), frame-rate warnings, and
refinement in physics."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from baselines.evaluate import TRACKING_METRICS, ImportPlausibilityWarning, evaluate
from zerohoi_env import rotations as rot
from zerohoi_env.tasks import load_task


def _chois_in_peer_frame(tmp_path, frames: int = 40, push_m: float = 0.0):
    """BoxHold's reference written as a CHOIS result, turned and moved as CHOIS's window frame
    would be; ``push_m`` moves the object down into the hands (BoxHold carries it on its upturned
    palms, which the reference keeps 4.5 mm below the box)."""
    bundle = load_task("BoxHold")
    ref = bundle.reference.slice(0, frames)
    r = rot.to_matrix(rot.from_axis_angle(np.array([0.0, 0.0, 1.2])))
    t = np.array([1.5, -0.7, 0.0])
    obj_pos = ref.object_pos - [0.0, 0.0, push_m]
    np.savez(tmp_path / "seq.npz", seq_name="seq", global_jpos=(ref.joints @ r.T + t).astype(np.float32))
    meshes = tmp_path / "meshes"
    meshes.mkdir()
    verts = np.asarray(bundle.object_mesh.vertices)
    for i in range(frames):
        world = verts @ (r @ rot.to_matrix(ref.object_rot[i])).T + (r @ obj_pos[i] + t)
        trimesh.Trimesh(world, bundle.object_mesh.faces, process=False).export(meshes / f"{i:05d}_object.ply")
    return bundle, tmp_path / "seq.npz", meshes


def test_unaligned_tracking_metrics_are_refused_and_aligned_ones_recover_the_reference(tmp_path):
    bundle, npz, meshes = _chois_in_peer_frame(tmp_path)
    res = evaluate(bundle, f"chois:{npz}", mesh_dir=str(meshes), object_mesh=bundle.object_mesh)
    for name in TRACKING_METRICS:
        assert res.scores[name]["value"] is None
        assert res.not_comparable[name].startswith("not comparable") and "--align" in res.not_comparable[name]
    assert res.to_json()["not_comparable"] == res.not_comparable
    assert res.scores["CP"]["value"] is not None  # frame-free metrics are kept
    aligned = evaluate(bundle, f"chois:{npz}", mesh_dir=str(meshes), object_mesh=bundle.object_mesh, align="first-frame")
    assert aligned.not_comparable == {}
    assert aligned.scores["MPJPE"]["value"] < 1.0  # mm: float32 files
    assert aligned.scores["object_rot_error"]["value"] < 0.01
    assert aligned.scores["FS"]["value"] == pytest.approx(res.scores["FS"]["value"], abs=1e-6)


def test_align_and_refine_are_for_imports_only():
    with pytest.raises(ValueError, match="only imported motions"):
        evaluate("BoxHold", "kinematic", align="procrustes")
    with pytest.raises(ValueError, match="align: expected one of"):
        evaluate("BoxHold", "kinematic", align="icp")


def test_a_hoidiff_file_read_at_the_wrong_fps_is_warned_about(tmp_path):
    from zerohoi_env.formats.common import Y_UP_TO_Z_UP

    ref = load_task("BoxHold").reference
    joints = ref.joints[::3, :22]  # 10 fps frames of a 30 fps motion
    data = {"motion": np.transpose(joints @ Y_UP_TO_Z_UP, (1, 2, 0))[None].astype(np.float32), "lengths": np.array([len(joints)])}
    np.save(tmp_path / "results.npy", data, allow_pickle=True)
    with pytest.warns(ImportPlausibilityWarning, match="hoidiff writes 20 fps, but 30 was given"):
        res = evaluate("BoxHold", f"hoidiff:{tmp_path / 'results.npy'}", fps=30.0)
    assert any("20 fps" in w for w in res.warnings)


def test_refine_pd_reports_both_rows_and_lowers_the_interpenetration(tmp_path):
    bundle, npz, meshes = _chois_in_peer_frame(tmp_path, frames=30, push_m=0.06)
    res = evaluate(bundle, f"chois:{npz}", mesh_dir=str(meshes), object_mesh=bundle.object_mesh, refine="pd")
    ref = res.refined
    assert ref["mode"] == "pd" and set(ref["before"]) == set(ref["after"]) == {"FS", "IV", "CP"}
    assert ref["before"]["IV"] > 0.0
    assert ref["after"]["IV"] < ref["before"]["IV"]
    assert res.refined_motion.num_frames > 1 and res.to_json()["refined"]["after"] == ref["after"]


def test_a_refine_suffix_makes_the_refined_motion_a_method_of_its_own(tmp_path):
    bundle, npz, meshes = _chois_in_peer_frame(tmp_path, frames=30, push_m=0.06)
    both = evaluate(bundle, f"chois:{npz}", mesh_dir=str(meshes), object_mesh=bundle.object_mesh, refine="pd")
    refined = evaluate(bundle, f"chois:{npz}+refine:pd", mesh_dir=str(meshes), object_mesh=bundle.object_mesh)
    np.testing.assert_array_equal(refined.motion.joints, both.refined_motion.joints)
    assert refined.scores["IV"]["value"] == pytest.approx(both.refined["after"]["IV"])
    assert refined.outcome == both.refined["outcome"] and refined.motion.meta["method"] == refined.method
    assert all(refined.scores[name]["value"] is None for name in TRACKING_METRICS)  # not aligned
    with pytest.raises(ValueError, match="follows an imported method"):
        evaluate(bundle, "kinematic+refine:pd")
