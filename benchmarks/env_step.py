"""Env step speed of ``ZeroHOI/BoxHold-v5`` (the latest id) against Gymnasium's Humanoid-v5, on one core.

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

The fingered body's physics (issue 18): ``SimConfig.v1()``, ``.v2()``, ``.v3()`` or ``.v4()`` (``--sim``; or
``--substeps N`` of it) against the v0 body (``SimConfig()``) in the same run. Both models step
through the same seeded uniform random residual actions (the env's mapping: reference hinge angles of the next frame + 0.5
rad * a, the fingers about the bundle's finger targets) in episodes of ``--physics-steps`` policy
steps from the reference's first frame; the two are interleaved step by step (their order
alternating) so that both see the same machine, and each ``mj_step(nstep)`` call is timed alone.
``physics_vs_v0`` is the ratio of the mean CPU times per 30 Hz step (the median over repeats);
MuJoCo's own timers (``data.timer``, wall clock) split both into stages (shares of their sum).
Random actions keep the hands off the object, so ``physics_hold_vs_v1`` times the states where
the object is held: each body's own pd-playback of BoxHold and WoodenBoxRaise in the env, replayed
with bare ``mj_step`` calls, the candidate over ``SimConfig.v1()`` (the v0 body drops
WoodenBoxRaise's box within 20 steps, so its states would not compare).
Stability: uniform random actions in both action modes (residual and absolute, the env's
scales), 300 policy steps with no termination, on BoxHold and WoodenBoxRaise; an episode is stable when MuJoCo flags no bad position, velocity or
acceleration and |qacc| stays at most the env's ``max_abs_qacc``. ``--full`` runs 20 episodes per
task and mode (the issue's target) and the fidelity check: root-held PD playback of every built-in
reference (the root set on the reference path before each substep with a large root armature, as
``benchmarks/grip.py`` does; fingers tracking the bundle's finger targets), mean object and body
position errors of the candidate over those of the same fingered body under v0's settings
(``SimConfig(fingers=True)``), with two controllers:

- ``fidelity_obj``, ``fidelity_body``: bare PD, the body targets led by ``kd/kp`` times the
  reference velocity and nothing else. Three objects fall out of the hands (WoodenBoxRaise,
  GuitarPlay, YogaBallHold give 3/4 of the suite's mean error), and how far a dropped object rolls
  is chaotic, so ``fidelity_obj_held`` gives the object ratio over the tasks the reference body keeps
  the object in (mean error under 10 cm);
- ``fidelity_obj_env``, ``fidelity_body_env`` (and ``fidelity_obj_held_env``): the v1 env's
  residual base (``version_defaults(1)``: velocity lead, the arms' inverse dynamics, the grip), the
  controller that the env's zero action plays the reference with; here 9 of 12 objects stay in the
  hands in both simulations, so the ratio measures the simulation rather than the roll.

Run: ``python benchmarks/env_step.py [--steps 1000] [--repeats 5] [--full] [--sim v1|v2|v3|v4] [--substeps 5]``.
The last line is ``RESULT steps_per_s=... overhead_us=... overhead_vs_humanoid=... physics_ratio=...
humanoid_v5_steps_per_s=... physics_us_per_step=... physics_v0_us_per_step=... physics_vs_v0=...
physics_hold_vs_v1=... stable=N/M`` (and with ``--full`` ``fidelity_obj=... fidelity_body=...
fidelity_obj_held=... fidelity_obj_env=... fidelity_body_env=... fidelity_obj_held_env=...``, ratios to the reference body, target within 1 +- 0.1), where
``physics_ratio`` is our v0 env step time over the raw ``mj_step`` time of its substeps.
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import time
from dataclasses import replace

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


SIM_CHOICES = ("v1", "v2", "v3", "v4")
"""``--sim``: the ``SimConfig`` classmethod of the fingered body to measure."""
STABILITY_TASKS = ("BoxHold", "WoodenBoxRaise")
STABILITY_STEPS = 300
TIMER_STAGES = ("POSITION", "VELOCITY", "ACTUATION", "CONSTRAINT", "ADVANCE")


class PhysicsRun:
    """One task model under one ``SimConfig``, stepped with the env's action mapping."""

    def __init__(self, task: str, cfg):
        from zerohoi_env.sim.model import bundle_model
        from zerohoi_env.sim.reference import prepare_reference
        from zerohoi_env.tasks import TaskBundle

        bundle = TaskBundle.load(task)
        self.sim = bundle_model(bundle, cfg)
        self.ref = prepare_reference(bundle.reference, self.sim, bundle.finger_targets if cfg.fingers else None, bundle.drive)
        self.model, self.data = self.sim.model, mujoco.MjData(self.sim.model)
        self.base = np.concatenate([self.ref.hinge_target, self.ref.finger_target], axis=1)
        self.actuated = np.concatenate([self.sim.hinge_qpos, self.sim.finger_qpos]).astype(np.int64)
        warn = mujoco.mjtWarning
        self.warnings = (warn.mjWARN_BADQPOS, warn.mjWARN_BADQVEL, warn.mjWARN_BADQACC)

    def reset(self) -> None:
        d = self.data
        mujoco.mj_resetData(self.model, d)
        d.qpos[:], d.qvel[:] = self.ref.qpos_drive[0], self.ref.qvel_drive[0]
        d.ctrl[:] = d.qpos[self.actuated]
        mujoco.mj_forward(self.model, d)

    def set_action(self, k: int, a: np.ndarray, mode: str = "residual") -> None:
        t = min(k + 1, self.ref.num_frames - 1)
        if mode == "residual":
            self.data.ctrl[:] = self.base[t] + 0.5 * a
        else:
            self.data.ctrl[:] = math.pi * a

    def bad(self, max_abs_qacc: float) -> bool:
        d = self.data
        return (
            any(d.warning[w].number for w in self.warnings) or not np.isfinite(d.qvel).all() or float(np.abs(d.qacc).max()) > max_abs_qacc
        )


def physics_cost(task: str, candidate, steps: int, episodes: int, repeats: int, seed: int = 0) -> dict:
    """Mean CPU us per 30 Hz step of the v0 body and the candidate, interleaved, and their ratio."""
    from zerohoi_env.sim.model import SimConfig

    runs = {"v0": PhysicsRun(task, SimConfig()), "candidate": PhysicsRun(task, candidate)}
    nu = max(r.model.nu for r in runs.values())
    stage = {n: getattr(mujoco.mjtTimer, f"mjTIMER_{n}") for n in TIMER_STAGES}
    ratios, means, stages = [], {n: [] for n in runs}, {n: dict.fromkeys(TIMER_STAGES, 0.0) for n in runs}
    counts = {n: 0 for n in runs}
    for rep in range(repeats):
        spent = {n: 0.0 for n in runs}
        for e in range(episodes):
            rng = np.random.default_rng(seed + 1000 * rep + e)
            for r in runs.values():
                r.reset()
            for k in range(steps):
                a = rng.uniform(-1.0, 1.0, nu)
                order = list(runs.items()) if k % 2 == 0 else list(runs.items())[::-1]
                for name, r in order:
                    r.set_action(k, a[: r.model.nu])
                    t0 = time.thread_time()
                    mujoco.mj_step(r.model, r.data, nstep=r.sim.substeps)
                    spent[name] += time.thread_time() - t0
            for name, r in runs.items():
                for key, timer in stage.items():
                    stages[name][key] += r.data.timer[timer].duration
                counts[name] += steps
        for name in runs:
            means[name].append(spent[name] / (episodes * steps) * 1e6)
        ratios.append(means["candidate"][-1] / means["v0"][-1])
    print(f"physics per 30 Hz step ({task}, residual random actions, {repeats} x {episodes} x {steps} steps):")
    for name, r in runs.items():
        total = sum(stages[name].values())
        split = "  ".join(f"{k.lower()} {100 * v / total:4.1f}%" for k, v in stages[name].items())
        print(f"  {name:9s} nv={r.model.nv:3d} substeps={r.sim.substeps}  us {np.round(means[name], 1).tolist()}   mj_step stages: {split}")
    print(f"  candidate / v0 per repeat: {np.round(ratios, 3).tolist()}")
    return {
        "candidate_us": statistics.median(means["candidate"]),
        "v0_us": statistics.median(means["v0"]),
        "ratio": statistics.median(ratios),
    }


def stability(candidate, episodes: int, max_abs_qacc: float, steps: int = STABILITY_STEPS) -> tuple[int, int]:
    """Random-action episodes (both modes, ``STABILITY_TASKS``) that stay stable, and how many ran."""
    stable = total = 0
    for task in STABILITY_TASKS:
        r = PhysicsRun(task, candidate)
        for mode in ("residual", "absolute"):
            ok = 0
            for e in range(episodes):
                rng = np.random.default_rng(e)
                r.reset()
                for k in range(steps):
                    r.set_action(k, rng.uniform(-1.0, 1.0, r.model.nu), mode)
                    mujoco.mj_step(r.model, r.data, nstep=r.sim.substeps)
                    if r.bad(max_abs_qacc):
                        break
                else:
                    ok += 1
            print(f"stability {task:15s} {mode:8s} {ok}/{episodes}")
            stable, total = stable + ok, total + episodes
    return stable, total


def playback_states(task: str, cfg) -> tuple[mujoco.MjModel, list[tuple[np.ndarray, np.ndarray]], int]:
    """The env's pd-playback (``ZeroHOI/<task>-v1`` with ``sim_config=cfg``, residual mode, zero
    action) to its end: the model, each step's physics state before it and its ctrl, and the substeps."""
    from zerohoi_env.envs.registration import make_env

    env = make_env(task, action_mode="residual", version=1, sim_config=cfg)
    m, d = env.unwrapped.model, env.unwrapped.data
    spec = mujoco.mjtState.mjSTATE_INTEGRATION
    env.reset(seed=0)
    zero = np.zeros(env.action_space.shape, dtype=env.action_space.dtype)
    states, done = [], False
    while not done:
        state = np.empty(mujoco.mj_stateSize(m, spec))
        mujoco.mj_getState(m, d, state, spec)
        _, _, terminated, truncated, _ = env.step(zero)
        states.append((state, d.ctrl.copy()))
        done = terminated or truncated
    env.close()
    return m, states, env.unwrapped.sim.substeps


def hold_cost(candidate, repeats: int) -> float:
    """Physics CPU time per 30 Hz step in the states of pd-playback (the object in the hands, where
    tracking and a near-converged policy spend their time), candidate over ``SimConfig.v1()``: each
    body's own playback of every ``STABILITY_TASKS`` task is recorded, then its steps are replayed
    with bare ``mj_step`` calls, the two bodies interleaved step by step; the median over repeats
    of the ratio of the summed times (over the steps both episodes reach)."""
    from zerohoi_env.sim.model import SimConfig

    spec = mujoco.mjtState.mjSTATE_INTEGRATION
    ratios = []
    recorded = {
        task: {"v1": playback_states(task, SimConfig.v1()), "candidate": playback_states(task, candidate)} for task in STABILITY_TASKS
    }
    for _ in range(repeats):
        spent = {"v1": 0.0, "candidate": 0.0}
        for runs in recorded.values():
            data = {name: mujoco.MjData(m) for name, (m, _, _) in runs.items()}
            for i in range(min(len(states) for _, states, _ in runs.values())):
                for name in ("v1", "candidate") if i % 2 == 0 else ("candidate", "v1"):
                    m, states, nstep = runs[name]
                    state, ctrl = states[i]
                    mujoco.mj_setState(m, data[name], state, spec)
                    data[name].ctrl[:] = ctrl
                    t0 = time.thread_time()
                    mujoco.mj_step(m, data[name], nstep=nstep)
                    spent[name] += time.thread_time() - t0
        ratios.append(spent["candidate"] / spent["v1"])
    lengths = {task: {name: len(r[1]) for name, r in runs.items()} for task, runs in recorded.items()}
    print(f"physics in pd-playback states (steps per episode {lengths}): candidate / v1 per repeat {np.round(ratios, 3).tolist()}")
    return statistics.median(ratios)


def pinned_playback(task: str, cfg, ff) -> tuple[float, float]:
    """Root-held PD playback of a task's reference (:func:`zerohoi_env.sim.playback.root_held_playback`
    with the feedforward ``ff``): mean object and mean body position errors (m) over frames 1..,
    infinite after a blow-up."""
    from zerohoi_env.sim.hands import hand_rot_to_finger_hinges
    from zerohoi_env.sim.playback import root_held_playback
    from zerohoi_env.tasks import TaskBundle

    bundle = TaskBundle.load(task)
    body = np.zeros(bundle.reference.num_frames)
    obj = root_held_playback(
        bundle,
        cfg,
        hand_rot_to_finger_hinges(bundle.reference.hand_rot_or_relaxed),
        hand_rot_to_finger_hinges(bundle.finger_targets),
        ff=ff,
        body_err=body,
    )
    if not np.isfinite(obj).all():
        return float("inf"), float("inf")
    return float(obj[1:].mean()), float(body[1:].mean())


HELD_FIDELITY_ERR_M = 0.10
"""``fidelity_obj_held`` counts the tasks whose reference playback keeps the object within this mean error."""


def fidelity(candidate, ff, label: str) -> tuple[float, float, float]:
    """Suite-mean object and body errors of root-held playback with the feedforward ``ff``,
    candidate over the fingered body under v0's settings; and the object ratio over the tasks whose
    reference keeps the object (mean error under ``HELD_FIDELITY_ERR_M``)."""
    from zerohoi_env.sim.model import SimConfig
    from zerohoi_env.tasks import list_tasks

    reference = SimConfig(fingers=True)
    rows = []
    for task in sorted(list_tasks()):
        ro, rb = pinned_playback(task, reference, ff)
        co, cb = pinned_playback(task, candidate, ff)
        rows.append((ro, rb, co, cb))
        print(
            f"fidelity ({label}) {task:16s} object err cm {100 * ro:7.2f} -> {100 * co:7.2f}   body err cm {100 * rb:5.2f} -> {100 * cb:5.2f}"
        )
    a = np.array(rows)
    held = a[:, 0] < HELD_FIDELITY_ERR_M
    return float(a[:, 2].mean() / a[:, 0].mean()), float(a[:, 3].mean() / a[:, 1].mean()), float(a[held, 2].mean() / a[held, 0].mean())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=1000)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--task", default="BoxHold")
    parser.add_argument("--sim", choices=SIM_CHOICES, default="v1", help="the fingered body's physics to measure: SimConfig.v1() to .v4()")
    parser.add_argument("--substeps", type=int, default=0, help="substeps of the candidate per 30 Hz step (default the --sim config's)")
    parser.add_argument("--physics-steps", type=int, default=100, help="policy steps per physics-cost episode")
    parser.add_argument("--physics-episodes", type=int, default=3)
    parser.add_argument("--full", action="store_true", help="20 stability episodes per task and mode, and the fidelity check")
    args = parser.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})

    import zerohoi_env.envs  # noqa: F401  (registers the ZeroHOI ids)
    from zerohoi_env.envs.registration import VERSION
    from zerohoi_env.envs.track import version_defaults
    from zerohoi_env.sim.model import SimConfig

    ours = measure(f"ZeroHOI/{args.task}-v{VERSION}", version_defaults(VERSION)[0].substeps, args.steps, args.repeats)
    probe = gym.make("Humanoid-v5")
    frame_skip = probe.unwrapped.frame_skip
    probe.close()
    humanoid = measure("Humanoid-v5", frame_skip, args.steps, args.repeats)

    from zerohoi_env.envs.track import TrackConfig

    candidate = getattr(SimConfig, args.sim)()
    if args.substeps:
        candidate = replace(candidate, timestep_s=1.0 / (candidate.policy_hz * args.substeps))
    physics = physics_cost(args.task, candidate, args.physics_steps, args.physics_episodes, args.repeats)
    hold = hold_cost(candidate, args.repeats)
    stable, total = stability(candidate, 20 if args.full else 3, TrackConfig().max_abs_qacc)
    extra = ""
    if args.full:
        from zerohoi_env.sim.feedforward import FeedforwardConfig
        from zerohoi_env.sim.grip import GripConfig

        bare = FeedforwardConfig(velocity_lead=True, inverse_dynamics=False, grip=GripConfig(enabled=False))
        obj, body, obj_held = fidelity(candidate, bare, "bare PD")
        env_obj, env_body, env_held = fidelity(candidate, version_defaults(1)[1], "v1 residual base")
        extra = (
            f" fidelity_obj={obj:.3f} fidelity_body={body:.3f} fidelity_obj_held={obj_held:.3f}"
            f" fidelity_obj_env={env_obj:.3f} fidelity_body_env={env_body:.3f} fidelity_obj_held_env={env_held:.3f}"
        )

    for name, r in (("ZeroHOI/" + args.task, ours), ("Humanoid-v5", humanoid)):
        print(
            f"{name:22s} step {r['step_us']:8.1f} us   raw mj_step {r['raw_us']:8.1f} us   "
            f"overhead {r['overhead_us']:7.1f} us   {1e6 / r['step_us']:8.1f} steps/s"
        )
    print(
        f"RESULT steps_per_s={1e6 / ours['step_us']:.1f} overhead_us={ours['overhead_us']:.1f} "
        f"overhead_vs_humanoid={ours['overhead_us'] / humanoid['overhead_us']:.2f} "
        f"physics_ratio={ours['step_us'] / ours['raw_us']:.3f} humanoid_v5_steps_per_s={1e6 / humanoid['step_us']:.1f} "
        f"physics_us_per_step={physics['candidate_us']:.1f} physics_v0_us_per_step={physics['v0_us']:.1f} "
        f"physics_vs_v0={physics['ratio']:.3f} physics_hold_vs_v1={hold:.3f} stable={stable}/{total}{extra}"
    )


if __name__ == "__main__":
    main()
