import json
import subprocess
import sys

from zerohoi_env.cli import main


def test_help_lists_subcommands(capsys):
    assert main([]) == 0
    out = capsys.readouterr().out
    assert "info" in out and "motion" in out


def test_motion_inspect(capsys, tmp_path):
    assert main(["motion", "inspect", "zerohoi_env/data/tasks/BoxHold/reference.npz", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["valid"] and summary["frames"] == 90 and summary["fps"] == 30.0
    (tmp_path / "bad.npz").write_bytes(b"PK\x03\x04 truncated")
    assert main(["motion", "inspect", str(tmp_path / "bad.npz")]) == 1
    assert "INVALID" in capsys.readouterr().out


def test_console_script_info_json():
    out = subprocess.run([sys.executable, "-m", "zerohoi_env.cli", "info", "--json"], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    info = json.loads(out.stdout)
    assert info["mujoco"].startswith("4.0") and "offscreen_gl" in info
