"""From stored metric rows to a leaderboard: mean ± std over seeds, per task and over tasks.

Conventions, stated once:
- A (method, task, metric) cell is the mean over the seeds that have a value (None = the metric
  was not available, e.g. IV for a method without an object), with the sample standard deviation
  (ddof = 1; 0 for a single seed).
- The "overall" row of a method is computed over the *common tasks*: those that every listed
  method has results for, so that no method is averaged over an easier subset. Per seed, the
  metric is averaged over the common tasks; the cell is mean ± std of those per-seed averages.
- Metric order: the paper's FS, IV, CP first, then the others alphabetically.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

from leaderboards.store import ResultRow

HEADLINE_METRICS = ("FS", "IV", "CP")


@dataclass(frozen=True)
class Cell:
    mean: float | None
    std: float | None
    n: int

    @classmethod
    def of(cls, values: Sequence[float | None]) -> Cell:
        vals = [v for v in values if v is not None and math.isfinite(v)]
        if not vals:
            return cls(None, None, 0)
        mean = math.fsum(vals) / len(vals)
        if len(vals) == 1:
            return cls(mean, 0.0, 1)
        var = math.fsum((v - mean) ** 2 for v in vals) / (len(vals) - 1)
        return cls(mean, math.sqrt(var), len(vals))


@dataclass(frozen=True)
class MetricMeta:
    name: str
    unit: str
    higher_is_better: bool
    definitions: tuple[str, ...]

    @property
    def arrow(self) -> str:
        return "↑" if self.higher_is_better else "↓"


@dataclass
class Leaderboard:
    methods: list[str]
    tasks: list[str]
    metrics: list[MetricMeta]
    per_task: dict[tuple[str, str, str], Cell]
    common_tasks: list[str]
    overall: dict[tuple[str, str], Cell]
    seeds: dict[tuple[str, str], list[int]]
    bundle_hashes: dict[str, set[str]]
    run_ids: dict[str, set[int]] = field(default_factory=dict)

    @property
    def metric_names(self) -> list[str]:
        return [m.name for m in self.metrics]

    def meta(self, metric: str) -> MetricMeta:
        for m in self.metrics:
            if m.name == metric:
                return m
        raise KeyError(metric)

    def warnings(self) -> list[str]:
        out = []
        for task, hashes in sorted(self.bundle_hashes.items()):
            if len(hashes) > 1:
                out.append(
                    f"task {task}: results come from {len(hashes)} different bundle versions "
                    f"({', '.join(sorted(h[:12] for h in hashes))}); re-run with --force"
                )
        for m in self.metrics:
            if len(m.definitions) > 1:
                out.append(f"metric {m.name}: rows mix definitions {', '.join(m.definitions)}; not ranked (re-run with --force)")
        return out

    def best(self, metric: str, task: str | None = None) -> set[str]:
        """Methods with the best mean for ``metric`` (overall when task is None); none when the
        metric's rows mix definitions (``IV@zerohoi-hand-v1`` and ``-v2`` values are not comparable)."""
        meta = self.meta(metric)
        if len(meta.definitions) > 1:
            return set()
        cells = {m: (self.overall.get((m, metric)) if task is None else self.per_task.get((m, task, metric))) for m in self.methods}
        means = {m: c.mean for m, c in cells.items() if c is not None and c.mean is not None}
        if len(means) < 2 or len(set(means.values())) == 1:
            return set()  # nothing to rank, or everyone tied
        target = max(means.values()) if meta.higher_is_better else min(means.values())
        return {m for m, v in means.items() if v == target}


def metric_order(names: Iterable[str]) -> list[str]:
    names = set(names)
    return [m for m in HEADLINE_METRICS if m in names] + sorted(names - set(HEADLINE_METRICS))


def build(rows: Sequence[ResultRow], methods: Sequence[str] | None = None, metrics: Sequence[str] | None = None) -> Leaderboard:
    """Aggregate ``rows`` (typically ``Store.latest_results()``) into a leaderboard."""
    if methods is not None:
        rows = [r for r in rows if r.method in set(methods)]
    if metrics is not None:
        rows = [r for r in rows if r.metric in set(metrics)]
    present = sorted({r.method for r in rows})
    method_list = [m for m in methods if m in present] if methods is not None else present
    tasks = sorted({r.task for r in rows})

    by_cell: dict[tuple[str, str, str], dict[int, float | None]] = {}
    metas: dict[str, dict] = {}
    bundle_hashes: dict[str, set[str]] = {}
    run_ids: dict[str, set[int]] = {}
    for r in rows:
        by_cell.setdefault((r.method, r.task, r.metric), {})[r.seed] = r.value
        meta = metas.setdefault(r.metric, {"unit": r.unit, "hib": r.higher_is_better, "defs": set()})
        meta["defs"].add(r.definition)
        bundle_hashes.setdefault(r.task, set()).add(r.bundle_hash)
        run_ids.setdefault(r.method, set()).add(r.run_id)

    metric_list = [
        MetricMeta(name, metas[name]["unit"], metas[name]["hib"], tuple(sorted(metas[name]["defs"]))) for name in metric_order(metas)
    ]
    per_task = {key: Cell.of(list(vals.values())) for key, vals in by_cell.items()}
    seeds = {}
    for (method, task, _), vals in by_cell.items():
        seeds.setdefault((method, task), set()).update(vals)
    seeds = {k: sorted(v) for k, v in seeds.items()}

    done = {(m, t) for (m, t, _) in by_cell}
    common = [t for t in tasks if all((m, t) in done for m in method_list)]
    overall = {}
    for method in method_list:
        for meta in metric_list:
            per_seed: dict[int, list[float]] = {}
            for task in common:
                for seed, value in by_cell.get((method, task, meta.name), {}).items():
                    if value is not None and math.isfinite(value):
                        per_seed.setdefault(seed, []).append(value)
            overall[(method, meta.name)] = Cell.of([math.fsum(v) / len(v) for v in per_seed.values()])
    return Leaderboard(
        methods=method_list,
        tasks=tasks,
        metrics=metric_list,
        per_task=per_task,
        common_tasks=common,
        overall=overall,
        seeds=seeds,
        bundle_hashes=bundle_hashes,
        run_ids=run_ids,
    )
