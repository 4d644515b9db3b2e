"""``zerohoi eval`` and ``zerohoi export chois-waypoints`` through the console entry point."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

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


def test_ship_without_command_ships_and_records_the_runs_own_command(tmp_path, monkeypatch, capsys):
    import baselines.ship

    run = _run_folder(tmp_path)
    curve = {"task": "BoxHold", "rows": [], "wall_s": 1.5, "commands": ["zerohoi train --task BoxHold --out run"]}
    (run / "curve.json").write_text(json.dumps(curve))
    dest = tmp_path / "policies"
    real_ship = baselines.ship.ship
    monkeypatch.setattr(baselines.ship, "ship", lambda *a, **k: real_ship(*a, **k, dest=dest))
    # --command once shared the dispatcher's attribute: without it ship printed the help and shipped nothing.
    assert main(["ship", str(run), "--task", "BoxHold", "--seeds", "1"]) == 0
    assert f"shipped {dest / 'BoxHold.pt'}" in capsys.readouterr().out
    record = json.loads((dest / "BoxHold.json").read_text())
    assert record["training"]["command"] == "zerohoi train --task BoxHold --out run"
    assert set(record["comparison"]["mean"]) == {"ppo", "pd-playback"}

    calls = []
    monkeypatch.setattr(baselines.ship, "ship", lambda *a, **k: calls.append(a) or real_ship(*a, **k, dest=dest))
    monkeypatch.setattr(baselines.ship, "compare", lambda *a: {"mean": {}})
    assert main(["ship", str(run), "--task", "BoxHold", "--command", "zerohoi train --task X"]) == 0
    assert calls[-1][-1] == "zerohoi train --task X"
    assert json.loads((dest / "BoxHold.json").read_text())["training"]["command"] == "zerohoi train --task X"


def test_train_log_std_init_reaches_the_config(tmp_path, monkeypatch):
    from baselines import ppo

    seen = {}

    def fake_train(task, timesteps, out, config=None, **kw):
        seen["config"] = config
        return ppo.TrainResult(
            out=Path(out), num_timesteps=0, wall_s=0.0, curve=[], best_path=Path(out) / "best.pt", last_path=Path(out) / "last.pt"
        )

    monkeypatch.setattr(ppo, "train", fake_train)
    args = ["train", "--task", "BoxHold", "--timesteps", "10", "--out", str(tmp_path / "run"), "--no-progress"]
    assert main(args + ["--log-std-init", "-3"]) == 0
    assert seen["config"] == replace(ppo.PRESETS["cpu"], log_std_init=-3.0)
    assert main(args[:-3] + ["--out", str(tmp_path / "run2"), "--no-progress"]) == 0
    assert seen["config"].log_std_init == ppo.PRESETS["cpu"].log_std_init == -1.5


class _StopAt:
    """An SB3 callback that stops training at ``steps`` env steps, as Ctrl-C or ``kill`` would."""

    def __new__(cls, steps: int, how: str):
        import os
        import signal

        from stable_baselines3.common.callbacks import BaseCallback

        class Stop(BaseCallback):
            def _on_step(self) -> bool:
                if self.model.num_timesteps >= steps:
                    if how == "sigterm":
                        os.kill(os.getpid(), signal.SIGTERM)
                    else:
                        raise KeyboardInterrupt
                return True

        return Stop()


@pytest.mark.parametrize("how", ["keyboard", "sigterm"])
def test_a_stopped_fresh_run_keeps_its_checkpoint_and_resumes(tmp_path, monkeypatch, capsys, how):
    from stable_baselines3 import PPO

    from baselines import ppo

    out = tmp_path / "run"
    args = ["train", "--task", "BoxHold", "--timesteps", "512", "--out", str(out), "--n-envs", "1", "--no-progress"]
    args += ["--n-steps", "256", "--batch-size", "128", "--net-arch", "32,32"]
    real_train = ppo.train
    monkeypatch.setattr(ppo, "train", lambda *a, **k: real_train(*a, **k, callback=_StopAt(300, how)))
    assert main(args) == 130  # interrupted
    assert "stopped at 300 steps; the run is saved in" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]  # no hidden staging folder left
    assert ppo.is_run_folder(out) and ppo.has_checkpoint(out)
    assert not list(out.rglob("*.tmp*"))  # nothing half-written
    assert PPO.load(out / "checkpoints" / "last.zip", device="cpu").num_timesteps == 300
    assert ppo.load_policy(out / "last.pt").env_version == ppo.PRESETS["cpu"].env_version
    assert ppo.policy_steps(out / "last.pt") == 300 and ppo.policy_steps(out / "best.pt") in (256, 300)
    monkeypatch.setattr(ppo, "train", real_train)
    assert main(args) == 0  # the same command resumes
    curve = json.loads((out / "curve.json").read_text())
    assert [r["timesteps"] for r in curve["rows"]][-1] >= 512 and len(curve["commands"]) == 2


def test_a_fresh_run_that_fails_before_a_checkpoint_leaves_nothing(tmp_path):
    out = tmp_path / "run"
    assert main(["train", "--task", "NoSuchTask", "--timesteps", "10", "--out", str(out), "--no-progress"]) == 2
    assert list(tmp_path.iterdir()) == []
