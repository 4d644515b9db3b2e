"""Speed of the leaderboard layer: store writes (one and several processes), reads, rendering.

Synthetic scores of the shape ``metrics.score`` returns (13 metrics per job) on a board of
11 tasks x 5 methods x 3 seeds, the size of the built-in suite with the shipped baselines.

    python benchmarks/leaderboard_speed.py
"""

from __future__ import annotations

import multiprocessing
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from leaderboards import aggregate, render
from leaderboards.store import JobRecord, Store

METRICS = (
    "FS",
    "IV",
    "CP",
    "IV_max",
    "CP_surface",
    "floor_height",
    "penetration_depth",
    "skating_ratio",
    "jitter",
    "MPJPE",
    "root_error",
    "object_pos_error",
    "object_rot_error",
)
TASKS = [f"Task{i:02d}" for i in range(11)]
METHODS = ["kinematic", "pd-playback", "ppo", "zero-action", "random"]
SEEDS = 3


def _scores(rng: np.random.Generator) -> dict:
    return {
        m: {"value": float(rng.uniform(0, 100)), "unit": "u", "definition": f"{m}@bench-v1", "higher_is_better": m.startswith("CP")}
        for m in METRICS
    }


def _jobs(prefix: str, seed: int) -> list[JobRecord]:
    rng = np.random.default_rng(seed)
    return [
        JobRecord(
            method=f"{prefix}{method}",
            task=task,
            seed=s,
            bundle_hash="h" * 32,
            config_hash=f"{prefix}{method}|{task}|{s}",
            scores=_scores(rng),
        )
        for task in TASKS
        for method in METHODS
        for s in range(SEEDS)
    ]


def _write(path: str, prefix: str, seed: int) -> None:
    with Store(path) as store:
        run = store.start_run("bench", "v", {}, {}, "c")
        for job in _jobs(prefix, seed):
            store.record_job(run, job)
        store.finish_run(run)


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        single = str(Path(tmp) / "single.sqlite")
        n_jobs = len(TASKS) * len(METHODS) * SEEDS
        start = time.perf_counter()
        _write(single, "", 0)
        single_s = time.perf_counter() - start
        print(f"one writer: {n_jobs} jobs ({n_jobs * len(METRICS)} rows) in {single_s:.2f} s = {n_jobs / single_s:.0f} jobs/s")

        shared = str(Path(tmp) / "shared.sqlite")
        Store(shared).close()
        writers = 4
        ctx = multiprocessing.get_context("fork")
        procs = [ctx.Process(target=_write, args=(shared, f"w{w}-", w)) for w in range(writers)]
        start = time.perf_counter()
        for p in procs:
            p.start()
        for p in procs:
            p.join()
        shared_s = time.perf_counter() - start
        with Store(shared) as store:
            rows = len(store.results())
        assert rows == writers * n_jobs * len(METRICS), rows
        print(
            f"{writers} concurrent writers: {writers * n_jobs} jobs in {shared_s:.2f} s "
            f"= {writers * n_jobs / shared_s:.0f} jobs/s, {rows} rows, none lost"
        )

        with Store(single) as store:
            reads = []
            for _ in range(5):
                t = time.perf_counter()
                latest = store.latest_results()
                reads.append(time.perf_counter() - t)
            read_ms = 1000 * statistics.median(reads)
            runs, artefacts = store.runs(), store.artefacts()
        print(f"latest_results: {len(latest)} rows in {read_ms:.1f} ms (median of 5)")

        t = time.perf_counter()
        board = aggregate.build(latest)
        md = render.markdown(board)
        md_ms = 1000 * (time.perf_counter() - t)
        t = time.perf_counter()
        html = render.html_report(board, runs, artefacts)
        html_s = time.perf_counter() - t
        print(f"aggregate + Markdown: {md_ms:.1f} ms ({len(md)} chars); HTML with charts: {html_s:.2f} s ({len(html) / 1e3:.0f} kB)")
    print(
        f"RESULT store_jobs_per_s={n_jobs / single_s:.0f} concurrent_jobs_per_s={writers * n_jobs / shared_s:.0f} "
        f"latest_read_ms={read_ms:.1f} markdown_ms={md_ms:.1f} html_s={html_s:.2f}"
    )


if __name__ == "__main__":
    main()
