"""Env step speed of ``ZeroHOI/BoxHold-v0`` against Gymnasium's Humanoid-v5, on one core.

For each env (made with ``gymnasium.make``, default wrappers) it runs random actions (seeded),
resetting when an episode ends, and times the ``step`` calls alone. It then replays the exact
same control sequence on the same compiled model with bare ``mj_step(model, data, nstep)``
calls (episodes reset at the same steps, untimed), which is the physical limit of the design;
the Python overhead per step is the difference. Each figure is the median of ``--repeats``
repeats. Times are the CPU time of this thread (``time.thread_time``), so that other processes
on a shared machine do not inflate them; the process is pinned to one core.

Run: ``python benchmarks/env_step.py [--steps 1000] [--repeats 5]``. The last line is
``RESULT steps_per_s=... overhead_us=... overhead_vs_humanoid=... physics_ratio=... humanoid_v5_steps_per_s=...``
where ``physics_ratio`` is our step time over the raw ``mj_step`` time of its substeps.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import gymnasium as gym
import mujoco
import numpy as np


def timed_episode_run(env, actions: np.ndarray, seed: int) -> tuple[float, list[int], np.ndarray]:
    """Step through ``actions`` (resetting on episode end); CPU seconds spent in ``step``,
    the step indices after which a reset happened, and the ctrl applied at every step."""
    data = env.unwrapped.data
    env.reset(seed=seed)
    resets, ctrls = [], np.empty((len(actions), env.unwrapped.model.nu))
    total = 0.0
    for k, action in enumerate(actions):
        t0 = time.thread_time()
        _, _, terminated, truncated, _ = env.step(action)
        total += time.thread_time() - t0
        ctrls[k] = data.ctrl
        if terminated or truncated:
            resets.append(k)
            env.reset()
    return total, resets, ctrls


def raw_replay(env, ctrls: np.ndarray, resets: list[int], seed: int, nstep: int) -> float:
    """CPU seconds of the bare ``mj_step`` calls that reproduce the same trajectory."""
    model, data = env.unwrapped.model, env.unwrapped.data
    env.reset(seed=seed)
    reset_after = set(resets)
    total = 0.0
    for k, ctrl in enumerate(ctrls):
        data.ctrl[:] = ctrl
        t0 = time.thread_time()
        mujoco.mj_step(model, data, nstep=nstep)
        total += time.thread_time() - t0
        if k in reset_after:
            env.reset()
    return total


def measure(env_id: str, nstep: int, steps: int, repeats: int, seed: int = 0, **kwargs) -> dict[str, float]:
    env = gym.make(env_id, **kwargs)
    rng = np.random.default_rng(seed)
    actions = rng.uniform(env.action_space.low, env.action_space.high, (steps,) + env.action_space.shape).astype(np.float32)
    timed_episode_run(env, actions[: min(50, steps)], seed)  # warm-up
    step_us, raw_us = [], []
    for _ in range(repeats):
        total, resets, ctrls = timed_episode_run(env, actions, seed)
        raw = raw_replay(env, ctrls, resets, seed, nstep)
        step_us.append(total / steps * 1e6)
        raw_us.append(raw / steps * 1e6)
    env.close()
    print(f"{env_id}: step us {np.round(step_us, 1).tolist()}, raw us {np.round(raw_us, 1).tolist()}")
    step, raw = statistics.median(step_us), statistics.median(raw_us)
    overhead = statistics.median([s - r for s, r in zip(step_us, raw_us)])
    return {"step_us": step, "raw_us": raw, "overhead_us": overhead}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=1000)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--task", default="BoxHold")
    args = parser.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})

    import zerohoi_env.envs  # noqa: F401  (registers the ZeroHOI ids)
    from zerohoi_env.sim.model import SimConfig

    ours = measure(f"ZeroHOI/{args.task}-v0", SimConfig().substeps, args.steps, args.repeats)
    probe = gym.make("Humanoid-v5")
    frame_skip = probe.unwrapped.frame_skip
    probe.close()
    humanoid = measure("Humanoid-v5", frame_skip, args.steps, args.repeats)

    for name, r in (("ZeroHOI/" + args.task, ours), ("Humanoid-v5", humanoid)):
        print(f"{name:22s} step {r['step_us']:8.1f} us   raw mj_step {r['raw_us']:8.1f} us   "
              f"overhead {r['overhead_us']:7.1f} us   {1e6 / r['step_us']:8.1f} steps/s")
    print(
        f"RESULT steps_per_s={1e6 / ours['step_us']:.1f} overhead_us={ours['overhead_us']:.1f} "
        f"overhead_vs_humanoid={ours['overhead_us'] / humanoid['overhead_us']:.2f} "
        f"physics_ratio={ours['step_us'] / ours['raw_us']:.3f} humanoid_v5_steps_per_s={1e6 / humanoid['step_us']:.1f}"
    )


if __name__ == "__main__":
    main()
