"""Physics rollouts: a policy ``obs -> action`` in the tracking env, as an ``HOIMotion`` and an outcome.

The built-in policies:

- ``pd-playback``: residual mode, zero action, so the PD targets are the reference pose itself.
- ``zero-action``: absolute mode, zero action, so the PD targets are the action offset (the rest
  pose) whatever the reference does: a floor that shows what tracking adds.
- ``random``: residual mode, uniform random actions in [-1, 1] from a generator seeded with the
  episode's seed: a floor that shows what noise on the targets costs.
- ``ppo`` / ``ppo:CHECKPOINT``: a trained policy (:mod:`baselines.ppo`).
- ``module:function``: any importable callable ``obs -> action`` (residual mode).

The outcome of an episode (the paper's physics-stage questions):

- ``success``: the episode ran to the reference's end without early termination (nor a simulator
  instability) and the object ends within ``SUCCESS_OBJECT_ERR_M`` (10 cm) of its reference.
- ``episode_len``: policy steps before termination or truncation.
- ``label_agreement``: over the labelled parts (``contact`` and ``separate``) and the simulated
  frames, the share of part-frames whose object contact matches the label: a ``contact`` part
  should touch the object, a ``separate`` part should not. "Touches" is the contact reward's own
  rule, :func:`zerohoi_env.rewards.part_touches` (the summed object force on the part's bodies
  reaches the reward's threshold), so the outcome and the reward agree. None when the task has no
  labels.
"""

from __future__ import annotations

import importlib
import os
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from zerohoi_env.envs.registration import VERSION, make_env
from zerohoi_env.motion import HOIMotion
from zerohoi_env.rewards import ContactLabels, RewardWeights, labelled_part_forces, part_touches
from zerohoi_env.tasks import TaskBundle

Policy = Callable[[np.ndarray], np.ndarray]

SUCCESS_OBJECT_ERR_M = 0.10


@dataclass
class Episode:
    motion: HOIMotion
    outcome: dict
    rewards: list[float] = field(default_factory=list)


def label_agreement(
    contact_forces: np.ndarray | None, contact: list[str], separate: list[str], weights: RewardWeights = RewardWeights()
) -> float | None:
    """Share of labelled part-frames whose simulated object contact matches the labels (see the
    module docstring); None without labels or without contact forces (T, 24, 3) N."""
    if contact_forces is None or not (contact or separate):
        return None
    labels = ContactLabels.from_lists(contact, separate)
    touching = part_touches(labelled_part_forces(contact_forces, labels), weights)
    return float(np.mean(touching == (labels.separate < 0.5)))


def _action_space_sampler(env, seed: int) -> Policy:
    rng = np.random.default_rng(seed)
    low, high = env.action_space.low, env.action_space.high
    return lambda obs: rng.uniform(low, high).astype(env.action_space.dtype)


def load_callable(spec: str) -> Policy:
    """The callable named ``module:function``, with a clear error when it cannot be imported.

    Modules are also looked up in the current folder, as ``python -m`` would: a console script
    such as ``zerohoi`` does not put it on ``sys.path``, and ``mypkg.policy:act`` next to you
    should work without ``PYTHONPATH=.``.
    """
    module_name, _, attr = spec.partition(":")
    cwd = os.getcwd()
    if cwd not in sys.path and "" not in sys.path:
        sys.path.append(cwd)
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise ValueError(f"method: cannot import module {module_name!r} ({exc})") from None
    fn = getattr(module, attr, None)
    if not callable(fn):
        raise ValueError(f"method: {module_name!r} has no callable {attr!r}")
    return fn


def make_policy(spec, task_name: str, seed: int = 0, deterministic: bool = True) -> tuple[Policy | str, str, int]:
    """``(policy, action_mode, env_version)`` for a parsed method (:class:`baselines.evaluate.MethodSpec`)
    on the named task: a PPO policy runs on the env version it was trained on, the rest on the latest.

    ``random`` returns the marker ``"random"``: its sampler needs the env's action space and is
    built in :func:`run_episode`.
    """
    if spec.kind == "pd-playback":
        return (lambda obs: None), "residual", VERSION
    if spec.kind == "zero-action":
        return (lambda obs: None), "absolute", VERSION
    if spec.kind == "random":
        return "random", "residual", VERSION
    if spec.kind == "callable":
        return load_callable(spec.arg), "residual", VERSION
    if spec.kind == "ppo":
        from baselines import ppo

        loaded = ppo.load_policy(spec.arg if spec.arg else ppo.shipped_policy_path(task_name), deterministic=deterministic)
        return loaded.act, loaded.action_mode, loaded.env_version
    raise ValueError(f"method: {spec.kind!r} is not a physics method")


def check_video_path(path: str | Path) -> Path:
    """``path`` once a file can be created there (checked before a rollout, not after it), else a
    ValueError that names the path and the reason: a codec is blamed only when it is the codec."""
    path = Path(path)
    tmp = path.with_name(f".{path.stem}.tmp{path.suffix}")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp.touch()
        tmp.unlink()
    except OSError as exc:
        raise ValueError(f"video: cannot write {path} ({exc.strerror or exc})") from None
    return path


def _write_video(frames: list[np.ndarray], path: str | Path, fps: float) -> None:
    import cv2

    path = check_video_path(path)
    height, width = frames[0].shape[:2]
    tmp = path.with_name(f".{path.stem}.tmp{path.suffix}")
    writer = cv2.VideoWriter(str(tmp), cv2.VideoWriter_fourcc(*"mp4v"), fps, (width, height))
    if not writer.isOpened():
        raise ValueError(f"video: OpenCV cannot write {path} (mp4v codec unavailable)")
    for frame in frames:
        writer.write(cv2.cvtColor(np.asarray(frame, dtype=np.uint8), cv2.COLOR_RGB2BGR))
    writer.release()
    tmp.replace(path)


def run_episode(
    bundle: TaskBundle,
    policy: Policy | str,
    seed: int = 0,
    action_mode: str = "residual",
    init_noise: float = 0.0,
    video: str | None = None,
    version: int = VERSION,
) -> Episode:
    """One episode of the loaded task from ``reset(seed=seed)`` to termination or the reference's
    end, on env version ``version``."""
    if video:
        check_video_path(video)
    env = make_env(bundle, action_mode=action_mode, init_noise=init_noise, render_mode="rgb_array" if video else None, version=version)
    try:
        if policy == "random":
            policy = _action_space_sampler(env, seed)
        zero = np.zeros(env.action_space.shape, dtype=env.action_space.dtype)
        obs, info = env.reset(seed=seed)
        frames = [env.render()] if video else []
        rewards: list[float] = []
        terminated = truncated = False
        unstable = False
        while not (terminated or truncated):
            action = policy(obs)
            action = zero if action is None else np.asarray(action, dtype=env.action_space.dtype).reshape(env.action_space.shape)
            obs, reward, terminated, truncated, info = env.step(action)
            rewards.append(float(reward))
            unstable = unstable or bool(info.get("sim_unstable", False))
            if video:
                frames.append(env.render())
        motion = env.unwrapped.rollout_motion()
        if video:
            _write_video(frames, video, float(env.metadata.get("render_fps", bundle.reference.fps)))
    finally:
        env.close()
    object_err = float(info.get("object_pos_err_m", np.nan))
    survived = bool(truncated and not terminated and not unstable)
    outcome = {
        "success": bool(survived and np.isfinite(object_err) and object_err < SUCCESS_OBJECT_ERR_M),
        "episode_len": len(rewards),
        "label_agreement": label_agreement(motion.contact_forces, bundle.contact, bundle.separate),
        "terminated_early": bool(terminated),
        "termination": info.get("termination"),
        "sim_unstable": unstable,
        "final_object_pos_err_m": object_err if np.isfinite(object_err) else None,
        "return": float(np.sum(rewards)),
        "reference_len": bundle.reference.num_frames - 1,
    }
    return Episode(motion=motion, outcome=outcome, rewards=rewards)
