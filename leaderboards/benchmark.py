"""``zerohoi benchmark``: run every (task, method, seed) job, store the scores, show the leaderboard.

The embedded default is the built-in task suite with the shipped deterministic and sanity-floor
baselines on the local process pool. Seeds: with one seed, physics methods start at the
reference's first frame exactly (the paper's start, bit-reproducible, what the committed
baseline holds); with ``--seeds N`` > 1 the seeds perturb the initial state with
``SEEDED_INIT_NOISE_RAD`` unless ``--init-noise`` says otherwise, so mean ± std over seeds
measures robustness. Kinematic methods do not depend on the seed at all.
"""

from __future__ import annotations

import os
import platform
import subprocess
import sys
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from importlib import metadata
from pathlib import Path
from typing import Any, TextIO

from leaderboards.jobs import Job, config_hash, run_job
from leaderboards.store import JobRecord, Store

DEFAULT_METHODS = ("kinematic", "pd-playback", "track:test", "zero-action", "random")
"""Methods run when none are named: the paper's "w/o physics tracking" row (kinematic), its "Ours"
row (the training-free tracker, its fast preset), pd-playback and the floors; ``ppo`` joins them
when every selected task ships a policy."""
SEEDED_INIT_NOISE_RAD = 0.02
VERSIONED_PACKAGES = (
    "zerohoi",
    "numpy",
    "scipy",
    "mujoco",
    "gymnasium",
    "torch",
    "stable-baselines3",
    "trimesh",
    "scikit-learn",
    "matplotlib",
    "ray",
)


@dataclass
class BenchmarkConfig:
    tasks: Sequence[str] | str = "all"
    methods: Sequence[str] | None = None
    seeds: int = 1
    executor: str = "local"
    jobs: int = 1
    address: str | None = None
    db: str | os.PathLike = "results.sqlite"
    out: str | os.PathLike | None = "report"
    force: bool = False
    init_noise: float | None = None
    options: dict[str, Any] = field(default_factory=dict)
    rollouts: bool = True
    videos: bool = False
    ray_isolate_home: bool = True
    ray_cpus_per_job: float = 1.0
    ray_memory_mb: float | None = None

    def validate(self) -> None:
        if int(self.seeds) < 1:
            raise ValueError(f"--seeds must be >= 1, got {self.seeds}")
        if self.methods is not None and not self.methods:
            raise ValueError("--methods: no method given")
        if self.init_noise is not None and not self.init_noise >= 0:
            raise ValueError(f"--init-noise must be >= 0, got {self.init_noise}")
        from baselines.evaluate import parse_method

        for m in self.methods or ():
            parse_method(m)

    @property
    def effective_init_noise(self) -> float:
        if self.init_noise is not None:
            return float(self.init_noise)
        return 0.0 if int(self.seeds) == 1 else SEEDED_INIT_NOISE_RAD


@dataclass
class BenchmarkOutcome:
    run_id: int
    methods: list[str]
    jobs: list[Job]
    skipped: list[Job]
    records: list[JobRecord]

    @property
    def failed(self) -> list[JobRecord]:
        return [r for r in self.records if not r.ok]


def split_list(text: str) -> list[str]:
    return [p.strip() for p in text.split(",") if p.strip()]


def resolve_tasks(tasks: Sequence[str] | str) -> list[tuple[str, str, str]]:
    """``(label, ref, content_hash)`` per task; ``"all"`` is every registered task."""
    from zerohoi_env.tasks import TaskBundle, list_tasks

    if isinstance(tasks, str):
        refs = sorted(list_tasks()) if tasks == "all" else split_list(tasks)
    else:
        refs = list(tasks)
    if not refs:
        raise ValueError("--tasks: no task found (none registered; set ZEROHOI_TASK_PATH or pass folders)")
    out, labels = [], {}
    for ref in refs:
        bundle = TaskBundle.load(ref)
        if bundle.name in labels and labels[bundle.name] != ref:
            raise ValueError(f"--tasks: {labels[bundle.name]!r} and {ref!r} are both named {bundle.name!r}")
        labels[bundle.name] = ref
        out.append((bundle.name, str(ref), bundle.content_hash()))
    return out


def metric_definitions() -> tuple[tuple[str, str], ...]:
    """(metric, definition version) of every metric a job stores: ``metrics.score``'s and the
    outcome rows of :mod:`leaderboards.jobs`."""
    import metrics
    from leaderboards.jobs import OUTCOME_METRICS

    pairs = {name: str(info["definition"]) for name, info in metrics.METRIC_INFO.items()}
    pairs.update(dict(OUTCOME_METRICS.values()))
    return tuple(sorted(pairs.items()))


def _is_physics(method: str) -> bool:
    from baselines.evaluate import PHYSICS_KINDS, parse_method

    return parse_method(method).kind in PHYSICS_KINDS


def default_methods(task_labels: Sequence[str]) -> list[str]:
    """``DEFAULT_METHODS``, plus ``ppo`` when a shipped policy exists for every task (a method
    with fewer tasks would shrink the set of common tasks every mean is taken over)."""
    from baselines.ppo import POLICY_DIR

    methods = list(DEFAULT_METHODS)
    if task_labels and all((Path(POLICY_DIR) / f"{label}.pt").is_file() for label in task_labels):
        methods.append("ppo")
    return methods


def make_jobs(cfg: BenchmarkConfig, tasks: Sequence[tuple[str, str, str]], methods: Sequence[str]) -> list[Job]:
    definitions = metric_definitions()
    if cfg.videos and cfg.out is None:
        raise ValueError("--videos needs an --out folder to write them to")
    rollout_dir = str(Path(cfg.out) / "rollouts") if (cfg.out is not None and cfg.rollouts) else None
    video_dir = str(Path(cfg.out) / "videos") if cfg.videos else None
    jobs = []
    for label, ref, bundle_hash in tasks:
        for method in methods:
            opts = dict(cfg.options)
            physics = _is_physics(method)
            if physics:
                opts.setdefault("init_noise", cfg.effective_init_noise)
            for seed in range(int(cfg.seeds)):
                jobs.append(
                    Job(
                        task=label,
                        task_ref=ref,
                        method=method,
                        seed=seed,
                        bundle_hash=bundle_hash,
                        options=tuple(sorted(opts.items())),
                        definitions=definitions,
                        rollout_dir=rollout_dir,
                        video_dir=video_dir if physics else None,
                    )
                )
    return jobs


def code_version() -> str:
    """The distribution version plus the git commit (and ``-dirty``) when run from a checkout."""
    try:
        version = metadata.version("zerohoi")
    except metadata.PackageNotFoundError:
        version = "unknown"
    root = Path(__file__).resolve().parent.parent
    if (root / ".git").exists():
        try:
            sha = subprocess.run(
                ["git", "-C", str(root), "rev-parse", "--short=12", "HEAD"], capture_output=True, text=True, timeout=10
            ).stdout.strip()
            dirty = subprocess.run(
                ["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"], capture_output=True, text=True, timeout=10
            ).stdout.strip()
            if sha:
                version += f"+g{sha}" + (".dirty" if dirty else "")
        except (OSError, subprocess.SubprocessError):
            pass
    return version


def package_versions() -> dict[str, str]:
    out = {"python": platform.python_version()}
    for name in VERSIONED_PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


def run_benchmark(cfg: BenchmarkConfig, command: str, progress: bool = True, log: TextIO | None = None) -> BenchmarkOutcome:
    """Run the jobs not yet stored (all with ``force``) and record them in ``cfg.db``;
    progress and the plan go to ``log`` (default: stderr)."""
    from tqdm import tqdm

    from leaderboards.executors import make_executor

    log = log if log is not None else sys.stderr
    cfg.validate()
    tasks = resolve_tasks(cfg.tasks)
    methods = list(cfg.methods) if cfg.methods is not None else default_methods([t[0] for t in tasks])
    jobs = make_jobs(cfg, tasks, methods)
    executor = make_executor(
        cfg.executor,
        jobs=cfg.jobs,
        address=cfg.address,
        isolate_home=cfg.ray_isolate_home,
        cpus_per_job=cfg.ray_cpus_per_job,
        memory_per_job_mb=cfg.ray_memory_mb,
    )
    with Store(cfg.db) as store:
        done = set() if cfg.force else store.done_config_hashes(j.config_hash for j in jobs)
        todo = [j for j in jobs if j.config_hash not in done]
        skipped = [j for j in jobs if j.config_hash in done]
        run_config = {
            k: (list(v) if isinstance(v, tuple) else v)
            for k, v in asdict(cfg).items()
            if k not in ("db", "out", "force", "jobs", "executor", "address", "videos", "rollouts") and not k.startswith("ray_")
        }
        run_config["tasks"] = [[label, h] for label, _, h in tasks]
        run_config["methods"] = methods
        run_config["init_noise"] = cfg.effective_init_noise
        run_id = store.start_run(command, code_version(), package_versions(), run_config, config_hash(run_config))
        print(
            f"run {run_id}: {len(jobs)} jobs ({len(tasks)} tasks x {len(methods)} methods x "
            f"{cfg.seeds} seeds), {len(skipped)} already stored, {len(todo)} to run on "
            f"{executor.name} ({cfg.jobs} workers)",
            file=log,
        )
        records: list[JobRecord] = []
        complete = False
        try:
            bar = tqdm(total=len(todo), desc="benchmark", unit="job", file=log, disable=not progress or not todo)
            with bar:
                for job, record, error in executor.run(run_job, todo):
                    if record is None:
                        record = JobRecord(job.method, job.task, job.seed, job.bundle_hash, job.config_hash, error=error)
                    store.record_job(run_id, record)
                    records.append(record)
                    bar.update(1)
                    bar.set_postfix_str(f"failed={sum(not r.ok for r in records)} last={job.label}")
            complete = True
        finally:
            store.finish_run(run_id, complete=complete)
    return BenchmarkOutcome(run_id=run_id, methods=methods, jobs=jobs, skipped=skipped, records=records)
