import json
import multiprocessing
import sqlite3
import subprocess
import sys
import textwrap

import pytest

from leaderboards.store import APPLICATION_ID, MIGRATIONS, SCHEMA_VERSION, JobRecord, Store, StoreError
from tests.leaderboards.lb_helpers import scores


def _job(method="kinematic", task="BoxHold", seed=0, error=None, **score_kw):
    return JobRecord(
        method=method,
        task=task,
        seed=seed,
        bundle_hash="b" * 16,
        config_hash=f"{method}|{task}|{seed}",
        scores={} if error else scores(**score_kw),
        outcome={"success": True},
        seconds=0.25,
        error=error,
    )


def _start(store):
    return store.start_run("zerohoi benchmark", "test", {"numpy": "x"}, {"k": 1}, "cfg")


def test_fresh_store_is_wal_with_foreign_keys(tmp_path):
    with Store(tmp_path / "r.sqlite") as s:
        assert s.schema_version == SCHEMA_VERSION
        assert s._conn.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
        assert s._conn.execute("PRAGMA foreign_keys").fetchone()[0] == 1
        with pytest.raises(sqlite3.IntegrityError):
            with s.transaction() as c:
                c.execute(
                    "INSERT INTO jobs (run_id, method, task, seed, bundle_hash, config_hash,"
                    " status, finished_at) VALUES (999, 'm', 't', 0, 'h', 'c', 'ok', 'now')"
                )


def test_job_round_trip_and_failed_job(tmp_path):
    with Store(tmp_path / "r.sqlite") as s:
        run = _start(s)
        s.record_job(run, _job(fs=2.5, iv=None))
        s.record_job(run, _job(method="ppo", error="RuntimeError: policy file missing"))
        s.finish_run(run)
        rows = {(r.method, r.metric): r for r in s.results()}
        assert rows[("kinematic", "FS")].value == 2.5
        assert rows[("kinematic", "IV")].value is None
        assert rows[("kinematic", "CP")].higher_is_better is True
        assert rows[("kinematic", "FS")].definition == "FS@chois-v1"
        assert not any(m == "ppo" for m, _ in rows)
        jobs = {j["method"]: j for j in s.jobs(run)}
        assert jobs["ppo"]["status"] == "failed" and "policy file missing" in jobs["ppo"]["error"]
        assert jobs["kinematic"]["outcome"] == {"success": True}
        assert s.run(run)["status"] == "complete"
        assert s.done_config_hashes(["kinematic|BoxHold|0", "ppo|BoxHold|0"]) == {"kinematic|BoxHold|0"}
        with pytest.raises(StoreError, match="cannot record kinematic/BoxHold/seed 0"):
            s.record_job(run, _job())


def test_latest_results_take_the_newest_ok_job(tmp_path):
    with Store(tmp_path / "r.sqlite") as s:
        r1 = _start(s)
        s.record_job(r1, _job(fs=3.0))
        r2 = _start(s)
        s.record_job(r2, _job(fs=1.0))
        r3 = _start(s)
        s.record_job(r3, _job(error="boom"))
        latest = [r for r in s.latest_results() if r.metric == "FS"]
        assert [(r.run_id, r.value) for r in latest] == [(r2, 1.0)]


def test_bad_scores_are_refused_with_the_metric_name(tmp_path):
    with Store(tmp_path / "r.sqlite") as s:
        run = _start(s)
        bad = JobRecord("m", "t", 0, "h", "c", scores={"FS": {"value": 1.0}})
        with pytest.raises(StoreError, match="scores\\['FS'\\]"):
            s.record_job(run, bad)
        assert s.jobs() == []


def _writer(path, worker, n):
    with Store(path) as s:
        run = s.start_run(f"writer {worker}", "test", {}, {}, "cfg")
        for i in range(n):
            s.record_job(
                run,
                JobRecord(
                    method=f"m{worker}", task=f"t{i}", seed=0, bundle_hash="h", config_hash=f"{worker}-{i}", scores=scores(fs=float(i))
                ),
            )
        s.finish_run(run)


def test_concurrent_writers_lose_nothing(tmp_path):
    path = tmp_path / "r.sqlite"
    Store(path).close()
    workers, n = 4, 150
    ctx = multiprocessing.get_context("fork")
    procs = [ctx.Process(target=_writer, args=(path, w, n)) for w in range(workers)]
    for p in procs:
        p.start()
    for p in procs:
        p.join(120)
        assert p.exitcode == 0
    with Store(path) as s:
        rows = s.results()
        assert len(rows) == workers * n * 3
        for w in range(workers):
            fs = sorted(r.value for r in rows if r.method == f"m{w}" and r.metric == "FS")
            assert fs == [float(i) for i in range(n)]
        assert [r["status"] for r in s.runs()] == ["complete"] * workers


def test_crash_mid_run_keeps_finished_jobs_and_marks_run_incomplete(tmp_path):
    path = tmp_path / "r.sqlite"
    script = textwrap.dedent(f"""
        import os, signal, sys
        sys.path.insert(0, {str(__file__.rsplit("/", 1)[0])!r})
        from leaderboards.store import JobRecord, Store
        from tests.leaderboards.lb_helpers import scores
        s = Store({str(path)!r})
        run = s.start_run("crashing", "test", {{}}, {{}}, "cfg")
        for i in range(3):
            s.record_job(run, JobRecord("m", f"t{{i}}", 0, "h", f"c{{i}}", scores=scores()))
        with s.transaction() as c:
            c.execute("INSERT INTO jobs (run_id, method, task, seed, bundle_hash, config_hash,"
                      " status, finished_at) VALUES (?, 'm', 'half-written', 0, 'h', 'c9', 'ok', 'now')",
                      (run,))
            os.kill(os.getpid(), signal.SIGKILL)
    """)
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, timeout=60)
    assert proc.returncode == -9, proc.stderr.decode()
    with Store(path) as s:
        (run,) = s.runs()
        assert run["status"] == "incomplete" and run["finished_at"] is None
        assert sorted(j["task"] for j in s.jobs()) == ["t0", "t1", "t2"]
        assert len(s.results()) == 9


def test_migration_from_schema_version_1(tmp_path):
    path = tmp_path / "old.sqlite"
    conn = sqlite3.connect(path)
    conn.executescript(MIGRATIONS[0])
    conn.execute(f"PRAGMA application_id = {APPLICATION_ID}")
    conn.execute("PRAGMA user_version = 1")
    conn.execute("INSERT INTO runs VALUES (1, 'old', 'v0', '{}', '{}', 'h', 'host', 1, 't0', 't1', 'complete')")
    conn.execute("INSERT INTO jobs VALUES (1, 1, 'kinematic', 'BoxHold', 0, 'bh', 'ch', 'ok', NULL, 1.0, '{}', 't1')")
    conn.execute("INSERT INTO results VALUES (1, 1, 1, 'kinematic', 'BoxHold', 0, 'FS', 1.5, 'mm', 'FS@chois-v1', 0, 'bh')")
    conn.commit()
    conn.close()
    with Store(path) as s:
        assert s.schema_version == 2
        (row,) = s.results()
        assert (row.method, row.metric, row.value, row.bundle_hash) == ("kinematic", "FS", 1.5, "bh")
        assert s.artefacts() == []
        run = _start(s)
        s.record_job(run, JobRecord("kinematic", "BoxHold", 1, "bh", "c2", scores=scores(), artefacts=(("rollout", "/x/r.npz"),)))
        assert [a["path"] for a in s.artefacts()] == ["/x/r.npz"]


def test_corrupt_or_foreign_databases_give_clear_errors(tmp_path):
    garbage = tmp_path / "garbage.sqlite"
    garbage.write_bytes(b"this is not sqlite at all" * 100)
    with pytest.raises(StoreError, match="not a usable zerohoi results database"):
        Store(garbage)

    truncated = tmp_path / "truncated.sqlite"
    with Store(truncated) as s:
        s.record_job(_start(s), _job())
    data = truncated.read_bytes()
    (tmp_path / "truncated.sqlite-wal").unlink(missing_ok=True)
    truncated.write_bytes(data[:100] + b"\xff" * 3000)
    with pytest.raises(StoreError, match="truncated.sqlite"):
        Store(truncated).results()

    foreign = tmp_path / "foreign.sqlite"
    conn = sqlite3.connect(foreign)
    conn.execute("CREATE TABLE photos (id INTEGER)")
    conn.commit()
    conn.close()
    with pytest.raises(StoreError, match="another program"):
        Store(foreign)

    newer = tmp_path / "newer.sqlite"
    Store(newer).close()
    conn = sqlite3.connect(newer)
    conn.execute(f"PRAGMA user_version = {SCHEMA_VERSION + 1}")
    conn.commit()
    conn.close()
    with pytest.raises(StoreError, match="newer"):
        Store(newer)

    with pytest.raises(StoreError, match="is a folder"):
        Store(tmp_path)


def test_json_export_import_and_csv(tmp_path):
    with Store(tmp_path / "a.sqlite") as a:
        run = _start(a)
        a.record_job(
            run,
            JobRecord(
                "kinematic",
                "BoxHold",
                0,
                "bh",
                "c0",
                scores=scores(fs=0.125, iv=None),
                outcome={"episode_len": 90},
                seconds=1.5,
                artefacts=(("rollout", "r/k.npz"),),
            ),
        )
        a.record_job(run, _job(method="ppo", error="boom"))
        a.finish_run(run)
        exported = json.loads(json.dumps(a.export_json()))
        csv_text = a.export_csv()
    lines = csv_text.splitlines()
    assert lines[0].split(",")[:6] == ["run_id", "method", "task", "seed", "metric", "value"]
    assert "1,kinematic,BoxHold,0,FS,0.125,mm/frame,FS@chois-v1,0,bh" in lines
    assert "1,kinematic,BoxHold,0,IV,,cm^3,IV@zerohoi-hand-v1,0,bh" in lines
    with Store(tmp_path / "b.sqlite") as b:
        (new_run,) = b.import_json(exported)
        assert b.export_json()["runs"] == exported["runs"]
        assert b.run(new_run)["status"] == "complete"
        assert [a["path"] for a in b.artefacts()] == ["r/k.npz"]
        with pytest.raises(StoreError, match="format"):
            b.import_json({"runs": []})
        broken = dict(exported, runs=[{"command": "x"}])
        with pytest.raises(StoreError, match="malformed export"):
            b.import_json(broken)
        assert len(b.runs()) == 1


def test_open_failures_and_latest_artefacts(tmp_path):
    with Store(tmp_path / "r.sqlite") as s:
        r1 = _start(s)
        s.record_job(r1, JobRecord("a", "T", 0, "h", "c1", scores=scores(), artefacts=(("rollout", "old.npz"),)))
        s.record_job(r1, _job(method="b", error="first failure"))
        s.record_job(r1, _job(method="c", error="fixed later"))
        r2 = _start(s)
        s.record_job(r2, JobRecord("a", "T", 0, "h", "c1", scores=scores(), artefacts=(("rollout", "new.npz"),)))
        s.record_job(r2, _job(method="b", error="second failure"))
        s.record_job(r2, _job(method="c"))
        assert [(j["method"], j["error"]) for j in s.open_failures()] == [("b", "second failure")]
        assert [a["path"] for a in s.artefacts(latest_only=True)] == ["new.npz"]
        assert [a["path"] for a in s.artefacts()] == ["old.npz", "new.npz"]
