"""pytest-benchmark timings of the leaderboard layer, for speed-regression checks:

    python -m pytest benchmarks/test_leaderboard_bench.py --benchmark-enable --benchmark-autosave
    # ... change the code, then fail when a median got 25 % slower than the saved run:
    python -m pytest benchmarks/test_leaderboard_bench.py --benchmark-enable \\
        --benchmark-compare --benchmark-compare-fail=median:25%

Same synthetic board as ``leaderboard_speed.py``: 11 tasks x 5 methods x 3 seeds, 13 metrics.
"""

import dataclasses
import itertools
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))

from leaderboard_speed import _jobs  # noqa: E402

from leaderboards import aggregate, render  # noqa: E402
from leaderboards.store import Store  # noqa: E402


@pytest.fixture(scope="module")
def filled_store(tmp_path_factory):
    store = Store(tmp_path_factory.mktemp("bench") / "r.sqlite")
    run = store.start_run("bench", "v", {}, {}, "c")
    for job in _jobs("", 0):
        store.record_job(run, job)
    yield store
    store.close()


def test_record_one_job(benchmark, tmp_path):
    store = Store(tmp_path / "w.sqlite")
    run = store.start_run("bench", "v", {}, {}, "c")
    template = _jobs("", 1)[0]
    seeds = itertools.count()
    benchmark(lambda: store.record_job(run, dataclasses.replace(template, seed=next(seeds))))
    store.close()


def test_latest_results(benchmark, filled_store):
    rows = benchmark(filled_store.latest_results)
    assert len(rows) == 11 * 5 * 3 * 13


def test_aggregate_and_markdown(benchmark, filled_store):
    rows = filled_store.latest_results()
    text = benchmark(lambda: render.markdown(aggregate.build(rows)))
    assert "## Per task" in text
