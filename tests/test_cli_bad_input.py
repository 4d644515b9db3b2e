"""Every ``zerohoi`` subcommand under bad input: one line on stderr, exit status 2, no traceback,
and nothing at an existing ``--out`` lost."""

from __future__ import annotations

import subprocess
import sys

import pytest

from zerohoi_env.cli import commands, main


@pytest.fixture
def taken(tmp_path):
    """An existing file and a folder holding a note and a subfolder, as a user's would."""
    file = tmp_path / "taken.txt"
    file.write_text("keep me")
    folder = tmp_path / "taken"
    (folder / "sub").mkdir(parents=True)
    (folder / "notes.txt").write_text("keep me too")
    return file, folder


def _bad_arguments(tmp_path, file, folder) -> dict[str, list[list[str]]]:
    missing = str(tmp_path / "missing.npz")
    return {
        "benchmark": [["--seeds", "many"], ["--tasks", "NoSuchTask", "--db", str(tmp_path / "b.sqlite")], ["--out", str(file)]],
        "build": [[], ["a man lifts a box", "--out", str(folder)], ["a man lifts a box", "--out", str(file)]],
        "eval": [
            ["--task", "BoxHold"],
            ["--task", "NoSuchTask", "--method", "kinematic"],
            ["--task", "BoxHold", "--method", "walk"],
            ["--task", "BoxHold", "--method", "kinematic", "--out", str(file)],
            ["--task", "BoxHold", "--method", f"ppo:{missing}"],
        ],
        "export": [["chois-waypoints"], ["chois-waypoints", "BoxHold", "--out", str(file)]],
        "info": [["--frobnicate"]],
        "leaderboard": [[], ["show", "--db", missing], ["import", missing], ["export", "--db", missing]],
        "motion": [[], ["inspect"]],
        "score": [[missing], [str(file)]],
        "ship": [["--frobnicate"]],
        "suite": [["--frobnicate"]],
        "tasks": [[], ["show", "NoSuchTask"]],
        "train": [["--task", "BoxHold"], ["--task", "BoxHold", "--timesteps", "64", "--out", str(file)]],
        "view": [[missing], ["NoSuchTask"], ["BoxHold", "--out", str(file)], ["BoxHold", "--out", str(tmp_path / "x.gif")]],
    }


def test_every_subcommand_is_covered(tmp_path, taken):
    assert set(_bad_arguments(tmp_path, *taken)) == set(commands())


def test_bad_arguments_end_in_one_line_and_status_2(tmp_path, taken, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    file, folder = taken
    for command, cases in _bad_arguments(tmp_path, file, folder).items():
        for args in cases:
            status = main([command, *args])
            captured = capsys.readouterr()
            err = captured.err.strip().splitlines()
            where = f"zerohoi {command} {' '.join(args)}"
            assert status == 2, f"{where}: exit {status}, stderr {captured.err!r}"
            assert len(err) == 1 and err[0].startswith(f"zerohoi {command}: error: "), f"{where}: {captured.err!r}"
            assert "Traceback" not in captured.err + captured.out, where
    # Nothing at the taken --out paths was touched, nor left beside them.
    assert file.read_text() == "keep me" and (folder / "notes.txt").read_text() == "keep me too" and (folder / "sub").is_dir()
    assert sorted(p.name for p in file.parent.iterdir() if p.name.startswith("taken")) == ["taken", "taken.txt"]
    assert not [p for p in file.parent.iterdir() if p.name.startswith(".")]


def test_a_refused_out_names_the_path_and_the_way_out(taken, capsys):
    file, folder = taken
    assert main(["build", "a man lifts a box", "--out", str(folder)]) == 2
    assert capsys.readouterr().err.strip() == (
        f"zerohoi build: error: --out {folder}: the folder exists and is not empty; pass --overwrite to replace it"
    )


def test_json_into_a_closed_pipe_exits_quietly():
    # `| true` has gone before zerohoi writes: every write meets a pipe without a reader (EPIPE),
    # as `| head` does after its lines. The writer must stop quietly, with the shell's SIGPIPE status.
    from zerohoi_env.task_index import find_task

    reference = find_task("BoxHold") / "reference.npz"
    cmd = f"{sys.executable} -m zerohoi_env.cli score {reference} --json | true; echo ${{PIPESTATUS[0]}}"
    res = subprocess.run(["bash", "-c", cmd], capture_output=True, text=True, timeout=120)
    assert res.stderr == ""
    assert res.stdout.strip() == "141"
