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
``chois:PATH``     a CHOIS result (the results folder CHOIS writes, a folder of ``.npz`` or one);
                   options ``object_mesh``, ``mesh_dir``, ``ground_truth``, ``joint_regressor``,
                   ``index`` (which sequence of a folder, default 0)
``hoidiff:PATH``   a HOI-Diff ``results.npy``; options ``object_mesh``, ``mesh_dir``, ``fps``,
                   ``hoidiff_version``, ``index``
``generic:PATH``   a joints file (T, 24|22, 3) ``.npy``/``.npz`` with optional object poses;
                   options ``up`` (``z`` or ``y``), ``fps`` (default 30), ``object_mesh``
``module:function``  any Python callable ``obs -> action`` (residual mode unless ``action_mode``)
=================  ==========================================================================

Physics methods run one episode of ``ZeroHOI/Track-v5`` (a PPO policy: the version it was trained on) from ``reset(seed=seed)``; with
``init_noise`` > 0 the seed perturbs the initial state, otherwise every seed starts at the
reference's first frame exactly (the paper's start). Tracking metrics compare the motion with the
reference over the frames both have (a rollout that terminates early is compared on the frames it
survived; its ``outcome`` says how long that was).

Imported motions stay in the peer's frame unless ``align`` (``first-frame`` or ``procrustes``,
:mod:`zerohoi_env.formats.align`) moves them into the task's: unaligned, their tracking metrics
(:data:`TRACKING_METRICS`) are None and ``EvalResult.not_comparable`` says why. Their frame rate
is checked for plausibility (``EvalResult.warnings``). ``refine`` (``pd``, ``track`` or
``track:test``) turns the imported motion into a task of its own
(:func:`reference_builder.from_motion.task_from_motion`), runs pd-playback or the physics tracker
on it, and reports FS, IV and CP before and after (``EvalResult.refined``).
"""

from __future__ import annotations

import numbers
import time
import warnings
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

from zerohoi_env.motion import HOIMotion
from zerohoi_env.tasks import TaskBundle, load_task

METHODS: tuple[str, ...] = ("kinematic", "pd-playback", "track", "ppo", "zero-action", "random")
PREFIXED: tuple[str, ...] = ("ppo", "track", "chois", "hoidiff", "generic")
"""Method kinds that take an argument after a colon (``ppo:CHECKPOINT``, ``chois:PATH`` ...)."""
PHYSICS_KINDS = ("pd-playback", "track", "ppo", "zero-action", "random", "callable")
IMPORT_KINDS = ("chois", "hoidiff", "generic")
TRACKING_METRICS = ("MPJPE", "root_error", "object_pos_error", "object_rot_error")
"""Metrics that compare a motion with the task's reference frame by frame."""
REFINE_MODES = ("pd", "track", "track:test")
REFINE_METRICS = ("FS", "IV", "CP")
PEER_FPS = {"chois": 30.0, "hoidiff": 20.0}
"""The frame rate each peer writes (CHOIS: OMOMO's 30 fps; HOI-Diff: HumanML3D's 20 fps)."""
MAX_HUMAN_JOINT_SPEED_M_S = 8.0
"""Above this 95th-percentile speed of the fastest joint a motion is not human at its stated
frame rate (a fast arm swing reaches 5-7 m/s; a wrong fps scales every speed)."""


class ImportPlausibilityWarning(UserWarning):
    """An imported motion looks implausible (frame rate, speeds); the message says why."""


@dataclass
class EvalResult:
    motion: HOIMotion
    scores: dict
    outcome: dict
    seconds: float
    method: str
    task: str
    seed: int
    not_comparable: dict[str, str] = field(default_factory=dict)
    """Metric -> why it has no value (imported motions left in the peer's frame)."""
    warnings: list[str] = field(default_factory=list)
    refined: dict | None = None
    """With ``refine``: ``{"mode", "before", "after", "outcome", "scores"}``; before/after hold
    FS, IV and CP of the imported and the physically refined motion on the refined task's mesh."""
    refined_motion: HOIMotion | None = None

    def to_json(self) -> dict[str, Any]:
        """Everything but the motions, JSON-serialisable."""
        out = {
            "task": self.task,
            "method": self.method,
            "seed": self.seed,
            "seconds": round(self.seconds, 4),
            "outcome": self.outcome,
            "scores": self.scores,
            "frames": self.motion.num_frames,
        }
        if self.not_comparable:
            out["not_comparable"] = self.not_comparable
        if self.warnings:
            out["warnings"] = self.warnings
        if self.refined is not None:
            out["refined"] = self.refined
        return out


@dataclass(frozen=True)
class MethodSpec:
    """A parsed method string: its ``kind``, the argument after the colon (or None), and the
    physics refinement a ``+refine:MODE`` suffix asks for (imports only)."""

    kind: str
    arg: str | None = None
    refine: str | None = None


REFINE_SUFFIX = "+refine:"
"""``chois:DIR+refine:pd`` is the refined motion of ``chois:DIR`` as a method of its own, so that
``zerohoi benchmark --methods chois:DIR,chois:DIR+refine:pd`` stores both rows side by side."""


def parse_method(method: str) -> MethodSpec:
    """``"ppo:runs/x.zip"`` -> ``MethodSpec("ppo", "runs/x.zip")``; ``"pkg.mod:fn"`` -> ``("callable", ...)``;
    ``"chois:DIR+refine:pd"`` -> ``MethodSpec("chois", "DIR", refine="pd")``."""
    if not isinstance(method, str) or not method.strip():
        raise ValueError(f"method: expected a non-empty string, got {method!r}")
    method = method.strip()
    base, found, mode = method.rpartition(REFINE_SUFFIX)
    if found:
        spec = parse_method(base)
        if spec.kind not in IMPORT_KINDS or mode not in REFINE_MODES:
            raise ValueError(
                f"method: {method!r}: '{REFINE_SUFFIX}MODE' follows an imported method (chois:, hoidiff:, generic:) "
                f"with MODE one of {', '.join(REFINE_MODES)}"
            )
        return MethodSpec(spec.kind, spec.arg, refine=mode)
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
        object_mesh, mesh_dir, fps, index, up, ground_truth, hoidiff_version, joint_regressor:
            importer options (see the module docstring); ``object_mesh`` is a path or a
            ``trimesh.Trimesh``.
        align: ``none``, ``first-frame`` or ``procrustes``: how an imported motion is put in the
            task's frame (tracking metrics need one of the last two).
        refine: ``pd``, ``track`` or ``track:test``: refine an imported motion in physics.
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
    ground_truth: bool = False
    hoidiff_version: str | None = None
    joint_regressor: str | None = None
    align: str = "none"
    refine: str | None = None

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
        from zerohoi_env.formats.align import ALIGN_MODES

        if opts.align not in ALIGN_MODES:
            raise ValueError(f"align: expected one of {', '.join(ALIGN_MODES)}, got {opts.align!r}")
        if opts.refine not in (None,) + REFINE_MODES:
            raise ValueError(f"refine: expected one of {', '.join(REFINE_MODES)}, got {opts.refine!r}")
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
        motions = formats.load_chois(
            spec.arg,
            object_mesh=opts.object_mesh,
            mesh_dir=opts.mesh_dir,
            ground_truth=opts.ground_truth,
            joint_regressor=opts.joint_regressor,
        )
    else:
        motions = formats.load_hoidiff(
            spec.arg,
            object_mesh=opts.object_mesh,
            mesh_dir=opts.mesh_dir,
            fps=opts.fps or formats.HOIDIFF_FPS,
            hoidiff_version=opts.hoidiff_version,
        )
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
    if spec.refine is not None:
        if opts.refine not in (None, spec.refine):
            raise ValueError(f"refine: {opts.refine!r} contradicts the method's {REFINE_SUFFIX}{spec.refine}")
        opts.refine = spec.refine
    if spec.kind not in IMPORT_KINDS and (opts.align != "none" or opts.refine is not None):
        raise ValueError(f"align, refine: only imported motions (chois:, hoidiff:, generic:) are aligned or refined, not {method!r}")
    bundle = task if isinstance(task, TaskBundle) else load_task(task)
    start = time.perf_counter()
    if spec.kind == "kinematic":
        if opts.video:
            raise ValueError("video: only physics methods record videos")
        motion, outcome, object_mesh = _kinematic(bundle), {}, bundle.object_mesh
    elif spec.kind in IMPORT_KINDS:
        # The object metrics read the mesh the importer recorded in the motion (None: n/a).
        motion, outcome, object_mesh = _imported_motion(spec, opts), {}, None
        if opts.align != "none":
            from zerohoi_env.formats.align import align_motion

            motion = align_motion(motion, bundle.reference, opts.align)
    elif spec.kind == "track":
        motion, outcome = _tracked(bundle, spec.arg or "cpu", seed, opts)
        object_mesh = bundle.object_mesh
    else:
        from baselines.rollout import make_policy, run_episode

        policy, action_mode, version = make_policy(spec, bundle.name, seed=seed, deterministic=opts.deterministic)
        episode = run_episode(
            bundle,
            policy,
            seed=seed,
            action_mode=opts.action_mode or action_mode,
            init_noise=opts.init_noise,
            video=opts.video,
            version=version,
        )
        motion, outcome, object_mesh = episode.motion, episode.outcome, bundle.object_mesh
    meta = dict(motion.meta)
    meta.update(method=method, task=bundle.name, seed=seed)
    motion = motion.replace(meta=meta)
    scores = score_motion(motion, object_mesh, bundle.reference)
    result = EvalResult(motion=motion, scores=scores, outcome=outcome, seconds=0.0, method=method, task=bundle.name, seed=seed)
    if spec.kind in IMPORT_KINDS:
        _imported_checks(result, spec, opts)
        if opts.refine is not None:
            refine_task = _refine(result, opts.refine, seed)
            if spec.refine is not None:
                _as_refined(result, refine_task, bundle, opts)
    result.seconds = time.perf_counter() - start
    return result


def _as_refined(result: EvalResult, refine_task: TaskBundle, bundle: TaskBundle, opts: EvalOptions) -> None:
    """Make the refined motion the result (the ``+refine:MODE`` methods), scored like every motion
    of this method: against the task's reference, tracking metrics only when aligned."""
    refined = result.refined_motion.replace(meta={**result.refined_motion.meta, "method": result.method})
    result.motion = refined
    result.outcome = result.refined["outcome"]
    result.scores = score_motion(refined, refine_task.object_mesh, bundle.reference)
    if opts.align == "none":
        for name in TRACKING_METRICS:
            result.scores[name] = {**result.scores[name], "value": None}


def not_comparable_reason(motion: HOIMotion) -> str:
    frame = "its window's canonical first pose" if str(motion.meta.get("method", "")).startswith("chois") else "the peer's own frame"
    return (
        f"not comparable: the imported motion is in {frame}, not the task's; "
        "pass align='first-frame' or 'procrustes' (--align) to put it in the task's frame"
    )


def plausibility_warnings(motion: HOIMotion, kind: str, given_fps: float | None) -> list[str]:
    """Why an imported motion's frame rate looks wrong: an fps other than the one the peer writes,
    or joint speeds no human reaches at that rate."""
    import numpy as np

    out = []
    source_fps = float(motion.meta.get("source_fps", motion.fps))
    peer = PEER_FPS.get(kind)
    if given_fps is not None and peer is not None and abs(given_fps - peer) > 1e-6:
        out.append(f"fps: {kind} writes {peer:g} fps, but {given_fps:g} was given; every speed and FS scale with it")
    speed = np.linalg.norm(np.diff(motion.joints, axis=0), axis=-1).max(axis=1) * motion.fps
    fast = float(np.percentile(speed, 95))
    if fast > MAX_HUMAN_JOINT_SPEED_M_S:
        out.append(
            f"fps: at {source_fps:g} fps the fastest joint moves at {fast:.1f} m/s (95th percentile), faster than a human "
            f"({MAX_HUMAN_JOINT_SPEED_M_S:g} m/s); is the frame rate right?"
        )
    return out


def _imported_checks(result: EvalResult, spec: MethodSpec, opts: EvalOptions) -> None:
    result.warnings = plausibility_warnings(result.motion, spec.kind, opts.fps)
    for text in result.warnings:
        warnings.warn(text, ImportPlausibilityWarning, stacklevel=3)
    if opts.align == "none":
        reason = not_comparable_reason(result.motion)
        for name in TRACKING_METRICS:
            result.scores[name] = {**result.scores[name], "value": None}
            result.not_comparable[name] = reason


def _refine(result: EvalResult, mode: str, seed: int) -> TaskBundle:
    """Track the imported motion in physics (its own task) and report FS, IV, CP before and after;
    returns that task."""
    from reference_builder.from_motion import task_from_motion

    motion = result.motion
    if not motion.has_object:
        raise ValueError("refine: the imported motion has no object pose (give its meshes: mesh_dir / object_mesh)")
    bundle = task_from_motion(motion, name=f"{result.task}__refine")
    if mode == "pd":
        from baselines.rollout import run_episode

        episode = run_episode(bundle, lambda obs: None, seed=seed, action_mode="residual")
        refined, outcome = episode.motion, episode.outcome
    else:
        refined, outcome = _tracked(bundle, "test" if mode == "track:test" else "cpu", seed, EvalOptions())
    before = score_motion(motion.replace(object_mesh=None), bundle.object_mesh, None)
    after = score_motion(refined, bundle.object_mesh, bundle.reference)
    result.refined = {
        "mode": mode,
        "before": {name: before[name]["value"] for name in REFINE_METRICS},
        "after": {name: after[name]["value"] for name in REFINE_METRICS},
        "outcome": outcome,
        "scores": after,
    }
    result.refined_motion = refined
    return bundle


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


__all__ = [
    "EvalOptions",
    "EvalResult",
    "IMPORT_KINDS",
    "METHODS",
    "MethodSpec",
    "REFINE_MODES",
    "TRACKING_METRICS",
    "evaluate",
    "parse_method",
    "plausibility_warnings",
    "score_motion",
]
