"""Env step speed of ``ZeroHOI/BoxHold-v0`` against Gymnasium's Humanoid-v5, on one core.

For each env (made with ``gymnasium.make``, default wrappers) it runs random actions (seeded),
resetting when an episode ends, and times the ``step`` calls alone. Right after each step it
replays that step from the same physics state on the same compiled model with a bare
``mj_step(model, data, nstep)`` call, which is the physical limit of the design. The Python
overhead per step is the difference, taken as its median over the steps of a repeat: on a
shared host the physics time of two identical steps differs by up to +-200 us, and the mean of
the differences moved by +-100 us from run to run where the median moves by a few. Each figure
is the median of ``--repeats`` repeats. Times are the CPU time of this thread
(``time.thread_time``), so that other processes do not inflate them; the process is pinned to
one core.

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


def paired_run(env, actions: np.ndarray, seed: int, nstep: int) -> tuple[np.ndarray, np.ndarray]:
    """CPU seconds spent in each ``env.step`` over ``actions`` (resetting at episode ends), and in bare
    ``mj_step`` calls that replay each step right after it ran: the physics state before the step
    is restored (``mj_setState``) and the env's ctrl values applied, which reproduces the step
    bit for bit, so both see the same contacts and solver work. Pairing step by step (rather than
    timing two long runs) makes both halves see the same machine: on a shared host the physics
    time of a whole run drifts by 10-20 %, far more than the overhead being measured."""
    model, data = env.unwrapped.model, env.unwrapped.data
    spec = mujoco.mjtState.mjSTATE_INTEGRATION
    before = np.empty(mujoco.mj_stateSize(model, spec))
    env.reset(seed=seed)
    env_s, raw_s = np.empty(len(actions)), np.empty(len(actions))
    for k, action in enumerate(actions):
        mujoco.mj_getState(model, data, before, spec)
        t0 = time.thread_time()
        _, _, terminated, truncated, _ = env.step(action)
        env_s[k] = time.thread_time() - t0
        after, ctrl = data.qpos.copy(), data.ctrl.copy()
        mujoco.mj_setState(model, data, before, spec)  # the state includes ctrl: set the step's own
        data.ctrl[:] = ctrl
        t0 = time.thread_time()
        mujoco.mj_step(model, data, nstep=nstep)
        raw_s[k] = time.thread_time() - t0
        if not np.array_equal(data.qpos, after):
            raise RuntimeError("the bare mj_step replay did not reproduce the step; the timings would not compare")
        if terminated or truncated:
            env.reset()
    return env_s, raw_s


def measure(env_id: str, nstep: int, steps: int, repeats: int, seed: int = 0, **kwargs) -> dict[str, float]:
    env = gym.make(env_id, **kwargs)
    rng = np.random.default_rng(seed)
    actions = rng.uniform(env.action_space.low, env.action_space.high, (steps,) + env.action_space.shape).astype(np.float32)
    paired_run(env, actions[: min(50, steps)], seed, nstep)  # warm-up
    step_us, raw_us, overhead_us = [], [], []
    for _ in range(repeats):
        env_s, raw_s = paired_run(env, actions, seed, nstep)
        step_us.append(env_s.mean() * 1e6)
        raw_us.append(raw_s.mean() * 1e6)
        overhead_us.append(float(np.median(env_s - raw_s)) * 1e6)
    env.close()
    print(
        f"{env_id}: step us {np.round(step_us, 1).tolist()}, raw us {np.round(raw_us, 1).tolist()}, overhead us {np.round(overhead_us, 1).tolist()}"
    )
    return {"step_us": statistics.median(step_us), "raw_us": statistics.median(raw_us), "overhead_us": statistics.median(overhead_us)}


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
        print(
            f"{name:22s} step {r['step_us']:8.1f} us   raw mj_step {r['raw_us']:8.1f} us   "
            f"overhead {r['overhead_us']:7.1f} us   {1e6 / r['step_us']:8.1f} steps/s"
        )
    print(
        f"RESULT steps_per_s={1e6 / ours['step_us']:.1f} overhead_us={ours['overhead_us']:.1f} "
        f"overhead_vs_humanoid={ours['overhead_us'] / humanoid['overhead_us']:.2f} "
        f"physics_ratio={ours['step_us'] / ours['raw_us']:.3f} humanoid_v5_steps_per_s={1e6 / humanoid['step_us']:.1f}"
    )


if __name__ == "__main__":
    main()
