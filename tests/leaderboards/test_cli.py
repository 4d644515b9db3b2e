"""``zerohoi leaderboard import``: the same export twice is the same as once."""

from __future__ import annotations

import json

from leaderboards.store import JobRecord, Store
from zerohoi_env.cli import main


def test_importing_an_export_twice_adds_its_runs_once(tmp_path, capsys):
    source, target, export = tmp_path / "a.sqlite", tmp_path / "b.sqlite", tmp_path / "a.json"
    with Store(source) as store:
        run = store.start_run("zerohoi benchmark", "v", {}, {}, "cfg")
        fs = {"value": 1.5, "unit": "mm/frame", "definition": "FS@chois-v1", "higher_is_better": False}
        store.record_job(run, JobRecord("kinematic", "BoxHold", 0, "bundle", "job", scores={"FS": fs}))
        store.finish_run(run)
    assert main(["leaderboard", "export", "--db", str(source), "-o", str(export)]) == 0
    assert main(["leaderboard", "import", str(export), "--db", str(target)]) == 0
    assert main(["leaderboard", "import", str(export), "--db", str(target)]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out == [f"imported 1 runs into {target}", f"imported 0 runs into {target} (1 already there, skipped)"]
    with Store(target) as store:
        assert len(store.runs()) == 1 and [r.value for r in store.results()] == [1.5]
    assert json.loads(export.read_text())["runs"][0]["jobs"][0]["scores"]["FS"]["value"] == 1.5
