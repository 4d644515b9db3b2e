import json

import pytest

import metrics
from leaderboards import aggregate, report
from leaderboards.benchmark import BenchmarkConfig, run_benchmark
from leaderboards.store import Store
from zerohoi_env.cli import main
from zerohoi_env.tasks import TaskBundle


def _fs_of(task_ref):
    """FS of a task's reference computed straight from the metrics package (what kinematic scores)."""
    ref = TaskBundle.load(task_ref).reference
    return metrics.foot_sliding(ref.joints, fps=ref.fps)


def _cp_of(task_ref):
    bundle = TaskBundle.load(task_ref)
    ref = bundle.reference
    vertices = ref.object_vertices(bundle.object_mesh.vertices)
    return metrics.contact_percentage(ref.joints, vertices)


def test_benchmark_end_to_end_two_tasks_two_methods(tmp_path, box_lift_task, capsys):
    db, out = tmp_path / "r.sqlite", tmp_path / "report"
    tasks = f"BoxHold,{box_lift_task}"
    missing = f"chois:{tmp_path / 'missing.npz'}"
    args = [
        "benchmark",
        "--tasks",
        tasks,
        "--methods",
        f"kinematic,pd-playback,{missing}",
        "--jobs",
        "1",
        "--db",
        str(db),
        "--no-progress",
        "--out",
    ]
    # The CHOIS result file does not exist: those jobs fail, are recorded, and the others go on.
    assert main(args + [str(out)]) == 1
    printed = capsys.readouterr().out
    assert "Mean over the 2 task(s) that every listed method has results for: BoxHold, BoxLift" in printed
    assert "## Failed jobs (2)" in printed
    assert "6 jobs run in" in printed and "(2 failed)" in printed

    with Store(db) as store:
        jobs = store.jobs()
        assert {(j["method"], j["task"], j["status"]) for j in jobs} == {
            ("kinematic", "BoxHold", "ok"),
            ("kinematic", "BoxLift", "ok"),
            ("pd-playback", "BoxHold", "ok"),
            ("pd-playback", "BoxLift", "ok"),
            (missing, "BoxHold", "failed"),
            (missing, "BoxLift", "failed"),
        }
        assert all("missing.npz: no such file" in j["error"] for j in jobs if j["status"] == "failed")
        values = {(r.task, r.metric): r for r in store.latest_results(methods=["kinematic"])}
        physics = {(r.task, r.metric): r.value for r in store.latest_results(methods=["pd-playback"])}
        outcomes = {j["task"]: j["outcome"] for j in jobs if j["method"] == "pd-playback"}
        (run,) = store.runs()
        assert run["status"] == "complete" and run["command"].startswith("zerohoi benchmark ")
        assert f"--tasks {tasks}" in run["command"] and "--methods kinematic,pd-playback,chois:" in run["command"]
        assert run["package_versions"]["mujoco"] == metrics_version("mujoco")
        rollouts = [a["path"] for a in store.artefacts()]
    for task, ref in (("BoxHold", "BoxHold"), ("BoxLift", box_lift_task)):
        assert values[(task, "FS")].value == pytest.approx(_fs_of(ref), abs=1e-9)
        assert values[(task, "CP")].value == pytest.approx(_cp_of(ref), abs=1e-9)
        assert values[(task, "FS")].bundle_hash == TaskBundle.load(ref).content_hash()
        assert values[(task, "FS")].definition == "FS@chois-v1"
    for task, outcome in outcomes.items():
        assert physics[(task, "success")] == (100.0 if outcome["success"] else 0.0)
        assert physics[(task, "label_agreement")] == pytest.approx(100.0 * outcome["label_agreement"])
        assert 0 < outcome["episode_len"] <= TaskBundle.load(task if task == "BoxHold" else box_lift_task).reference.num_frames
    assert ("BoxHold", "success") not in values  # kinematic methods have no episode outcome
    assert sorted(p.rsplit("/", 1)[1] for p in rollouts) == ["kinematic-s0.npz"] * 2 + ["pd-playback-s0.npz"] * 2
    assert "| kinematic |" in printed and "BoxLift" in printed
    assert (out / "index.html").is_file() and "BoxLift" in (out / "leaderboard.md").read_text()

    # A re-run skips the stored kinematic jobs and retries only the failed ones.
    assert main(args + [""]) == 1
    assert "2 jobs run in" in capsys.readouterr().out
    assert main(args[:4] + ["kinematic,pd-playback", *args[5:], ""]) == 0
    captured = capsys.readouterr()
    assert "0 jobs run in" in captured.out and "4 already stored, 0 to run" in captured.err

    # The gate: --update writes a baseline; unchanged results pass; a planted better baseline fails.
    baseline = tmp_path / "baseline.json"
    gate = ["leaderboard", "check", "--db", str(db), "--baseline", str(baseline)]
    assert main(gate + ["--update", "--methods", "kinematic,pd-playback"]) == 0
    assert main(gate) == 0
    assert "PASS" in capsys.readouterr().out
    doc = json.loads(baseline.read_text())
    for e in doc["entries"]:
        if e["metric"] == "CP" and e["task"] == "BoxLift" and e["method"] == "kinematic":
            e["value"] += 10.0
    baseline.write_text(json.dumps(doc))
    assert main(gate) == 1
    text = capsys.readouterr().out
    assert "FAIL worse" in text and "BoxLift" in text

    # Export and import round trip through the CLI.
    exported = tmp_path / "export.json"
    assert main(["leaderboard", "export", "--db", str(db), "-o", str(exported)]) == 0
    assert main(["leaderboard", "import", str(exported), "--db", str(tmp_path / "copy.sqlite")]) == 0
    assert "imported 3 runs" in capsys.readouterr().out
    with Store(tmp_path / "copy.sqlite") as copy, Store(db) as orig:
        assert copy.export_json()["runs"] == orig.export_json()["runs"]
    assert main(["leaderboard", "export", "--db", str(db), "--format", "csv", "--latest"]) == 0
    csv_lines = capsys.readouterr().out.splitlines()
    assert len(csv_lines) == 1 + 4 * len(metrics.METRIC_INFO) + 2 * 2  # + success, label_agreement
    assert main(["leaderboard", "show", "--db", str(tmp_path / "none.sqlite")]) == 2
    assert "no such database" in capsys.readouterr().err


def test_seeds_vary_the_initial_state_of_physics_methods(tmp_path, box_lift_task):
    cfg = BenchmarkConfig(tasks=[str(box_lift_task)], methods=["kinematic", "pd-playback"], seeds=2, db=tmp_path / "r.sqlite", out=None)
    outcome = run_benchmark(cfg, "test seeds", progress=False)
    assert not outcome.failed and len(outcome.records) == 4
    by_job = {(j.method, j.seed): dict(j.options) for j in outcome.jobs}
    assert by_job[("pd-playback", 1)] == {"init_noise": cfg.effective_init_noise} and cfg.effective_init_noise > 0
    assert by_job[("kinematic", 1)] == {}
    with Store(cfg.db) as store:
        mpjpe = {(r.method, r.seed): r.value for r in store.latest_results() if r.metric == "MPJPE"}
        board_text = report.markdown(aggregate.build(store.latest_results()), metrics=["MPJPE"])
        success = {r.seed: r.value for r in store.latest_results() if r.metric == "success" and r.method == "pd-playback"}
    assert mpjpe[("kinematic", 0)] == mpjpe[("kinematic", 1)] == 0.0
    assert mpjpe[("pd-playback", 0)] != mpjpe[("pd-playback", 1)]
    mean = (mpjpe[("pd-playback", 0)] + mpjpe[("pd-playback", 1)]) / 2
    std = abs(mpjpe[("pd-playback", 0)] - mpjpe[("pd-playback", 1)]) / 2**0.5
    # pd-playback completes BoxLift in neither seed: its cell carries the "not completed" mark.
    mark = "" if any(success.values()) else f" {report.NOT_COMPLETED}"
    assert f"| pd-playback | {report.fmt_value(mean)} ± {report.fmt_value(std)}{mark} |" in board_text


def metrics_version(name):
    from importlib.metadata import version

    return version(name)


def test_local_and_ray_executors_give_identical_results(tmp_path, box_lift_task):
    pytest.importorskip("ray", reason="the ray extra is not installed")
    common = dict(tasks=["BoxHold", str(box_lift_task)], methods=["kinematic"], out=None)
    local = run_benchmark(BenchmarkConfig(db=tmp_path / "local.sqlite", executor="local", jobs=1, **common), "test local", progress=False)
    ray = run_benchmark(BenchmarkConfig(db=tmp_path / "ray.sqlite", executor="ray", jobs=2, **common), "test ray", progress=False)
    assert not local.failed and not ray.failed and len(ray.records) == 2

    def scores(path):
        with Store(path) as s:
            return sorted((r.method, r.task, r.seed, r.metric, r.value, r.definition, r.bundle_hash) for r in s.results())

    assert scores(tmp_path / "ray.sqlite") == scores(tmp_path / "local.sqlite")
    assert len(scores(tmp_path / "local.sqlite")) == 2 * len(metrics.METRIC_INFO)


def test_default_methods_add_ppo_only_when_every_task_ships_a_policy(tmp_path, monkeypatch):
    import baselines.ppo
    from leaderboards.benchmark import DEFAULT_METHODS, default_methods

    monkeypatch.setattr(baselines.ppo, "POLICY_DIR", tmp_path)
    (tmp_path / "BoxHold.pt").write_bytes(b"")
    assert default_methods(["BoxHold"]) == [*DEFAULT_METHODS, "ppo"]
    assert default_methods(["BoxHold", "BoxLift"]) == list(DEFAULT_METHODS)


def test_an_interrupted_benchmark_keeps_finished_jobs_and_is_marked_incomplete(tmp_path, box_lift_task, monkeypatch):
    import leaderboards.benchmark as bench
    from leaderboards.jobs import run_job

    calls = []

    def interrupted_after_one(job):
        calls.append(job)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return run_job(job)

    monkeypatch.setattr(bench, "run_job", interrupted_after_one)
    cfg = BenchmarkConfig(tasks=["BoxHold", str(box_lift_task)], methods=["kinematic"], db=tmp_path / "r.sqlite", out=None)
    with pytest.raises(KeyboardInterrupt):
        run_benchmark(cfg, "interrupted", progress=False)
    with Store(cfg.db) as store:
        (run,) = store.runs()
        assert run["status"] == "incomplete" and run["finished_at"] is not None
        assert [(j["task"], j["status"]) for j in store.jobs()] == [("BoxHold", "ok")]
    monkeypatch.setattr(bench, "run_job", run_job)
    resumed = run_benchmark(cfg, "resumed", progress=False)
    assert [j.task for j in resumed.skipped] == ["BoxHold"] and [r.task for r in resumed.records] == ["BoxLift"]
