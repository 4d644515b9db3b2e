import os

import pytest

from leaderboards.executors import LocalExecutor, make_executor, ray_environment
from tests.leaderboards.lb_helpers import square_or_die


def test_in_process_and_pool_give_the_same_results():
    items = [1, 2, 3, 4, 5]
    serial = sorted((i, r) for i, r, e in LocalExecutor(1).run(square_or_die, items))
    pooled = list(LocalExecutor(2).run(square_or_die, items))
    assert all(e is None for _, _, e in pooled)
    assert sorted((i, r) for i, r, _ in pooled) == serial == [(i, i * i) for i in items]
    assert list(LocalExecutor(2).run(square_or_die, [])) == []


def test_a_dying_worker_fails_only_its_own_item():
    out = {i: (r, e) for i, r, e in LocalExecutor(2).run(square_or_die, [3, -1, 4])}
    assert out[3] == (9, None) and out[4] == (16, None)
    assert out[-1][0] is None and "worker process died" in out[-1][1]


def test_bad_executor_arguments():
    with pytest.raises(ValueError, match="--jobs must be >= 1"):
        LocalExecutor(0)
    with pytest.raises(ValueError, match="--executor must be 'local' or 'ray'"):
        make_executor("slurm")
    with pytest.raises(ValueError, match="--address only applies"):
        make_executor("local", address="auto")
    with pytest.raises(ValueError, match="--ray-cpus-per-job must be > 0"):
        make_executor("ray", cpus_per_job=0)
    ray = make_executor("ray", jobs=3, cpus_per_job=0.5, memory_per_job_mb=512)
    assert (ray.num_cpus, ray.cpus_per_job, ray.memory_per_job_mb) == (3, 0.5, 512)
    assert make_executor("ray", address="auto").num_cpus is None


def test_ray_environment_is_temporary():
    home = os.environ.get("HOME")
    with ray_environment() as _:
        assert os.environ["RAY_USAGE_STATS_ENABLED"] == "0"
        config = os.path.join(os.environ["HOME"], "ray_bootstrap_config.yaml")
        assert os.environ["HOME"] != home
        with open(config) as f:
            assert f.read().strip() == "provider: {type: local}"
    assert os.environ.get("HOME") == home and not os.path.exists(config)
