"""The regression gate: current results against a committed baseline, per (method, task, metric).

A metric *fails* when it moves the wrong way (up for lower-is-better, down for higher-is-better)
by more than its tolerance, ``max(abs, rel * |baseline|)``, or when a baseline metric has no
current value for a (method, task) pair that the database does have. Pairs absent from the
database are not compared, unless ``strict``; a changed task bundle hash or metric definition is
never compared with its old self: it is a warning, and a failure under ``strict``.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from leaderboards.aggregate import Cell, metric_order
from leaderboards.store import ResultRow, utc_now
from zerohoi_env.io import atomic_write_text

BASELINE_FORMAT = "zerohoi-baseline-v1"
TOLERANCE_FORMAT = "zerohoi-tolerance-v1"
DEFAULT_TOLERANCE_FILE = Path(__file__).with_name("tolerance.json")


class GateError(ValueError):
    """A baseline or tolerance file that cannot be used."""


@dataclass(frozen=True)
class Tolerance:
    abs: float
    rel: float

    def allowed(self, baseline: float) -> float:
        return max(self.abs, self.rel * abs(baseline))


@dataclass(frozen=True)
class Tolerances:
    default: Tolerance
    per_metric: Mapping[str, Tolerance]
    per_method: Mapping[str, Tolerances] = field(default_factory=dict)
    """A method's own tolerances (its default and metrics), in place of these for its rows."""

    def of(self, metric: str, method: str | None = None) -> Tolerance:
        if method in self.per_method:
            return self.per_method[method].of(metric)
        return self.per_metric.get(metric, self.default)


def _tolerance(entry, where: str) -> Tolerance:
    try:
        tol = Tolerance(abs=float(entry.get("abs", 0.0)), rel=float(entry.get("rel", 0.0)))
    except (AttributeError, TypeError, ValueError) as exc:
        raise GateError(f'{where}: expected {{"abs": float, "rel": float}}, got {entry!r}') from exc
    if tol.abs < 0 or tol.rel < 0 or not (math.isfinite(tol.abs) and math.isfinite(tol.rel)):
        raise GateError(f"{where}: tolerances must be finite and >= 0, got {entry!r}")
    return tol


def load_tolerances(path: str | os.PathLike | None = None) -> Tolerances:
    path = Path(path) if path is not None else DEFAULT_TOLERANCE_FILE
    data = _read_json(path, "--tolerance")
    if data.get("format") != TOLERANCE_FORMAT:
        raise GateError(f"--tolerance {path}: expected format {TOLERANCE_FORMAT!r}")
    return _tolerances(data, str(path), methods=True)


def _tolerances(data: dict, where: str, methods: bool) -> Tolerances:
    if not isinstance(data, dict):
        raise GateError(f'{where}: expected {{"default": ..., "metrics": ...}}, got {data!r}')
    default = _tolerance(data.get("default", {}), f"{where}: default")
    per_metric = {name: _tolerance(v, f"{where}: metrics.{name}") for name, v in dict(data.get("metrics", {})).items()}
    per_method = {}
    if methods:
        per_method = {name: _tolerances(v, f"{where}: methods.{name}", methods=False) for name, v in dict(data.get("methods", {})).items()}
    return Tolerances(default, per_metric, per_method)


def _read_json(path: Path, option: str) -> dict:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError as exc:
        raise GateError(f"{option} {path}: no such file") from exc
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise GateError(f"{option} {path}: not readable JSON ({exc})") from exc
    if not isinstance(data, dict):
        raise GateError(f"{option} {path}: expected a JSON object")
    return data


@dataclass(frozen=True)
class BaselineEntry:
    method: str
    task: str
    metric: str
    value: float | None
    unit: str
    definition: str
    higher_is_better: bool
    bundle_hash: str
    seeds: tuple[int, ...]


def load_baseline(path: str | os.PathLike) -> list[BaselineEntry]:
    path = Path(path)
    data = _read_json(path, "--baseline")
    if data.get("format") != BASELINE_FORMAT:
        raise GateError(f"--baseline {path}: expected format {BASELINE_FORMAT!r}")
    out = []
    for i, e in enumerate(data.get("entries", [])):
        try:
            out.append(
                BaselineEntry(
                    method=str(e["method"]),
                    task=str(e["task"]),
                    metric=str(e["metric"]),
                    value=None if e["value"] is None else float(e["value"]),
                    unit=str(e["unit"]),
                    definition=str(e["definition"]),
                    higher_is_better=bool(e["higher_is_better"]),
                    bundle_hash=str(e["bundle_hash"]),
                    seeds=tuple(int(s) for s in e["seeds"]),
                )
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise GateError(f"--baseline {path}: entries[{i}] is malformed ({exc!r})") from exc
    return out


@dataclass(frozen=True)
class Current:
    cell: Cell
    definitions: frozenset[str]
    bundle_hashes: frozenset[str]
    seeds: tuple[int, ...]


def current_values(rows: Sequence[ResultRow]) -> dict[tuple[str, str, str], Current]:
    """Mean over seeds per (method, task, metric) with the definitions and bundle hashes seen."""
    groups: dict[tuple[str, str, str], list[ResultRow]] = {}
    for r in rows:
        groups.setdefault((r.method, r.task, r.metric), []).append(r)
    return {
        key: Current(
            Cell.of([r.value for r in rs]),
            frozenset(r.definition for r in rs),
            frozenset(r.bundle_hash for r in rs),
            tuple(sorted(r.seed for r in rs)),
        )
        for key, rs in groups.items()
    }


@dataclass(frozen=True)
class Comparison:
    method: str
    task: str
    metric: str
    baseline: float | None
    current: float | None
    allowed: float | None
    status: str  # pass | better | worse | missing | absent | changed-bundle | changed-definition | new
    failed: bool
    note: str = ""

    @property
    def delta(self) -> float | None:
        if self.baseline is None or self.current is None:
            return None
        return self.current - self.baseline


@dataclass
class GateReport:
    comparisons: list[Comparison]
    strict: bool

    @property
    def failed(self) -> list[Comparison]:
        return [c for c in self.comparisons if c.failed]

    @property
    def compared(self) -> int:
        return sum(c.status in ("pass", "better", "worse") for c in self.comparisons)

    @property
    def ok(self) -> bool:
        return not self.failed and self.compared > 0


def compare(baseline: Sequence[BaselineEntry], rows: Sequence[ResultRow], tolerances: Tolerances, strict: bool = False) -> GateReport:
    current = current_values(rows)
    pair_hashes: dict[tuple[str, str], set[str]] = {}
    for (m, t, _), cur in current.items():
        pair_hashes.setdefault((m, t), set()).update(cur.bundle_hashes)
    out: list[Comparison] = []
    seen = set()
    for b in baseline:
        key = (b.method, b.task, b.metric)
        seen.add(key)
        cur = current.get(key)

        def make(status, failed, current_value=None, allowed=None, note="", b=b):
            return Comparison(b.method, b.task, b.metric, b.value, current_value, allowed, status, failed, note)

        hashes = pair_hashes.get((b.method, b.task))
        if hashes is None:
            out.append(make("absent", strict, note="no current result for this (method, task)"))
            continue
        if hashes != {b.bundle_hash}:
            out.append(
                make(
                    "changed-bundle",
                    strict,
                    note=f"bundle {b.bundle_hash[:12]} -> {', '.join(sorted(h[:12] for h in hashes))}: not compared",
                )
            )
            continue
        if cur is None or (b.value is not None and cur.cell.mean is None):
            out.append(make("missing", True, note="metric has no current value"))
            continue
        if cur.definitions != {b.definition}:
            out.append(
                make(
                    "changed-definition",
                    strict,
                    cur.cell.mean,
                    note=f"{b.definition} -> {', '.join(sorted(cur.definitions))}: not compared",
                )
            )
            continue
        if b.value is None:
            out.append(make("new", False, cur.cell.mean, note="baseline had no value"))
            continue
        allowed = tolerances.of(b.metric, b.method).allowed(b.value)
        worsening = (b.value - cur.cell.mean) if b.higher_is_better else (cur.cell.mean - b.value)
        if worsening > allowed:
            out.append(make("worse", True, cur.cell.mean, allowed))
        elif worsening < -allowed:
            out.append(make("better", False, cur.cell.mean, allowed, note="improved beyond tolerance: consider --update"))
        else:
            out.append(make("pass", False, cur.cell.mean, allowed))
    for key in sorted(set(current) - seen):
        method, task, metric = key
        out.append(Comparison(method, task, metric, None, current[key].cell.mean, None, "new", False, "no baseline row"))
    order = {m: i for i, m in enumerate(metric_order({c.metric for c in out}))}
    out.sort(key=lambda c: (c.method, c.task, order[c.metric]))
    return GateReport(out, strict)


def _num(v: float | None) -> str:
    return "-" if v is None else f"{v:.6g}"


def format_report(report: GateReport, brief: bool = False) -> str:
    """The table of deltas with marks; ``brief`` leaves out the plain passes."""
    header = ["Method", "Task", "Metric", "Baseline", "Current", "Delta", "Allowed", "Status", "Note"]
    rows = []
    for c in report.comparisons:
        if brief and c.status == "pass":
            continue
        mark = "FAIL" if c.failed else ("WARN" if c.status.startswith("changed") or c.status == "absent" else "ok")
        delta = "-" if c.delta is None else f"{c.delta:+.6g}"
        rows.append([c.method, c.task, c.metric, _num(c.baseline), _num(c.current), delta, _num(c.allowed), f"{mark} {c.status}", c.note])
    widths = [max(len(h), *(len(r[i]) for r in rows)) if rows else len(h) for i, h in enumerate(header)]
    lines = ["  ".join(h.ljust(w) for h, w in zip(header, widths)).rstrip()]
    lines.append("  ".join("-" * w for w in widths))
    lines += ["  ".join(v.ljust(w) for v, w in zip(r, widths)).rstrip() for r in rows]
    failed = report.failed
    if report.compared == 0:
        verdict = "FAIL: no baseline metric was compared (no matching (method, task) results in the database)"
    elif failed:
        verdict = f"FAIL: {len(failed)} of {len(report.comparisons)} rows failed"
    else:
        verdict = f"PASS: {report.compared} metrics compared, none worse beyond tolerance"
    lines += ["", verdict + (" (strict)" if report.strict else "")]
    return "\n".join(lines)


def baseline_document(rows: Sequence[ResultRow], code_version: str, command: str) -> dict:
    """The current results as a baseline file's content (one entry per method, task, metric)."""
    current = current_values(rows)
    meta = {}
    for r in rows:
        meta[(r.method, r.task, r.metric)] = (r.unit, r.higher_is_better)
    order = {m: i for i, m in enumerate(metric_order({k[2] for k in current}))}
    entries = []
    for key in sorted(current, key=lambda k: (k[0], k[1], order[k[2]])):
        cur = current[key]
        if len(cur.definitions) != 1 or len(cur.bundle_hashes) != 1:
            raise GateError(
                f"{'/'.join(key)}: current rows mix definitions or bundle versions; re-run the benchmark with --force before --update"
            )
        unit, hib = meta[key]
        entries.append(
            {
                "method": key[0],
                "task": key[1],
                "metric": key[2],
                "value": cur.cell.mean,
                "std": cur.cell.std,
                "seeds": list(cur.seeds),
                "unit": unit,
                "definition": next(iter(cur.definitions)),
                "higher_is_better": hib,
                "bundle_hash": next(iter(cur.bundle_hashes)),
            }
        )
    return {"format": BASELINE_FORMAT, "created_at": utc_now(), "code_version": code_version, "command": command, "entries": entries}


def write_baseline(path: str | os.PathLike, document: Mapping) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(path, json.dumps(document, indent=1, sort_keys=False) + "\n")
