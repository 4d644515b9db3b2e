"""Executors: run a picklable function over independent items, yielding results as they finish.

``executor.run(fn, items)`` yields ``(item, result, error)`` in completion order; ``error`` is a
string when the worker itself died (a crash in native code, a lost Ray node), else None. The
functions given here are expected to catch their own exceptions (``run_job`` does), so an error
means the item could not be run at all.

- ``LocalExecutor(jobs)``: a process pool (spawned workers, one BLAS/OpenMP thread each, so J
  workers use J cores). ``jobs=1`` runs in the calling process, which is the quickest for a few
  cheap jobs and the easiest to debug. A worker that dies breaks the pool: the items that were
  still unfinished are rerun each in a fresh worker of its own, so only the culprit fails.
- ``RayExecutor(address)``: each item is a Ray task declaring ``num_cpus`` (and optionally memory)
  per job. With no address it starts a private local instance on the loopback with usage stats
  off and, unless told otherwise, a throw-away ``HOME`` whose ``ray_bootstrap_config.yaml``
  declares ``provider: {type: local}``: measured here, Ray's usage module otherwise probes cloud
  metadata addresses (169.254.169.254, a cloud DNS name) at start even with usage stats off.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

_SINGLE_THREAD_ENV = {"OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}
RAY_BOOTSTRAP_CONFIG = "provider: {type: local}\n"


def _init_worker() -> None:
    # Runs in each spawned worker before any numeric library is imported.
    os.environ.update(_SINGLE_THREAD_ENV)


@dataclass
class LocalExecutor:
    jobs: int = 1
    name = "local"

    def __post_init__(self) -> None:
        if int(self.jobs) < 1:
            raise ValueError(f"--jobs must be >= 1, got {self.jobs}")
        self.jobs = int(self.jobs)

    def run(self, fn: Callable[[Any], Any], items: Sequence[Any]) -> Iterator[tuple[Any, Any, str | None]]:
        if not items:
            return
        if self.jobs == 1:
            for item in items:
                yield item, fn(item), None
            return
        import multiprocessing

        ctx = multiprocessing.get_context("spawn")
        suspects = []
        with ProcessPoolExecutor(max_workers=min(self.jobs, len(items)), mp_context=ctx, initializer=_init_worker) as pool:
            futures = {pool.submit(fn, item): item for item in items}
            not_done = set(futures)
            while not_done:
                done, not_done = wait(not_done, return_when=FIRST_COMPLETED)
                for fut in done:
                    try:
                        result = fut.result()
                    except BrokenProcessPool:
                        suspects.append(futures[fut])
                        continue
                    yield futures[fut], result, None
        # A dead worker fails every job in flight; rerun those one per fresh worker, so that a
        # crash is charged to the job that causes it and the innocent ones still finish.
        for item in suspects:
            with ProcessPoolExecutor(max_workers=1, mp_context=ctx, initializer=_init_worker) as pool:
                try:
                    yield item, pool.submit(fn, item).result(), None
                except BrokenProcessPool:
                    yield item, None, "worker process died while running this job (a crash in native code?)"


@contextmanager
def ray_environment(isolate_home: bool = True) -> Iterator[None]:
    """Usage stats off and, if ``isolate_home``, a temporary HOME holding a local-provider
    bootstrap config, for the lifetime of the Ray processes started inside."""
    saved = {k: os.environ.get(k) for k in ("RAY_USAGE_STATS_ENABLED", "HOME")}
    home = tempfile.mkdtemp(prefix="zerohoi-ray-home-") if isolate_home else None
    try:
        os.environ["RAY_USAGE_STATS_ENABLED"] = "0"
        if home is not None:
            with open(os.path.join(home, "ray_bootstrap_config.yaml"), "w", encoding="utf-8") as f:
                f.write(RAY_BOOTSTRAP_CONFIG)
            os.environ["HOME"] = home
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
        if home is not None:
            shutil.rmtree(home, ignore_errors=True)


@dataclass
class RayExecutor:
    address: str | None = None
    num_cpus: int | None = 2
    cpus_per_job: float = 1.0
    memory_per_job_mb: float | None = None
    isolate_home: bool = True
    name = "ray"

    def __post_init__(self) -> None:
        try:
            import ray  # noqa: F401
        except ImportError as exc:
            raise ValueError("--executor ray needs Ray: pip install 'zerohoi[ray]'") from exc
        if self.cpus_per_job <= 0:
            raise ValueError(f"--ray-cpus-per-job must be > 0, got {self.cpus_per_job}")

    def _init_kwargs(self) -> dict:
        kwargs: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False, "runtime_env": {"env_vars": dict(_SINGLE_THREAD_ENV)}}
        if self.address:
            kwargs["address"] = self.address
        else:
            # The private instance's node address is the loopback, so its processes reach each
            # other over 127.0.0.1.
            kwargs.update(num_cpus=self.num_cpus, _node_ip_address="127.0.0.1", logging_level="warning")
        return kwargs

    def run(self, fn: Callable[[Any], Any], items: Sequence[Any]) -> Iterator[tuple[Any, Any, str | None]]:
        if not items:
            return
        import ray

        with ray_environment(self.isolate_home):
            started_here = not ray.is_initialized()
            if started_here:
                ray.init(**self._init_kwargs())
            try:
                options: dict[str, Any] = {"num_cpus": self.cpus_per_job, "max_retries": 0}
                if self.memory_per_job_mb:
                    options["memory"] = int(self.memory_per_job_mb * 2**20)
                remote = ray.remote(**options)(fn)
                refs = {remote.remote(item): item for item in items}
                while refs:
                    done, _ = ray.wait(list(refs), num_returns=1)
                    item = refs.pop(done[0])
                    try:
                        yield item, ray.get(done[0]), None
                    except ray.exceptions.RayError as exc:
                        yield item, None, f"Ray task failed: {type(exc).__name__}: {exc}"
            finally:
                if started_here:
                    ray.shutdown()


def make_executor(
    kind: str,
    jobs: int = 1,
    address: str | None = None,
    isolate_home: bool = True,
    cpus_per_job: float = 1.0,
    memory_per_job_mb: float | None = None,
) -> LocalExecutor | RayExecutor:
    """``jobs`` is the pool size (local) or the CPUs of a private Ray instance (ray, no address)."""
    if kind == "local":
        if address:
            raise ValueError("--address only applies to --executor ray")
        return LocalExecutor(jobs)
    if kind == "ray":
        return RayExecutor(
            address=address or None,
            num_cpus=None if address else max(1, int(jobs)),
            cpus_per_job=cpus_per_job,
            memory_per_job_mb=memory_per_job_mb,
            isolate_home=isolate_home,
        )
    raise ValueError(f"--executor must be 'local' or 'ray', got {kind!r}")
