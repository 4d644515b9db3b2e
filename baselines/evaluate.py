"""Run one method on one task with one seed: ``evaluate(task, method, seed, **options) -> EvalResult``.

Method strings (``METHODS`` lists the built-in names):

=================  ==========================================================================
``kinematic``      the task's reference itself (no physics; ``outcome`` is ``{}``)
``pd-playback``    the simulated humanoid with the reference pose as PD target: residual mode,
                   zero action, no learning
``track``          the training-free physics tracker (:mod:`baselines.track`, sampling MPC);
                   ``track:test`` runs its small preset (``TrackerConfig.test()``)
``ppo``            the shipped PPO policy of the task (``baselines/policies/<Task>.pt``)
``zero-action``    absolute mode, zero action: PD targets at the action offset (the rest pose),
                   ignoring the reference, a sanity floor
``random``         residual mode, seeded uniform random actions in [-1, 1], a sanity floor
``ppo:CHECKPOINT`` a stable-baselines3 PPO checkpoint (``.zip``) or policy-only weights (``.pt``)
``chois:PATH``     a CHOIS result (one ``.npz`` or a folder); options ``object_mesh``, ``mesh_dir``,
                   ``index`` (which sequence of a folder, default 0)
``hoidiff:PATH``   a HOI-Diff ``results.npy``; options ``object_mesh``, ``mesh_dir``, ``fps``,
                   ``index``
``generic:PATH``   a joints file (T, 24|22, 3) ``.npy``/``.npz`` with optional object poses;
                   options ``up`` (``z`` or ``y``), ``fps`` (default 30), ``object_mesh``
``module:function``  any Python callable ``obs -> action`` (residual mode unless ``action_mode``)
=================  ==========================================================================

Physics methods run one episode of ``ZeroHOI/Track-v0`` from ``reset(seed=seed)``; with
``init_noise`` > 0 the seed perturbs the initial state, otherwise every seed starts at the
reference's first frame exactly (the paper's start). Tracking metrics compare the motion with the
reference over the frames both have (a rollout that terminates early is compared on the frames it
survived; its ``outcome`` says how long that was).
"""

from __future__ import annotations

import numbers
import time
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

from zerohoi_env.motion import HOIMotion
from zerohoi_env.tasks import TaskBundle, load_task

METHODS: tuple[str, ...] = ("kinematic", "pd-playback", "track", "ppo", "zero-action", "random")
PREFIXED: tuple[str, ...] = ("ppo", "track", "chois", "hoidiff", "generic")
"""Method kinds that take an argument after a colon (``ppo:CHECKPOINT``, ``chois:PATH`` ...)."""
PHYSICS_KINDS = ("pd-playback", "track", "ppo", "zero-action", "random", "callable")


@dataclass
class EvalResult:
    motion: HOIMotion
    scores: dict
    outcome: dict
    seconds: float
    method: str
    task: str
    seed: int

    def to_json(self) -> dict[str, Any]:
        """Everything but the motion, JSON-serialisable."""
        return {
            "task": self.task,
            "method": self.method,
            "seed": self.seed,
            "seconds": round(self.seconds, 4),
            "outcome": self.outcome,
            "scores": self.scores,
            "frames": self.motion.num_frames,
        }


@dataclass(frozen=True)
class MethodSpec:
    """A parsed method string: its ``kind`` and the argument after the colon (or None)."""

    kind: str
    arg: str | None = None


def parse_method(method: str) -> MethodSpec:
    """``"ppo:runs/x.zip"`` -> ``MethodSpec("ppo", "runs/x.zip")``; ``"pkg.mod:fn"`` -> ``("callable", ...)``."""
    if not isinstance(method, str) or not method.strip():
        raise ValueError(f"method: expected a non-empty string, got {method!r}")
    method = method.strip()
    if method in METHODS:
        return MethodSpec(method)
    head, sep, tail = method.partition(":")
    if sep and head in PREFIXED:
        if not tail:
            raise ValueError(f"method: {method!r} needs a path after '{head}:'")
        return MethodSpec(head, tail)
    if sep and head and tail and all(part.isidentifier() for part in head.split(".")) and tail.isidentifier():
        return MethodSpec("callable", method)
    raise ValueError(
        f"method: unknown method {method!r}; expected one of {', '.join(METHODS)}, "
        "ppo:CHECKPOINT, chois:PATH, hoidiff:PATH, generic:PATH or module:function"
    )


@dataclass
class EvalOptions:
    """Options of :func:`evaluate` (each can also be given on the ``zerohoi eval`` command line).

    Attributes:
        init_noise: std of the seeded Gaussian perturbation of the initial joint angles (rad) and
            velocities that ``reset(seed)`` applies; 0 is the paper's exact start.
        action_mode: override of the method's action mode (``"residual"`` or ``"absolute"``).
        deterministic: PPO policies act with their mean action (True) or sample.
        video: path of an ``.mp4`` of the rollout with the reference ghost (physics methods only).
        object_mesh, mesh_dir, fps, index, up: importer options (see the module docstring).
    """

    init_noise: float = 0.0
    action_mode: str | None = None
    deterministic: bool = True
    video: str | None = None
    object_mesh: str | None = None
    mesh_dir: str | None = None
    fps: float | None = None
    index: int = 0
    up: str | None = None

    @classmethod
    def from_kwargs(cls, options: dict[str, Any]) -> EvalOptions:
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(options) - known)
        if unknown:
            raise ValueError(f"options: unknown {unknown}; known options are {sorted(known)}")
        opts = cls(**{k: v for k, v in options.items() if v is not None})
        if not opts.init_noise >= 0.0:
            raise ValueError(f"init_noise: expected a number >= 0, got {opts.init_noise!r}")
        if opts.action_mode not in (None, "residual", "absolute"):
            raise ValueError(f"action_mode: expected 'residual' or 'absolute', got {opts.action_mode!r}")
        if opts.index < 0:
            raise ValueError(f"index: expected a sequence index >= 0, got {opts.index}")
        return opts


def score_motion(motion: HOIMotion, object_mesh, reference: HOIMotion | None) -> dict:
    """``metrics.score`` of ``motion``; tracking errors use the frames it shares with ``reference``."""
    import metrics

    return metrics.score(motion, object_mesh=object_mesh, reference=reference)


def _imported_motion(spec: MethodSpec, opts: EvalOptions) -> HOIMotion:
    from zerohoi_env import formats

    if spec.kind == "generic":
        return formats.load_generic(spec.arg, fps=opts.fps or 30.0, up=opts.up or "z", object_mesh=opts.object_mesh)
    if spec.kind == "chois":
        motions = formats.load_chois(spec.arg, object_mesh=opts.object_mesh, mesh_dir=opts.mesh_dir)
    else:
        motions = formats.load_hoidiff(spec.arg, object_mesh=opts.object_mesh, mesh_dir=opts.mesh_dir, fps=opts.fps or formats.HOIDIFF_FPS)
    if opts.index >= len(motions):
        raise ValueError(f"index: {spec.arg} holds {len(motions)} sequences, index {opts.index} is out of range")
    return motions[opts.index]


def evaluate(task: str | Path | TaskBundle, method: str, seed: int = 0, **options: Any) -> EvalResult:
    """Run ``method`` on ``task`` (a registered name, a bundle folder or a loaded bundle, which is
    then used as it is) and score the motion.

    Returns an :class:`EvalResult`; ``outcome`` holds ``success``, ``episode_len`` and
    ``label_agreement`` for physics methods and is ``{}`` for kinematic ones (the reference and
    imported motions).
    """
    spec = parse_method(method)
    opts = EvalOptions.from_kwargs(options)
    if not isinstance(seed, numbers.Integral) or isinstance(seed, bool) or seed < 0:
        raise ValueError(f"seed: expected an integer >= 0, got {seed!r}")
    seed = int(seed)
    bundle = task if isinstance(task, TaskBundle) else load_task(task)
    start = time.perf_counter()
    if spec.kind == "kinematic":
        if opts.video:
            raise ValueError("video: only physics methods record videos")
        motion, outcome, object_mesh = _kinematic(bundle), {}, bundle.object_mesh
    elif spec.kind in ("chois", "hoidiff", "generic"):
        # The object metrics read the mesh the importer recorded in the motion (None: n/a).
        motion, outcome, object_mesh = _imported_motion(spec, opts), {}, None
    elif spec.kind == "track":
        motion, outcome = _tracked(bundle, spec.arg or "cpu", seed, opts)
        object_mesh = bundle.object_mesh
    else:
        from baselines.rollout import make_policy, run_episode

        policy, action_mode = make_policy(spec, bundle.name, seed=seed, deterministic=opts.deterministic)
        episode = run_episode(
            bundle,
            policy,
            seed=seed,
            action_mode=opts.action_mode or action_mode,
            init_noise=opts.init_noise,
            video=opts.video,
        )
        motion, outcome, object_mesh = episode.motion, episode.outcome, bundle.object_mesh
    meta = dict(motion.meta)
    meta.update(method=method, task=bundle.name, seed=seed)
    motion = motion.replace(meta=meta)
    scores = score_motion(motion, object_mesh, bundle.reference)
    return EvalResult(
        motion=motion,
        scores=scores,
        outcome=outcome,
        seconds=time.perf_counter() - start,
        method=method,
        task=bundle.name,
        seed=seed,
    )


def _tracked(bundle: TaskBundle, preset: str, seed: int, opts: EvalOptions) -> tuple[HOIMotion, dict]:
    """The ``track`` method's motion and an outcome with the keys of the env rollouts'."""
    from baselines.rollout import label_agreement
    from baselines.track import TrackerConfig, track

    presets = {"cpu": TrackerConfig.cpu, "test": TrackerConfig.test}
    if preset not in presets:
        raise ValueError(f"method: track:{preset}: unknown preset; choose track (cpu) or track:test")
    if opts.video:
        raise ValueError("video: the track method records no video")
    result = track(bundle, presets[preset](), seed, init_noise=opts.init_noise, progress=False)
    o = result.outcome
    termination = "unstable" if o["unstable"] else "fall" if o["fell"] else ""
    return result.motion, {
        "success": o["success"],
        "episode_len": o["frames"] - 1,
        "label_agreement": label_agreement(result.motion.contact_forces, bundle.contact, bundle.separate),
        "terminated_early": bool(termination),
        "termination": termination,
        "sim_unstable": o["unstable"],
        "final_object_pos_err_m": o["object_err_final_m"],
        "reference_len": bundle.reference.num_frames - 1,
    }


def _kinematic(bundle: TaskBundle) -> HOIMotion:
    from baselines.kinematic import kinematic_motion

    return kinematic_motion(bundle)


def default_motion_path(out_dir: str | Path, result: EvalResult) -> Path:
    """Where ``zerohoi eval`` saves a result's motion: ``<out>/<task>__<method>__seed<S>.npz``."""
    safe = "".join(c if c.isalnum() or c in "-_." else "_" for c in result.method)
    return Path(out_dir) / f"{result.task}__{safe}__seed{result.seed}.npz"


__all__ = ["EvalOptions", "EvalResult", "METHODS", "MethodSpec", "evaluate", "parse_method", "score_motion"]
