"""Benchmark jobs: one (task, method, seed) evaluation, picklable, run by any executor.

A job's *config hash* covers everything that decides its scores: method, task bundle content
hash, seed, method options and the definition version of every metric. A stored ``ok`` job with
the same hash is not run again (unless ``--force``), and a changed task bundle or metric
definition gets a new hash, so it is never skipped in favour of a stale result.

Besides the ``metrics.score`` entries, a job whose method reports an episode outcome (physics
methods do, see :mod:`baselines.rollout`) gets two more metric rows, so that the leaderboard and
the regression gate see a tracker that starts falling over or losing its grip:

- ``success`` (%): 100 when the outcome says ``success`` (the episode reached the reference's end
  without termination and the object ended near its reference), else 0; over seeds, a rate;
- ``label_agreement`` (%): 100 x the outcome's share of labelled part-frames whose simulated
  object contact matches the task's contact labels.
"""

from __future__ import annotations

import hashlib
import json
import re
import time
import traceback
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from leaderboards.store import JobRecord

#: outcome key -> (metric name, definition version); values are turned into percent.
OUTCOME_METRICS = {
    "success": ("success", "success@zerohoi-rollout-v1"),
    "label_agreement": ("label_agreement", "label_agreement@zerohoi-rollout-v1"),
}


def config_hash(payload: Mapping) -> str:
    return hashlib.sha256(json.dumps(payload, sort_keys=True, default=str).encode()).hexdigest()[:32]


@dataclass(frozen=True)
class Job:
    """``task`` is the label stored (the bundle's name); ``task_ref`` is what ``evaluate`` loads
    (a registered name or a bundle folder)."""

    task: str
    task_ref: str
    method: str
    seed: int
    bundle_hash: str
    options: tuple[tuple[str, Any], ...] = ()
    definitions: tuple[tuple[str, str], ...] = ()
    rollout_dir: str | None = None
    video_dir: str | None = None
    config_hash: str = field(default="", compare=False)

    def __post_init__(self) -> None:
        payload = {
            "method": self.method,
            "task": self.task,
            "bundle_hash": self.bundle_hash,
            "seed": int(self.seed),
            "options": [list(kv) for kv in self.options],
            "definitions": [list(kv) for kv in self.definitions],
        }
        object.__setattr__(self, "config_hash", config_hash(payload))

    @property
    def label(self) -> str:
        return f"{self.method}/{self.task}/seed {self.seed}"

    def _artefact_path(self, folder: str | None, suffix: str) -> Path | None:
        if folder is None:
            return None
        safe_method = re.sub(r"[^A-Za-z0-9_.-]+", "_", self.method).strip("_") or "method"
        return Path(folder) / self.task / f"{safe_method}-s{self.seed}{suffix}"

    def rollout_path(self) -> Path | None:
        return self._artefact_path(self.rollout_dir, ".npz")

    def video_path(self) -> Path | None:
        """Where a physics method's rollout video goes (``video_dir`` is set for those only)."""
        return self._artefact_path(self.video_dir, ".mp4")


def _record(job: Job, **fields) -> JobRecord:
    return JobRecord(method=job.method, task=job.task, seed=job.seed, bundle_hash=job.bundle_hash, config_hash=job.config_hash, **fields)


def with_outcome_metrics(scores: Mapping[str, Mapping], outcome: Mapping) -> dict[str, Mapping]:
    """``scores`` plus the ``success`` and ``label_agreement`` rows ``outcome`` reports."""
    out = dict(scores)
    for key, (name, definition) in OUTCOME_METRICS.items():
        value = (outcome or {}).get(key)
        if value is None:
            continue
        percent = (100.0 if value else 0.0) if isinstance(value, bool) else 100.0 * float(value)
        out[name] = {"value": percent, "unit": "%", "definition": definition, "higher_is_better": True}
    return out


def run_job(job: Job) -> JobRecord:
    """Evaluate one job; never raises: a failure becomes a record carrying its traceback."""
    start = time.perf_counter()
    try:
        from baselines.evaluate import evaluate

        options = dict(job.options)
        video = job.video_path()
        if video is not None:
            video.parent.mkdir(parents=True, exist_ok=True)
            options["video"] = str(video)
        result = evaluate(job.task_ref, job.method, seed=job.seed, **options)
        outcome = dict(result.outcome or {})
        artefacts = []
        path = job.rollout_path()
        if path is not None:
            path.parent.mkdir(parents=True, exist_ok=True)
            result.motion.save(path)
            artefacts.append(("rollout", str(path.resolve())))
        if video is not None and video.is_file():
            artefacts.append(("video", str(video.resolve())))
        return _record(
            job,
            scores=with_outcome_metrics(result.scores, outcome),
            outcome=outcome,
            seconds=time.perf_counter() - start,
            artefacts=tuple(artefacts),
        )
    except Exception:  # a failing job is recorded (its traceback ends with the error), the rest go on
        return _record(job, error=traceback.format_exc(limit=8), seconds=time.perf_counter() - start)
