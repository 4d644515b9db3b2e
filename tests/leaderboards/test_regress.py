import json

import pytest

from leaderboards.regress import (
    GateError,
    Tolerance,
    Tolerances,
    baseline_document,
    compare,
    format_report,
    load_baseline,
    load_tolerances,
    write_baseline,
)
from leaderboards.store import ResultRow

TOL = Tolerances(default=Tolerance(abs=1e-6, rel=0.02), per_metric={"CP": Tolerance(abs=1.0, rel=0.0)})


def rows(fs=1.00, iv=0.20, cp=90.0, method="kinematic", task="BoxHold", bundle="h1", fs_def="FS@chois-v1", seeds=(0,)):
    out = []
    for seed in seeds:
        out += [
            ResultRow(1, method, task, seed, "FS", fs, "mm/frame", fs_def, False, bundle),
            ResultRow(1, method, task, seed, "IV", iv, "cm^3", "IV@zerohoi-hand-v1", False, bundle),
            ResultRow(1, method, task, seed, "CP", cp, "%", "CP@chois-v1", True, bundle),
        ]
    return out


@pytest.fixture
def baseline_file(tmp_path):
    path = tmp_path / "sub" / "baseline.json"
    write_baseline(path, baseline_document(rows() + rows(method="pd-playback", fs=0.5), "v0", "test"))
    return path


def _statuses(report):
    return {(c.method, c.metric): c.status for c in report.comparisons}


def test_update_writes_a_baseline_that_reads_back(baseline_file):
    entries = load_baseline(baseline_file)
    by_key = {(e.method, e.metric): e for e in entries}
    assert len(entries) == 6
    assert by_key[("kinematic", "FS")].value == 1.0 and by_key[("pd-playback", "FS")].value == 0.5
    assert by_key[("kinematic", "CP")].higher_is_better is True
    assert [e.metric for e in entries[:3]] == ["FS", "IV", "CP"]
    doc = json.loads(baseline_file.read_text())
    assert doc["format"] == "zerohoi-baseline-v1" and doc["code_version"] == "v0"


def test_identical_results_pass(baseline_file):
    report = compare(load_baseline(baseline_file), rows() + rows(method="pd-playback", fs=0.5), TOL)
    assert report.ok and report.compared == 6
    assert "PASS: 6 metrics compared" in format_report(report)


def test_planted_worse_fs_fails(baseline_file):
    # FS 1.00 -> 1.03 is worse by 0.03 > 2 % of 1.00; the other method is untouched.
    report = compare(load_baseline(baseline_file), rows(fs=1.03) + rows(method="pd-playback", fs=0.5), TOL)
    assert not report.ok
    assert [(c.method, c.metric, c.status) for c in report.failed] == [("kinematic", "FS", "worse")]
    text = format_report(report)
    assert "FAIL worse" in text and "+0.03" in text and text.rstrip().endswith("rows failed")
    brief = format_report(report, brief=True).splitlines()
    assert len(brief) == 2 + 1 + 2 and "FAIL worse" in brief[2]  # header, rule, the failure, blank, verdict


def test_changes_within_tolerance_and_improvements_pass(baseline_file):
    base = load_baseline(baseline_file)
    within = compare(base, rows(fs=1.015, cp=89.2), TOL)
    assert within.ok and _statuses(within)[("kinematic", "FS")] == "pass"
    better = compare(base, rows(fs=0.6, iv=0.1, cp=99.0), TOL)
    assert better.ok
    assert {_statuses(better)[("kinematic", m)] for m in ("FS", "IV", "CP")} == {"better"}
    # CP is higher-is-better: a drop of 1.5 points exceeds its 1.0 absolute tolerance.
    worse_cp = compare(base, rows(cp=88.5), TOL)
    assert [(c.metric, c.status) for c in worse_cp.failed] == [("CP", "worse")]


def test_missing_rows_fail(baseline_file):
    base = load_baseline(baseline_file)
    no_iv = [r for r in rows() if r.metric != "IV"]
    report = compare(base, no_iv, TOL)
    assert [(c.metric, c.status) for c in report.failed] == [("IV", "missing")]
    na_iv = rows(iv=None)
    assert [(c.metric, c.status) for c in compare(base, na_iv, TOL).failed] == [("IV", "missing")]
    # pd-playback has no results at all: skipped normally, a failure under --strict.
    assert _statuses(compare(base, rows(), TOL))[("pd-playback", "FS")] == "absent"
    strict = compare(base, rows(), TOL, strict=True)
    assert {(c.method, c.status) for c in strict.failed} == {("pd-playback", "absent")}


def test_nothing_compared_is_not_a_pass(baseline_file):
    report = compare(load_baseline(baseline_file), rows(method="ppo"), TOL)
    assert not report.ok and not report.failed
    assert "no baseline metric was compared" in format_report(report)


def test_changed_bundle_or_definition_is_never_compared_silently(baseline_file):
    base = load_baseline(baseline_file)
    pd = rows(method="pd-playback", fs=0.5)
    changed = compare(base, rows(fs=5.0, bundle="h2") + pd, TOL)
    assert changed.ok and changed.compared == 3
    assert set(_statuses(changed)[("kinematic", m)] for m in ("FS", "IV", "CP")) == {"changed-bundle"}
    assert "WARN changed-bundle" in format_report(changed)
    strict_changed = compare(base, rows(bundle="h2") + pd, TOL, strict=True)
    assert {(c.method, c.status) for c in strict_changed.failed} == {("kinematic", "changed-bundle")}
    redefined = rows(fs_def="FS@chois-v2") + rows(method="pd-playback", fs=0.5)
    lax = compare(base, redefined, TOL)
    assert lax.ok and _statuses(lax)[("kinematic", "FS")] == "changed-definition"
    strict = compare(base, redefined, TOL, strict=True)
    assert [(c.method, c.metric, c.status) for c in strict.failed] == [("kinematic", "FS", "changed-definition")]


def test_tolerance_file_and_bad_files(tmp_path):
    shipped = load_tolerances()
    assert shipped.of("CP").abs == 1.0 and shipped.of("MPJPE") == shipped.default
    bad = tmp_path / "tol.json"
    bad.write_text(json.dumps({"format": "zerohoi-tolerance-v1", "default": {"abs": -1}}))
    with pytest.raises(GateError, match="must be finite and >= 0"):
        load_tolerances(bad)
    with pytest.raises(GateError, match="no such file"):
        load_baseline(tmp_path / "nope.json")
    (tmp_path / "x.json").write_text("{not json")
    with pytest.raises(GateError, match="not readable JSON"):
        load_baseline(tmp_path / "x.json")
    (tmp_path / "y.json").write_text(json.dumps({"format": "zerohoi-baseline-v1", "entries": [{"method": "m"}]}))
    with pytest.raises(GateError, match="entries\\[0\\] is malformed"):
        load_baseline(tmp_path / "y.json")
    with pytest.raises(GateError, match="mix definitions or bundle versions"):
        baseline_document(rows() + rows(bundle="h2", seeds=(1,)), "v", "c")


def test_seed_mean_is_compared(tmp_path):
    path = tmp_path / "b.json"
    two_seeds = rows(seeds=(0,)) + rows(fs=3.0, seeds=(1,))
    write_baseline(path, baseline_document(two_seeds, "v", "c"))
    (fs,) = [e for e in load_baseline(path) if e.metric == "FS"]
    assert fs.value == 2.0 and fs.seeds == (0, 1)
    assert compare(load_baseline(path), rows(fs=2.0, seeds=(0, 1)), TOL).ok


def test_outcome_metrics_in_percent():
    from leaderboards.jobs import with_outcome_metrics

    out = with_outcome_metrics({"FS": {"value": 1.0}}, {"success": True, "label_agreement": 0.75, "episode_len": 9})
    assert out["success"]["value"] == 100.0 and out["label_agreement"]["value"] == 75.0
    assert out["success"]["higher_is_better"] and out["label_agreement"]["unit"] == "%"
    assert with_outcome_metrics({}, {"success": False, "label_agreement": None}) == {
        "success": {"value": 0.0, "unit": "%", "definition": "success@zerohoi-rollout-v1", "higher_is_better": True}
    }
    assert with_outcome_metrics({"FS": {}}, {}) == {"FS": {}}


def test_a_simulated_method_gets_its_own_tolerances(baseline_file, tmp_path):
    # kinematic FS 1.00, pd-playback FS 0.50 in the baseline; pd-playback allows max(0.05, 25 %)
    doc = {
        "format": "zerohoi-tolerance-v1",
        "default": {"abs": 1e-6, "rel": 0.02},
        "methods": {"pd-playback": {"default": {"abs": 0.0, "rel": 0.25}, "metrics": {"FS": {"abs": 0.05, "rel": 0.25}}}},
    }
    path = tmp_path / "tol.json"
    path.write_text(json.dumps(doc))
    tol = load_tolerances(path)
    assert tol.of("FS", "pd-playback").allowed(0.5) == 0.125 and tol.of("FS", "kinematic").allowed(1.0) == 0.02
    assert tol.of("CP", "pd-playback") == Tolerance(0.0, 0.25) and tol.of("CP") == tol.default
    base = load_baseline(baseline_file)
    # the same 20 % worsening of FS passes pd-playback's 25 % and fails kinematic's 2 %
    report = compare(base, rows(fs=1.2) + rows(method="pd-playback", fs=0.6), tol)
    assert [(c.method, c.metric) for c in report.failed] == [("kinematic", "FS")]
    assert not compare(base, rows() + rows(method="pd-playback", fs=0.63), tol).ok  # 0.13 > 0.125
    doc["methods"]["pd-playback"]["metrics"]["FS"] = {"abs": -1}
    path.write_text(json.dumps(doc))
    with pytest.raises(GateError, match="methods.pd-playback: metrics.FS: tolerances must be finite"):
        load_tolerances(path)


def test_the_shipped_tolerances_fail_a_lost_grip_but_not_another_cpus_rounding():
    shipped = load_tolerances()
    pd = lambda metric: shipped.of(metric, "pd-playback")  # noqa: E731
    assert pd("success").allowed(100.0) == 2.0  # a task that no longer succeeds fails the gate
    assert pd("object_pos_error").allowed(1.0) == 0.25  # 1 cm -> 5 cm (a dropped object) fails
    assert pd("object_pos_error").allowed(0.88) >= 0.127  # MicrophoneSpeak across two CPUs: +0.126
    assert pd("CP").allowed(47.1) == 10.0  # one frame of GuitarPlay's 17-frame episode is 5.9
    assert shipped.of("object_pos_error", "kinematic") == shipped.default
