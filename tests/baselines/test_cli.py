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
