"""The evaluation API: method strings, options, and the kinematic method."""

from __future__ import annotations

import numpy as np
import pytest

from baselines.evaluate import METHODS, TRACKING_METRICS, EvalOptions, MethodSpec, evaluate, parse_method


def test_method_strings_parse_to_their_kinds():
    assert METHODS == ("kinematic", "pd-playback", "track", "ppo", "zero-action", "random")
    for name in METHODS:
        assert parse_method(name) == MethodSpec(name)
    assert parse_method("ppo:runs/box/best.zip") == MethodSpec("ppo", "runs/box/best.zip")
    assert parse_method("track:test") == MethodSpec("track", "test")
    assert parse_method("chois:/data/chois_out") == MethodSpec("chois", "/data/chois_out")
    assert parse_method("hoidiff:results.npy") == MethodSpec("hoidiff", "results.npy")
    assert parse_method("generic:joints.npy") == MethodSpec("generic", "joints.npy")
    assert parse_method("my_pkg.policies:act") == MethodSpec("callable", "my_pkg.policies:act")


@pytest.mark.parametrize("bad", ["", "walk", "ppo:", "chois:", "not a module:fn", "mod:"])
def test_bad_method_strings_are_refused_with_the_list(bad):
    with pytest.raises(ValueError, match="method"):
        parse_method(bad)


def test_unknown_and_bad_options_name_the_option():
    with pytest.raises(ValueError, match="unknown.*'noise'"):
        EvalOptions.from_kwargs({"noise": 0.1})
    with pytest.raises(ValueError, match="init_noise"):
        EvalOptions.from_kwargs({"init_noise": -1.0})
    with pytest.raises(ValueError, match="action_mode"):
        EvalOptions.from_kwargs({"action_mode": "torque"})
    assert EvalOptions.from_kwargs({"init_noise": 0.05, "video": None}).init_noise == 0.05


def test_kinematic_eval_reproduces_metrics_score_of_the_reference_exactly():
    import metrics
    from baselines.evaluate import evaluate
    from zerohoi_env.tasks import load_task

    bundle = load_task("BoxHold")
    res = evaluate("BoxHold", "kinematic", seed=3)
    assert (res.task, res.method, res.seed, res.outcome) == ("BoxHold", "kinematic", 3, {})
    assert res.scores == metrics.score(bundle.reference, object_mesh=bundle.object_mesh, reference=bundle.reference)
    assert res.scores["MPJPE"]["value"] == 0.0 and res.seconds > 0.0
    assert res.motion.meta["method"] == "kinematic"


def test_chois_import_round_trip_matches_a_direct_score_on_the_same_arrays(tmp_path):
    import numpy as np
    import trimesh

    import metrics
    from baselines.evaluate import evaluate
    from zerohoi_env import rotations as rot
    from zerohoi_env.motion import HOIMotion
    from zerohoi_env.tasks import load_task

    bundle = load_task("BoxHold")
    ref = bundle.reference.slice(0, 20)
    joints = ref.joints.astype(np.float32)
    np.savez(tmp_path / "seq.npz", global_jpos=joints)
    mesh_dir = tmp_path / "meshes"
    mesh_dir.mkdir()
    verts = np.asarray(bundle.object_mesh.vertices)
    for i in range(ref.num_frames):
        posed = verts @ rot.to_matrix(ref.object_rot[i]).T + ref.object_pos[i]
        trimesh.Trimesh(posed, bundle.object_mesh.faces, process=False).export(mesh_dir / f"{i:05d}_object.ply")
    template = tmp_path / "box.ply"
    bundle.object_mesh.export(template)
    res = evaluate("BoxHold", f"chois:{tmp_path / 'seq.npz'}", mesh_dir=str(mesh_dir), object_mesh=str(template))
    assert res.outcome == {}
    direct = metrics.score(
        HOIMotion(fps=30.0, joints=joints, object_pos=ref.object_pos, object_rot=ref.object_rot),
        object_mesh=bundle.object_mesh,
        reference=ref,
    )
    assert set(res.scores) == set(direct)
    for name in direct:
        if name in TRACKING_METRICS:  # unaligned: the importer cannot know it is in the task's frame
            assert res.scores[name]["value"] is None and name in res.not_comparable
        else:
            assert res.scores[name]["value"] == pytest.approx(direct[name]["value"], rel=1e-5, abs=1e-5), name


def test_generic_y_up_joints_of_the_reference_track_it_exactly(tmp_path):
    import numpy as np

    from baselines.evaluate import evaluate
    from zerohoi_env.formats.common import Y_UP_TO_Z_UP
    from zerohoi_env.tasks import load_task

    ref = load_task("BoxHold").reference
    np.save(tmp_path / "j.npy", ref.joints @ Y_UP_TO_Z_UP)  # ours = M theirs  =>  theirs = ours @ M
    res = evaluate("BoxHold", f"generic:{tmp_path / 'j.npy'}", up="y", align="procrustes")
    assert res.scores["MPJPE"]["value"] == pytest.approx(0.0, abs=1e-6)
    assert res.scores["FS"]["value"] == pytest.approx(evaluate("BoxHold", "kinematic").scores["FS"]["value"], abs=1e-9)
    assert res.scores["CP"]["value"] is None  # no object in the file: object metrics are not available


def test_track_method_is_the_tracker_with_the_rollouts_outcome_keys():
    from baselines.track import TrackerConfig, track

    res = evaluate("BoxHold", "track:test", seed=1)
    direct = track("BoxHold", TrackerConfig.test(), 1, progress=False)
    np.testing.assert_array_equal(res.motion.joints, direct.motion.joints)
    out = res.outcome
    assert out["success"] == direct.outcome["success"] and out["episode_len"] == direct.motion.num_frames - 1
    assert out["reference_len"] == 89 and 0.0 <= out["label_agreement"] <= 1.0
    assert out["termination"] in ("", "fall", "unstable") and out["terminated_early"] == (out["termination"] != "")
    with pytest.raises(ValueError, match="unknown preset"):
        evaluate("BoxHold", "track:fastest")
