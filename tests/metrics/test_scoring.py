import csv
import json
import re

import numpy as np
import pytest
import trimesh

import metrics
from metrics import sdf, skating
from tests.metrics.metrics_helpers import set_foot, sliding_xy
from zerohoi_env import objects
from zerohoi_env import rotations as rot
from zerohoi_env.cli import main
from zerohoi_env.motion import HOIMotion
from zerohoi_env.skeleton import forward_kinematics, rest_pose

OBJECT_KEYS = ("IV", "IV_max", "CP", "CP_surface", "penetration_depth")
REFERENCE_KEYS = ("MPJPE", "root_error", "object_pos_error", "object_rot_error")
SMALL_BOX = trimesh.creation.box(extents=(0.1, 0.1, 0.1))


def hold_motion(num=12, object_offset=(0.0, 0.0, -0.04)):
    """Zero pose with a 10 cm box under the left hand point, sunk 1 cm into the hand."""
    root, local = rest_pose(num)
    joints, _ = forward_kinematics(root, local)
    pos = joints[:, 22] + np.array(object_offset)
    return HOIMotion(30.0, root_pos=root, local_rot=local, object_pos=pos, object_rot=rot.identity((num,)))


def test_every_metric_info_key_is_returned_with_the_contract_fields():
    result = metrics.score(hold_motion(), SMALL_BOX)
    assert list(result) == list(metrics.METRIC_INFO)
    assert {"FS", "IV", "CP"} <= set(result)
    for name, entry in result.items():
        assert set(entry) == {"value", "unit", "definition", "higher_is_better"}
        assert entry["value"] is None or isinstance(entry["value"], float)
        assert re.fullmatch(r"[A-Za-z_]+@[a-z0-9-]+-v\d+", entry["definition"])
        assert entry["unit"] == metrics.METRIC_INFO[name]["unit"]


def test_values_are_the_functions_values():
    m = hold_motion()
    result = metrics.score(m, SMALL_BOX)
    world = m.object_vertices(SMALL_BOX.vertices)
    assert result["FS"]["value"] == metrics.foot_sliding(m.joints, m.fps)
    assert result["CP"]["value"] == pytest.approx(metrics.contact_percentage(m.joints, world))
    # The hand point is 1 cm inside the top face, 7.1 cm from the nearest corner: the vertex rule
    # sees no contact, the surface rule does.
    assert result["CP"]["value"] == 0.0
    assert result["CP_surface"]["value"] == 100.0
    assert result["IV"]["value"] == pytest.approx(metrics.interpenetration_volume(m, SMALL_BOX))
    assert result["IV"]["value"] > 0.0
    assert result["penetration_depth"]["value"] == pytest.approx(metrics.penetration_depth(m, SMALL_BOX))
    assert result["jitter"]["value"] == 0.0 and result["skating_ratio"]["value"] == 0.0
    assert all(result[k]["value"] is None for k in REFERENCE_KEYS)


def test_object_metrics_are_none_without_object_pose_or_mesh():
    m = hold_motion()
    no_pose = m.replace(object_pos=None, object_rot=None)
    for result in (metrics.score(no_pose, SMALL_BOX), metrics.score(m)):
        assert all(result[k]["value"] is None for k in OBJECT_KEYS)
        assert result["FS"]["value"] is not None


def test_reference_errors_by_hand():
    ref = hold_motion()
    moved = ref.replace(
        root_pos=ref.root_pos + [0.0, 0.03, 0.04],
        object_pos=ref.object_pos + [0.02, 0.0, 0.0],
        object_rot=rot.from_axis_angle(np.tile([0.0, np.radians(10.0), 0.0], (ref.num_frames, 1))),
    )
    result = metrics.score(moved, SMALL_BOX, reference=ref)
    assert result["MPJPE"]["value"] == pytest.approx(50.0)
    assert result["root_error"]["value"] == pytest.approx(50.0)
    assert result["object_pos_error"]["value"] == pytest.approx(2.0)
    assert result["object_rot_error"]["value"] == pytest.approx(10.0)
    # a rollout that ended early is scored on its frames; a 15 fps reference is resampled first
    short = moved.slice(0, 6)
    assert metrics.score(short, reference=ref)["MPJPE"]["value"] == pytest.approx(50.0)
    slow = HOIMotion(15.0, root_pos=ref.root_pos[::2], local_rot=ref.local_rot[::2])
    assert metrics.score(moved.slice(0, 11), reference=slow)["root_error"]["value"] == pytest.approx(50.0)


def test_mesh_path_is_loaded_and_a_missing_one_is_a_clear_error(tmp_path):
    path = tmp_path / "box.obj"
    SMALL_BOX.export(path)
    m = hold_motion().replace(object_mesh=str(path))
    assert metrics.score(m)["IV"]["value"] == pytest.approx(metrics.score(m, SMALL_BOX)["IV"]["value"])
    with pytest.raises(ValueError, match="object_mesh"):
        metrics.score(m.replace(object_mesh=str(tmp_path / "gone.obj")))
    with pytest.raises(ValueError, match="motion"):
        metrics.score(m.joints)


def walking_file(tmp_path):
    num = 40
    root, local = rest_pose(num)
    joints, _ = forward_kinematics(root, local)
    set_foot(joints, "L", sliding_xy(num, 30.0, 1.0, 0.1), 0.02, 0.06)
    m = HOIMotion(30.0, joints=joints)
    path = tmp_path / "walk.npz"
    m.save(path)
    return m, path


def test_cli_json_table_and_per_frame_csv(tmp_path, capsys):
    m, path = walking_file(tmp_path)
    csv_path = tmp_path / "frames.csv"
    assert main(["score", str(path), "--json", "--per-frame", str(csv_path)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["frames"] == 40
    assert out["metrics"]["FS"]["value"] == pytest.approx(metrics.foot_sliding(m.joints))
    assert out["metrics"]["IV"]["value"] is None
    rows = list(csv.reader(csv_path.open()))
    assert rows[0][:3] == ["frame", "time_s", "skating"] and len(rows) == 41
    skate = [float(r[2]) for r in rows[1:40]]
    assert skate == [float(x) for x in skating.skating_frames(m.joints)]
    assert rows[40][2] == ""  # the last frame has no frame pair
    assert main(["score", str(path)]) == 0
    table = capsys.readouterr().out
    assert "FS@chois-v1" in table and "n/a" in table


def test_cli_bad_file_exits_2(tmp_path, capsys):
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a zip")
    assert main(["score", str(bad)]) == 2
    assert "error" in capsys.readouterr().err


def test_cli_finds_a_relative_object_mesh_beside_the_motion(tmp_path, capsys, monkeypatch):
    folder = tmp_path / "task"
    folder.mkdir()
    SMALL_BOX.export(folder / "object.obj")
    hold_motion().replace(object_mesh="object.obj").save(folder / "reference.npz")
    monkeypatch.chdir(tmp_path)
    assert main(["score", str(folder / "reference.npz"), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["metrics"]["IV"]["value"] > 0.0


def test_metrics_import_no_simulator_or_torch():
    import subprocess
    import sys

    # Gymnasium's registry is there (``import zerohoi_env`` registers the ids), the simulator is not.
    code = (
        "import sys, metrics, metrics.cli; heavy = [m for m in ('torch', 'mujoco', 'zerohoi_env.envs.track', "
        "'zerohoi_env.sim') if m in sys.modules]; assert not heavy, heavy"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_non_default_parameters_are_written_into_the_definitions(tmp_path, capsys):
    m = hold_motion()
    wide = metrics.score(m, SMALL_BOX, config=metrics.ScoreConfig(contact_threshold_m=0.08))
    assert wide["CP"]["definition"] == "CP@chois-v1+contact_threshold_m=0.08"
    assert wide["CP"]["value"] == 100.0  # the nearest corner is 7.1 cm away
    assert wide["IV"]["definition"] == "IV@zerohoi-hand-v2" and wide["FS"]["definition"] == "FS@chois-v1"
    assert wide["IV_v1"]["definition"] == "IV@zerohoi-hand-v1" and wide["IV_max_v1"]["definition"] == "IV_max@zerohoi-hand-v1"
    path = tmp_path / "m.npz"
    m.save(path)
    SMALL_BOX.export(tmp_path / "box.obj")
    assert main(["score", str(path), "--object", str(tmp_path / "box.obj"), "--iv-pitch-m", "0.01", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)["metrics"]
    assert out["IV"]["definition"] == "IV@zerohoi-hand-v2+iv_pitch_m=0.01"
    assert out["IV_max_v1"]["definition"] == "IV_max@zerohoi-hand-v1+iv_pitch_m=0.01"
    # the file holds float32 poses and the CLI loads the mesh through objects.load_mesh
    stored, loaded = HOIMotion.load(path), objects.load_mesh(tmp_path / "box.obj")
    assert out["IV"]["value"] == pytest.approx(metrics.interpenetration_volume(stored, loaded, pitch_m=0.01))


def test_bad_config_and_cli_values(tmp_path, capsys):
    with pytest.raises(ValueError, match="contact_threshold_m"):
        metrics.ScoreConfig(contact_threshold_m=0.0)
    with pytest.raises(ValueError, match="iv_pitch_m"):
        metrics.ScoreConfig(iv_pitch_m=-0.005)
    path = tmp_path / "m.npz"
    hold_motion().save(path)
    assert main(["score", str(path), "--iv-pitch-m", "-1"]) == 2
    assert "iv_pitch_m" in capsys.readouterr().err


def test_prepare_object_fills_the_disk_cache(monkeypatch, tmp_path):
    monkeypatch.setenv("ZEROHOI_CACHE", str(tmp_path))
    sdf.clear_memory_caches()  # an earlier test may hold this mesh in memory (any test order)
    box = trimesh.creation.box(extents=(0.07, 0.05, 0.06))
    metrics.prepare_object(box)
    names = sorted(p.name.split("_")[0] for p in (tmp_path / "metrics").iterdir())
    assert names == ["sdf", "voxels"]
