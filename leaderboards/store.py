"""The results store: one SQLite file (WAL journal, foreign keys on) with versioned migrations.

Tables (schema version ``SCHEMA_VERSION``):

- ``runs``: one row per ``zerohoi benchmark`` invocation: the exact command, code version,
  package versions (JSON), config (JSON) and its hash, host, pid, start/finish times (UTC ISO-8601)
  and a status: ``running`` while it works, ``complete`` when it ended normally, ``incomplete`` when
  it was interrupted or crashed (a crashed run is found by its dead pid on the next open).
- ``jobs``: one row per (run, method, task, seed): status ``ok`` or ``failed`` (with the error),
  wall seconds, the task bundle's content hash, the job's config hash (what re-runs are skipped
  by) and the method's outcome (JSON).
- ``results``: one row per (run, method, task, seed, metric): value (NULL = not available), unit,
  definition version (``FS@chois-v1``), direction, and the bundle hash again, so that a row read on
  its own can never be compared with a changed task by mistake.
- ``artefacts``: paths of rollouts and videos per job.

Every write is one transaction opened with ``BEGIN IMMEDIATE`` under a generous busy timeout, so
several processes can write to one file at once and lose nothing: a job's results land all at
once or not at all.
"""

from __future__ import annotations

import csv
import io
import json
import os
import socket
import sqlite3
import time
from collections.abc import Iterable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

#: ``PRAGMA application_id`` of a zerohoi results database ("ZHOI"), so that another program's
#: SQLite file is refused with a clear message instead of being altered.
APPLICATION_ID = 0x5A484F49
BUSY_TIMEOUT_S = 60.0
EXPORT_FORMAT = "zerohoi-results-v1"

# Migration N brings a database from user_version N to N + 1. Never edit a shipped step: append.
MIGRATIONS: tuple[str, ...] = (
    # 0 -> 1: runs, jobs and their metric results.
    """
    CREATE TABLE runs (
        id INTEGER PRIMARY KEY,
        command TEXT NOT NULL,
        code_version TEXT NOT NULL,
        package_versions TEXT NOT NULL,
        config TEXT NOT NULL,
        config_hash TEXT NOT NULL,
        host TEXT NOT NULL,
        pid INTEGER NOT NULL,
        started_at TEXT NOT NULL,
        finished_at TEXT,
        status TEXT NOT NULL CHECK (status IN ('running', 'complete', 'incomplete'))
    );
    CREATE TABLE jobs (
        id INTEGER PRIMARY KEY,
        run_id INTEGER NOT NULL REFERENCES runs(id) ON DELETE CASCADE,
        method TEXT NOT NULL,
        task TEXT NOT NULL,
        seed INTEGER NOT NULL,
        bundle_hash TEXT NOT NULL,
        config_hash TEXT NOT NULL,
        status TEXT NOT NULL CHECK (status IN ('ok', 'failed')),
        error TEXT,
        seconds REAL,
        outcome TEXT NOT NULL DEFAULT '{}',
        finished_at TEXT NOT NULL,
        UNIQUE (run_id, method, task, seed)
    );
    CREATE INDEX jobs_by_config ON jobs (config_hash, status);
    CREATE TABLE results (
        id INTEGER PRIMARY KEY,
        job_id INTEGER NOT NULL REFERENCES jobs(id) ON DELETE CASCADE,
        run_id INTEGER NOT NULL REFERENCES runs(id) ON DELETE CASCADE,
        method TEXT NOT NULL,
        task TEXT NOT NULL,
        seed INTEGER NOT NULL,
        metric TEXT NOT NULL,
        value REAL,
        unit TEXT NOT NULL,
        definition TEXT NOT NULL,
        higher_is_better INTEGER NOT NULL,
        bundle_hash TEXT NOT NULL,
        UNIQUE (run_id, method, task, seed, metric)
    );
    """,
    # 1 -> 2: rollouts and videos per job, and an index for the per-(method, task) reads.
    """
    CREATE INDEX results_by_pair ON results (method, task, metric);
    CREATE TABLE artefacts (
        id INTEGER PRIMARY KEY,
        job_id INTEGER NOT NULL REFERENCES jobs(id) ON DELETE CASCADE,
        kind TEXT NOT NULL CHECK (kind IN ('rollout', 'video')),
        path TEXT NOT NULL
    );
    """,
)
SCHEMA_VERSION = len(MIGRATIONS)


class StoreError(ValueError):
    """The database cannot be used: not a zerohoi store, corrupt, newer schema, or bad input."""


def utc_now() -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


@dataclass(frozen=True)
class MetricValue:
    """One metric of one job, as ``metrics.score`` returns it (value None = not available)."""

    value: float | None
    unit: str
    definition: str
    higher_is_better: bool

    @classmethod
    def from_score(cls, name: str, entry: Mapping) -> MetricValue:
        try:
            value = entry["value"]
            return cls(
                value=None if value is None else float(value),
                unit=str(entry["unit"]),
                definition=str(entry["definition"]),
                higher_is_better=bool(entry["higher_is_better"]),
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise StoreError(f"scores[{name!r}] is not a metric entry {{value, unit, definition, higher_is_better}}: {entry!r}") from exc


@dataclass(frozen=True)
class JobRecord:
    """A finished (method, task, seed) job, ready to be written in one transaction."""

    method: str
    task: str
    seed: int
    bundle_hash: str
    config_hash: str
    scores: Mapping[str, Mapping] = field(default_factory=dict)
    outcome: Mapping = field(default_factory=dict)
    seconds: float | None = None
    error: str | None = None
    artefacts: tuple[tuple[str, str], ...] = ()

    @property
    def ok(self) -> bool:
        return self.error is None


@dataclass(frozen=True)
class ResultRow:
    run_id: int
    method: str
    task: str
    seed: int
    metric: str
    value: float | None
    unit: str
    definition: str
    higher_is_better: bool
    bundle_hash: str


class Store:
    """A zerohoi results database. Open it once per process; it is safe to share the file."""

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)
        if self.path.is_dir():
            raise StoreError(f"--db {self.path}: is a folder, expected a SQLite file")
        if self.path.parent and not self.path.parent.exists():
            raise StoreError(f"--db {self.path}: folder {self.path.parent} does not exist")
        try:
            self._conn = sqlite3.connect(self.path, timeout=BUSY_TIMEOUT_S, isolation_level=None)
            self._conn.row_factory = sqlite3.Row
            self._configure()
            self._migrate()
            self._mark_dead_runs()
        except sqlite3.DatabaseError as exc:
            self._close_quietly()
            raise StoreError(f"{self.path}: not a usable zerohoi results database ({exc}); move it aside or pass another --db") from exc

    # -- connection and schema -------------------------------------------------------------
    def _configure(self) -> None:
        c = self._conn
        c.execute(f"PRAGMA busy_timeout = {int(BUSY_TIMEOUT_S * 1000)}")
        app_id = c.execute("PRAGMA application_id").fetchone()[0]
        version = c.execute("PRAGMA user_version").fetchone()[0]
        tables = c.execute("SELECT count(*) FROM sqlite_master").fetchone()[0]
        if app_id not in (0, APPLICATION_ID) or (app_id == 0 and tables and version == 0):
            raise StoreError(
                f"{self.path}: a SQLite database of another program "
                f"(application_id {app_id:#x}, {tables} schema objects); refusing to alter it"
            )
        if version > SCHEMA_VERSION:
            raise StoreError(
                f"{self.path}: schema version {version} is newer than this zerohoi understands ({SCHEMA_VERSION}); upgrade zerohoi"
            )
        if c.execute("PRAGMA journal_mode = WAL").fetchone()[0].lower() != "wal":
            raise StoreError(f"{self.path}: cannot switch to WAL journal mode")
        c.execute("PRAGMA foreign_keys = ON")
        c.execute("PRAGMA synchronous = NORMAL")

    def _migrate(self) -> None:
        with self.transaction() as c:
            version = c.execute("PRAGMA user_version").fetchone()[0]
            for step in range(version, SCHEMA_VERSION):
                for statement in MIGRATIONS[step].split(";"):
                    if statement.strip():
                        c.execute(statement)
            if version < SCHEMA_VERSION:
                c.execute(f"PRAGMA user_version = {SCHEMA_VERSION}")
                c.execute(f"PRAGMA application_id = {APPLICATION_ID}")

    @property
    def schema_version(self) -> int:
        return self._conn.execute("PRAGMA user_version").fetchone()[0]

    @contextmanager
    def transaction(self) -> Iterator[sqlite3.Connection]:
        """BEGIN IMMEDIATE takes the write lock up front, so concurrent writers queue instead of
        failing with 'database is locked' when a read transaction tries to upgrade."""
        self._conn.execute("BEGIN IMMEDIATE")
        try:
            yield self._conn
        except BaseException:
            self._conn.execute("ROLLBACK")
            raise
        self._conn.execute("COMMIT")

    def _close_quietly(self) -> None:
        conn = getattr(self, "_conn", None)
        if conn is not None:
            conn.close()

    def close(self) -> None:
        self._conn.close()

    def __enter__(self) -> Store:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # -- runs ------------------------------------------------------------------------------
    def start_run(self, command: str, code_version: str, package_versions: Mapping[str, str], config: Mapping, config_hash: str) -> int:
        with self.transaction() as c:
            cur = c.execute(
                "INSERT INTO runs (command, code_version, package_versions, config, config_hash,"
                " host, pid, started_at, status) VALUES (?, ?, ?, ?, ?, ?, ?, ?, 'running')",
                (
                    command,
                    code_version,
                    json.dumps(dict(package_versions), sort_keys=True),
                    json.dumps(config, sort_keys=True),
                    config_hash,
                    socket.gethostname(),
                    os.getpid(),
                    utc_now(),
                ),
            )
            return int(cur.lastrowid)

    def finish_run(self, run_id: int, complete: bool = True) -> None:
        with self.transaction() as c:
            c.execute(
                "UPDATE runs SET finished_at = ?, status = ? WHERE id = ?", (utc_now(), "complete" if complete else "incomplete", run_id)
            )

    def _mark_dead_runs(self) -> None:
        """A run still 'running' whose process on this host is gone crashed: mark it incomplete."""
        host = socket.gethostname()
        rows = self._conn.execute("SELECT id, pid FROM runs WHERE status = 'running' AND host = ?", (host,)).fetchall()
        dead = [r["id"] for r in rows if not _pid_alive(r["pid"])]
        if dead:
            with self.transaction() as c:
                c.executemany("UPDATE runs SET status = 'incomplete' WHERE id = ? AND status = 'running'", [(i,) for i in dead])

    def runs(self) -> list[dict]:
        out = []
        for r in self._conn.execute("SELECT * FROM runs ORDER BY id"):
            d = dict(r)
            d["package_versions"] = json.loads(d["package_versions"])
            d["config"] = json.loads(d["config"])
            out.append(d)
        return out

    def run(self, run_id: int) -> dict:
        for r in self.runs():
            if r["id"] == run_id:
                return r
        raise StoreError(f"run {run_id} not in {self.path}")

    # -- jobs and results ------------------------------------------------------------------
    def record_job(self, run_id: int, job: JobRecord) -> int:
        """Write one job, its metric rows and artefacts in a single transaction."""
        metrics = {name: MetricValue.from_score(name, entry) for name, entry in job.scores.items()}
        try:
            return self._insert_job(run_id, job, metrics)
        except sqlite3.IntegrityError as exc:
            raise StoreError(f"run {run_id}: cannot record {job.method}/{job.task}/seed {job.seed} ({exc})") from exc

    def _insert_job(self, run_id: int, job: JobRecord, metrics: Mapping[str, MetricValue]) -> int:
        with self.transaction() as c:
            cur = c.execute(
                "INSERT INTO jobs (run_id, method, task, seed, bundle_hash, config_hash, status,"
                " error, seconds, outcome, finished_at) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                (
                    run_id,
                    job.method,
                    job.task,
                    int(job.seed),
                    job.bundle_hash,
                    job.config_hash,
                    "ok" if job.ok else "failed",
                    job.error,
                    job.seconds,
                    json.dumps(_jsonable(job.outcome), sort_keys=True),
                    utc_now(),
                ),
            )
            job_id = int(cur.lastrowid)
            c.executemany(
                "INSERT INTO results (job_id, run_id, method, task, seed, metric, value, unit,"
                " definition, bundle_hash, higher_is_better) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                [
                    (
                        job_id,
                        run_id,
                        job.method,
                        job.task,
                        int(job.seed),
                        name,
                        m.value,
                        m.unit,
                        m.definition,
                        job.bundle_hash,
                        int(m.higher_is_better),
                    )
                    for name, m in sorted(metrics.items())
                ],
            )
            c.executemany(
                "INSERT INTO artefacts (job_id, kind, path) VALUES (?, ?, ?)", [(job_id, kind, str(path)) for kind, path in job.artefacts]
            )
        return job_id

    def done_config_hashes(self, config_hashes: Iterable[str]) -> set[str]:
        """The job config hashes among ``config_hashes`` that already have an ``ok`` job."""
        wanted = list(config_hashes)
        done: set[str] = set()
        for i in range(0, len(wanted), 500):
            chunk = wanted[i : i + 500]
            marks = ",".join("?" * len(chunk))
            done.update(
                r[0]
                for r in self._conn.execute(
                    f"SELECT DISTINCT config_hash FROM jobs WHERE status = 'ok' AND config_hash IN ({marks})", chunk
                )
            )
        return done

    def jobs(self, run_id: int | None = None) -> list[dict]:
        sql, args = "SELECT * FROM jobs", ()
        if run_id is not None:
            sql, args = sql + " WHERE run_id = ?", (run_id,)
        out = []
        for r in self._conn.execute(sql + " ORDER BY id", args):
            d = dict(r)
            d["outcome"] = json.loads(d["outcome"])
            out.append(d)
        return out

    def results(self, run_id: int | None = None) -> list[ResultRow]:
        sql, args = "SELECT * FROM results", ()
        if run_id is not None:
            sql, args = sql + " WHERE run_id = ?", (run_id,)
        return [_result_row(r) for r in self._conn.execute(sql + " ORDER BY id", args)]

    def latest_results(self, methods: Iterable[str] | None = None, tasks: Iterable[str] | None = None) -> list[ResultRow]:
        """The current results: for each (method, task, seed) the newest ``ok`` job's metric rows."""
        rows = self._conn.execute(
            f"SELECT r.* FROM results r WHERE r.job_id IN ({self._LATEST_OK_JOBS}) ORDER BY r.method, r.task, r.seed, r.metric"
        ).fetchall()
        methods = None if methods is None else set(methods)
        tasks = None if tasks is None else set(tasks)
        return [_result_row(r) for r in rows if (methods is None or r["method"] in methods) and (tasks is None or r["task"] in tasks)]

    _LATEST_OK_JOBS = "SELECT max(id) FROM jobs WHERE status = 'ok' GROUP BY method, task, seed"

    def artefacts(self, latest_only: bool = False) -> list[dict]:
        """Rollout/video paths with their job; ``latest_only``: those of the current results."""
        where = f" WHERE j.id IN ({self._LATEST_OK_JOBS})" if latest_only else ""
        return [
            dict(r)
            for r in self._conn.execute(
                "SELECT a.kind, a.path, j.method, j.task, j.seed, j.run_id FROM artefacts a"
                f" JOIN jobs j ON j.id = a.job_id{where} ORDER BY a.id"
            )
        ]

    def open_failures(self) -> list[dict]:
        """Failed jobs not superseded by a later ``ok`` job of the same (method, task, seed)."""
        out = []
        for r in self._conn.execute(
            "SELECT * FROM jobs f WHERE f.status = 'failed' AND NOT EXISTS (SELECT 1 FROM jobs o"
            " WHERE o.status = 'ok' AND o.method = f.method AND o.task = f.task AND o.seed = f.seed"
            " AND o.id > f.id) AND f.id IN (SELECT max(id) FROM jobs GROUP BY method, task, seed)"
            " ORDER BY f.id"
        ):
            d = dict(r)
            d["outcome"] = json.loads(d["outcome"])
            out.append(d)
        return out

    # -- export / import -------------------------------------------------------------------
    def export_json(self) -> dict:
        """Everything in the store as plain JSON (runs with their jobs, results and artefacts)."""
        art_by_job: dict[int, list] = {}
        for r in self._conn.execute("SELECT job_id, kind, path FROM artefacts ORDER BY id"):
            art_by_job.setdefault(r["job_id"], []).append([r["kind"], r["path"]])
        res_by_job: dict[int, dict] = {}
        for r in self._conn.execute("SELECT * FROM results ORDER BY id"):
            res_by_job.setdefault(r["job_id"], {})[r["metric"]] = {
                "value": r["value"],
                "unit": r["unit"],
                "definition": r["definition"],
                "higher_is_better": bool(r["higher_is_better"]),
            }
        runs = []
        for run in self.runs():
            jobs = []
            for j in self.jobs(run["id"]):
                jobs.append(
                    {
                        k: j[k]
                        for k in (
                            "method",
                            "task",
                            "seed",
                            "bundle_hash",
                            "config_hash",
                            "status",
                            "error",
                            "seconds",
                            "outcome",
                            "finished_at",
                        )
                    }
                    | {"scores": res_by_job.get(j["id"], {}), "artefacts": art_by_job.get(j["id"], [])}
                )
            runs.append({k: v for k, v in run.items() if k != "id"} | {"jobs": jobs})
        return {"format": EXPORT_FORMAT, "schema_version": SCHEMA_VERSION, "runs": runs}

    def import_json(self, data: Mapping) -> list[int]:
        """Add the runs of an ``export_json`` document as new runs; returns their new ids. Runs
        already in the store (same host, pid, start time, command and config) are skipped, so
        importing a file twice is the same as importing it once."""
        if not isinstance(data, Mapping) or data.get("format") != EXPORT_FORMAT:
            raise StoreError(f"import: expected a JSON export with format {EXPORT_FORMAT!r}")
        new_ids = []
        try:
            with self.transaction() as c:
                for run in data["runs"]:
                    # A run is the same run when it started on the same host, in the same process,
                    # at the same second with the same command: importing it again adds nothing.
                    same = c.execute(
                        "SELECT id FROM runs WHERE host = ? AND pid = ? AND started_at = ? AND command = ? AND config_hash = ?",
                        (run["host"], int(run["pid"]), run["started_at"], run["command"], run["config_hash"]),
                    ).fetchone()
                    if same is not None:
                        continue
                    cur = c.execute(
                        "INSERT INTO runs (command, code_version, package_versions, config, config_hash,"
                        " host, pid, started_at, finished_at, status) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                        (
                            run["command"],
                            run["code_version"],
                            json.dumps(run["package_versions"], sort_keys=True),
                            json.dumps(run["config"], sort_keys=True),
                            run["config_hash"],
                            run["host"],
                            int(run["pid"]),
                            run["started_at"],
                            run["finished_at"],
                            "incomplete" if run["status"] == "running" else run["status"],
                        ),
                    )
                    run_id = int(cur.lastrowid)
                    new_ids.append(run_id)
                    for j in run["jobs"]:
                        self._import_job(c, run_id, j)
        except (KeyError, TypeError, ValueError) as exc:
            raise StoreError(f"import: malformed export ({type(exc).__name__}: {exc})") from exc
        except sqlite3.IntegrityError as exc:
            raise StoreError(f"import: inconsistent export ({exc})") from exc
        return new_ids

    @staticmethod
    def _import_job(c: sqlite3.Connection, run_id: int, j: Mapping) -> None:
        cur = c.execute(
            "INSERT INTO jobs (run_id, method, task, seed, bundle_hash, config_hash, status, error,"
            " seconds, outcome, finished_at) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
            (
                run_id,
                j["method"],
                j["task"],
                int(j["seed"]),
                j["bundle_hash"],
                j["config_hash"],
                j["status"],
                j["error"],
                j["seconds"],
                json.dumps(j["outcome"], sort_keys=True),
                j["finished_at"],
            ),
        )
        job_id = int(cur.lastrowid)
        for name, entry in j["scores"].items():
            m = MetricValue.from_score(name, entry)
            c.execute(
                "INSERT INTO results (job_id, run_id, method, task, seed, metric, value, unit,"
                " definition, bundle_hash, higher_is_better) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                (
                    job_id,
                    run_id,
                    j["method"],
                    j["task"],
                    int(j["seed"]),
                    name,
                    m.value,
                    m.unit,
                    m.definition,
                    j["bundle_hash"],
                    int(m.higher_is_better),
                ),
            )
        for kind, path in j["artefacts"]:
            c.execute("INSERT INTO artefacts (job_id, kind, path) VALUES (?, ?, ?)", (job_id, kind, path))

    def export_csv(self, latest_only: bool = False) -> str:
        """Metric rows as CSV (one row per run, method, task, seed, metric)."""
        rows = self.latest_results() if latest_only else self.results()
        buf = io.StringIO()
        writer = csv.writer(buf, lineterminator="\n")
        writer.writerow(["run_id", "method", "task", "seed", "metric", "value", "unit", "definition", "higher_is_better", "bundle_hash"])
        for r in rows:
            writer.writerow(
                [
                    r.run_id,
                    r.method,
                    r.task,
                    r.seed,
                    r.metric,
                    "" if r.value is None else repr(r.value),
                    r.unit,
                    r.definition,
                    int(r.higher_is_better),
                    r.bundle_hash,
                ]
            )
        return buf.getvalue()


def _result_row(r: sqlite3.Row) -> ResultRow:
    return ResultRow(
        run_id=r["run_id"],
        method=r["method"],
        task=r["task"],
        seed=r["seed"],
        metric=r["metric"],
        value=r["value"],
        unit=r["unit"],
        definition=r["definition"],
        higher_is_better=bool(r["higher_is_better"]),
        bundle_hash=r["bundle_hash"],
    )


def _jsonable(value):
    """Outcome dicts may hold numpy scalars/arrays; store them as plain JSON."""
    if isinstance(value, Mapping):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if hasattr(value, "tolist"):
        return value.tolist()
    if isinstance(value, float) and value != value:
        return None
    return value
