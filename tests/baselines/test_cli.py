"""``zerohoi eval`` and ``zerohoi export chois-waypoints`` through the console entry point."""

from __future__ import annotations

import json

import numpy as np

from zerohoi_env import rotations as rot
from zerohoi_env.cli import main
from zerohoi_env.motion import HOIMotion
from zerohoi_env.objects import mass_properties
from zerohoi_env.tasks import load_task


def test_eval_kinematic_json_saves_the_motion_next_to_its_metrics(tmp_path, capsys):
    assert main(["eval", "--task", "BoxHold", "--method", "kinematic", "--json", "--out", str(tmp_path)]) == 0
    printed = json.loads(capsys.readouterr().out)
    assert printed["method"] == "kinematic" and printed["outcome"] == {}
    saved = HOIMotion.load(printed["motion_file"])
    np.testing.assert_allclose(saved.joints, load_task("BoxHold").reference.joints, atol=1e-5)
    record = json.loads((tmp_path / "BoxHold__kinematic__seed0.json").read_text())
    assert record["scores"] == printed["scores"]


def test_eval_with_a_bad_method_is_a_one_line_error(capsys):
    assert main(["eval", "--task", "BoxHold", "--method", "walk"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "unknown method 'walk'" in err[0]


def test_export_chois_waypoints_gives_the_object_centre_at_the_milestones(tmp_path):
    out = tmp_path / "wp.json"
    assert main(["export", "chois-waypoints", "BoxHold", "--out", str(out)]) == 0
    data = json.loads(out.read_text())
    bundle = load_task("BoxHold")
    ref, frames = bundle.reference, bundle.milestone_frames
    com = mass_properties(bundle.object_mesh).com
    want = np.array([rot.rotate(ref.object_rot[f], com) + ref.object_pos[f] for f in frames])
    assert data["format"] == "zerohoi-chois-waypoints-v1" and data["seq_len"] == ref.num_frames
    assert data["waypoints"]["frames"] == frames.tolist()
    np.testing.assert_allclose(data["waypoints"]["obj_com_pos"], want, atol=1e-9)
    np.testing.assert_allclose(data["waypoints"]["obj_com_pos_xy"], want[:, :2], atol=1e-9)
    np.testing.assert_allclose(data["init"]["global_jpos"], ref.joints[0], atol=1e-9)
    assert data["text"] == bundle.prompt


def test_eval_says_why_an_episode_failed_and_score_finds_the_mesh(tmp_path, capsys):
    assert main(["eval", "--task", "BoxHold", "--method", "zero-action", "--out", str(tmp_path)]) == 0
    printed = capsys.readouterr().out
    record = json.loads((tmp_path / "BoxHold__zero-action__seed0.json").read_text())
    outcome = record["outcome"]
    assert outcome["success"] is False and outcome["terminated_early"]  # the rest pose lets the box fall
    assert (
        f"success            no (terminated at frame {outcome['episode_len']} of {outcome['reference_len']}: {outcome['termination']}, "
        in printed
    )
    motion = HOIMotion.load(record["motion_file"])
    assert motion.meta["task"] == "BoxHold" and motion.object_mesh.endswith("BoxHold/object.obj")
    assert main(["score", record["motion_file"], "--json"]) == 0
    scored = json.loads(capsys.readouterr().out)["metrics"]
    assert scored["IV"]["value"] == record["scores"]["IV"]["value"] is not None  # no --object needed
    assert "needs --reference" in scored["MPJPE"]["reason"]


def test_eval_keeps_an_earlier_motion_unless_overwrite(tmp_path, capsys):
    args = ["eval", "--task", "BoxHold", "--method", "kinematic", "--out", str(tmp_path)]
    assert main(args) == 0
    before = (tmp_path / "BoxHold__kinematic__seed0.npz").read_bytes()
    (tmp_path / "notes.txt").write_text("mine")
    capsys.readouterr()
    assert main(args) == 2
    assert "BoxHold__kinematic__seed0.npz exists" in capsys.readouterr().err
    assert main(args + ["--overwrite"]) == 0
    assert (tmp_path / "BoxHold__kinematic__seed0.npz").read_bytes() == before  # same motion, same bytes
    assert (tmp_path / "notes.txt").read_text() == "mine"


def _run_folder(tmp_path, task="BoxHold"):
    """A train run folder holding the shipped BoxHold policy as its best.pt."""
    import shutil

    from baselines.ppo import POLICY_DIR

    run = tmp_path / "run"
    run.mkdir()
    shutil.copy(POLICY_DIR / "BoxHold.pt", run / "best.pt")
    shutil.copy(POLICY_DIR / "BoxHold.json", run / "best.json")
    (run / "config.json").write_text("{}")
    (run / "curve.json").write_text(json.dumps({"task": task, "rows": []}))
    return run


def test_ppo_run_folder_and_a_policy_of_another_task(tmp_path, capsys):
    run = _run_folder(tmp_path)
    assert main(["eval", "--task", "BoxHold", "--method", f"ppo:{run}", "--out", str(tmp_path / "a"), "--json"]) == 0
    shipped = json.loads(capsys.readouterr().out)
    assert main(["eval", "--task", "BoxHold", "--method", "ppo", "--out", str(tmp_path / "b"), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["scores"] == shipped["scores"]  # best.pt is the shipped policy
    other = ["eval", "--task", "ChairSit", "--method", f"ppo:{run}", "--out", str(tmp_path / "c")]
    assert main(other + ["--strict"]) == 2
    assert capsys.readouterr().err.strip().endswith("the policy was trained on task BoxHold, not ChairSit (refused by --strict)")
    assert main(other) == 0
    assert "warning: --method ppo:" in capsys.readouterr().err


def test_module_function_is_found_in_the_current_folder(tmp_path, capsys, monkeypatch):
    import sys

    monkeypatch.setattr(sys, "path", [p for p in sys.path if p not in ("", str(tmp_path))])
    monkeypatch.chdir(tmp_path)
    (tmp_path / "mypkg").mkdir()
    (tmp_path / "mypkg" / "__init__.py").write_text("")
    (tmp_path / "mypkg" / "policy.py").write_text("def act(obs):\n    return None\n")
    assert main(["eval", "--task", "BoxHold", "--method", "mypkg.policy:act", "--json", "--out", "ev"]) == 0
    via_callable = json.loads(capsys.readouterr().out)
    assert main(["eval", "--task", "BoxHold", "--method", "pd-playback", "--json", "--out", "ev"]) == 0
    # A None action is the zero residual: the callable is pd-playback by another name.
    assert via_callable["scores"] == json.loads(capsys.readouterr().out)["scores"]
