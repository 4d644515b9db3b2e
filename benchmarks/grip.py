"""Grip without balance: does PD playback keep the object in the hands when balance plays no part?

The humanoid's root is held on the reference path (:func:`zerohoi_env.sim.playback.root_held_playback`)
and the 69 body hinges play the reference back through their PD controllers, with the feedforward
of :mod:`zerohoi_env.sim.feedforward` (velocity lead, inverse dynamics, grip forces;
``--no-lead``, ``--no-inverse-dynamics``, ``--no-grip`` turn each off), so only the grip decides
whether the object stays. The inverse dynamics covers the trunk as well as the arms
(``feedforward.UPPER_BODY_GROUPS``; ``--arms-only`` for the env's default): with the root held the
trunk's torques no longer depend on a ground reaction. Two bodies in the same
run, on every paper task of the built-in suite (BoxHold, the smoke task, is left out):

- ``rigid``: the v0 body, rigid hand blocks (``SimConfig()``);
- ``fingers``: the articulated hands (``SimConfig.v1()``, or ``SimConfig.v2()`` to ``.v4()`` and that
  env version's grip rule with ``--sim v2`` to ``v5``; v5 is v4's physics with its squeeze).
  A bundle built with finger closure (``grip.npz``, the reference's ``hand_rot``) is played with them: the fingers start in the
  reference's finger pose and track the bundle's grip targets. For an older bundle without them, for
  each hand the task says is in contact, its fingers are closed onto the object
  (:func:`reference_builder.finger_grasp.close_hand`) at the middle frame of the hand's contact
  frames (:func:`zerohoi_env.sim.grip.grip_frames`: palm face centre within 4 cm of the object's surface); on those frames the
  finger PD targets are the squeezed pose (pressed ``SQUEEZE_DEPTH_M`` into the surface, in the
  wrist's frame), elsewhere the relaxed hand (``--recompute`` forces this path).

A task is held when the object stays within 5 cm of its reference for the whole clip. Target of
the hands issue: all 11 paper tasks held with fingers.

    python benchmarks/grip.py [--tasks A,B or folders] [--sim v1|v2|v3|v4|v5] [--squeeze-m 0.006] [--recompute] [--no-lead] [--no-inverse-dynamics] [--arms-only] [--no-grip]
        [--freeze] [--impratio X] [--solver-iterations N] [--line-facing]

Diagnoses: ``--freeze`` holds every task at its first frame for the clip's length (the reference,
the drive and the finger targets), so what moves the object is creep, not the motion's loads;
``--impratio`` and ``--solver-iterations`` override the fingered body's ``SimConfig`` fields of
those names (``benchmarks/README.md``: the v2 solver's 20-iteration cap lets a held flag creep).

Ends with ``RESULT tasks=.. held=.. max_err_cm=.. rigid_held=..``.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import time

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402

from reference_builder.finger_grasp import close_hand  # noqa: E402
from zerohoi_env import hands  # noqa: E402
from zerohoi_env import rotations as rot  # noqa: E402
from zerohoi_env.envs.track import version_defaults  # noqa: E402
from zerohoi_env.sim.feedforward import ARM_GROUPS, UPPER_BODY_GROUPS, FeedforwardConfig  # noqa: E402
from zerohoi_env.sim.grip import grip_frames, palm_face_centres  # noqa: E402
from zerohoi_env.sim.hands import hand_rot_to_finger_hinges  # noqa: E402
from zerohoi_env.sim.model import SimConfig  # noqa: E402
from zerohoi_env.sim.playback import bundle_fingers, held_frames, root_held_playback  # noqa: E402
from zerohoi_env.tasks import TaskBundle, list_tasks  # noqa: E402

SQUEEZE_DEPTH_M = 0.006
SMOKE_TASK = "BoxHold"


def bundle_grip_targets(bundle: TaskBundle) -> tuple[np.ndarray, np.ndarray, dict] | None:
    """The bundle's own finger start angles and PD targets (T, 42), or None when it has no grip."""
    own = bundle_fingers(bundle)
    if own is None:
        return None
    start, target = own
    hands_prov = bundle.provenance.get("fingers", {}).get("hands", {})
    report = {k: f"bundle grip, {v.get('closures', 0)} closures, touching {v.get('fingers_touching', [])}" for k, v in hands_prov.items()}
    return start, target, report


def grip_targets(bundle: TaskBundle, squeeze_m: float) -> tuple[np.ndarray, np.ndarray, dict]:
    """Finger start angles (T, 42) and PD targets (T, 42) for the task, and what was done per hand."""
    ref = bundle.reference
    num = ref.num_frames
    relaxed = hand_rot_to_finger_hinges(hands.relaxed_hand_rot(num))
    start, target = relaxed.copy(), relaxed.copy()
    wrists = list(hands.WRIST_BODIES)
    wrist_pos, wrist_rot = ref.joints[:, wrists], ref.global_rot[:, wrists]
    in_contact = (bundle.hand_contact["left"], bundle.hand_contact["right"])
    holding = grip_frames(palm_face_centres(wrist_pos, wrist_rot), ref.object_vertices(bundle.object_mesh.vertices), in_contact)
    report = {}
    for s, side in enumerate(hands.SIDES):
        if not in_contact[s]:
            continue
        frames = np.flatnonzero(holding[:, s])
        if frames.size == 0:
            report[side] = "no contact frame"
            continue
        mid = int(frames[len(frames) // 2])
        mesh = bundle.object_mesh.copy()
        mesh.apply_transform(_pose(ref.object_pos[mid], ref.object_rot[mid]))
        grasp = close_hand(mesh, wrist_pos[mid, s], wrist_rot[mid, s], side, squeeze_depth_m=squeeze_m)
        own = slice(s * hands.DOFS_PER_HAND, (s + 1) * hands.DOFS_PER_HAND)
        start[np.ix_(frames, np.arange(own.start, own.stop))] = grasp.angles[own]
        target[np.ix_(frames, np.arange(own.start, own.stop))] = grasp.squeeze_angles[own]
        report[side] = f"{int(grasp.in_contact.sum())}/5 fingers on, frames {frames[0]}-{frames[-1]}"
    return start, target, report


def frozen(bundle: TaskBundle) -> TaskBundle:
    """``bundle`` with every frame of its reference, drive and finger targets equal to the first."""

    def still(motion):
        if motion is None:
            return None
        fields = ("root_pos", "local_rot", "object_pos", "object_rot", "hand_rot")
        return motion.replace(
            **{k: np.repeat(getattr(motion, k)[:1], motion.num_frames, axis=0) for k in fields if getattr(motion, k) is not None}
        )

    grip = None if bundle.grip is None else np.repeat(bundle.grip[:1], len(bundle.grip), axis=0)
    return dataclasses.replace(bundle, reference=still(bundle.reference), drive=still(bundle.drive), grip=grip)


def _pose(pos: np.ndarray, quat: np.ndarray) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3] = rot.to_matrix(quat)
    m[:3, 3] = pos
    return m


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--tasks", default="", help="comma-separated task names (default: the paper tasks of the suite)")
    p.add_argument("--squeeze-m", type=float, default=SQUEEZE_DEPTH_M)
    p.add_argument("--no-lead", action="store_true", help="no kd/kp velocity lead in the PD targets (zerohoi_env.sim.feedforward)")
    p.add_argument("--no-inverse-dynamics", action="store_true", help="no inverse-dynamics feedforward")
    p.add_argument("--arms-only", action="store_true", help="inverse dynamics of the arms alone (the env's default), not of the trunk too")
    p.add_argument("--no-grip", action="store_true", help="no grip forces (zerohoi_env.sim.grip)")
    p.add_argument(
        "--line-facing", action="store_true", help="GripConfig.line_facing: the squeeze by each palm's normal along the line between them"
    )
    p.add_argument(
        "--sim",
        choices=("v1", "v2", "v3", "v4", "v5"),
        default="v1",
        help="the fingered body's physics and grip rule: env version v1 to v5's",
    )
    p.add_argument("--recompute", action="store_true", help="close the hands here even when the bundle has a grip")
    p.add_argument("--freeze", action="store_true", help="hold every task at its first frame (creep, not the motion's loads)")
    p.add_argument("--impratio", type=float, default=None, help="the fingered body's SimConfig.impratio (default: the --sim preset's)")
    p.add_argument("--solver-iterations", type=int, default=None, help="the fingered body's SimConfig.solver_iterations")
    args = p.parse_args()
    names = args.tasks.split(",") if args.tasks else [n for n in sorted(list_tasks()) if n != SMOKE_TASK]
    print(f"{'task':<16} {'body':<8} {'held':>9} {'max_err_cm':>10} {'slip_held':>9} {'max_slip_cm':>11} {'s':>6}  grasp")
    groups = ARM_GROUPS if args.arms_only else UPPER_BODY_GROUPS
    sim_defaults, ff_defaults = version_defaults(int(args.sim[1:]))
    grip = dataclasses.replace(ff_defaults.grip, enabled=not args.no_grip, line_facing=args.line_facing or ff_defaults.grip.line_facing)
    ff = FeedforwardConfig(not args.no_lead, not args.no_inverse_dynamics, grip, groups)
    overrides = {k: v for k, v in (("impratio", args.impratio), ("solver_iterations", args.solver_iterations)) if v is not None}
    fingered_cfg = dataclasses.replace(sim_defaults, **overrides)
    rows = []
    for name in names:
        bundle = TaskBundle.load(name)
        if args.freeze:
            bundle = frozen(bundle)
        num = bundle.reference.num_frames
        t0 = time.perf_counter()
        rigid_slip, finger_slip = np.zeros(num), np.zeros(num)
        rigid = root_held_playback(bundle, SimConfig(), slip=rigid_slip, ff=ff)
        t1 = time.perf_counter()
        own = None if args.recompute else bundle_grip_targets(bundle)
        start, target, report = own if own is not None else grip_targets(bundle, args.squeeze_m)
        fingered = root_held_playback(bundle, fingered_cfg, start, target, slip=finger_slip, ff=ff)
        t2 = time.perf_counter()
        for body, err, sl, secs, note in (
            ("rigid", rigid, rigid_slip, t1 - t0, ""),
            ("fingers", fingered, finger_slip, t2 - t1, str(report)),
        ):
            held = held_frames(err)
            slip_cm = np.nanmax(sl) * 100 if np.isfinite(sl).any() else float("nan")
            print(
                f"{bundle.name:<16} {body:<8} {held:>4}/{num:<4} {np.nanmax(err) * 100:>10.1f} {held_frames(sl):>4}/{num:<4} {slip_cm:>11.1f} "
                f"{secs:>6.1f}  {note}",
                flush=True,
            )
        rows.append((held_frames(rigid) == num, held_frames(fingered) == num, float(np.nanmax(fingered))))
    held = sum(r[1] for r in rows)
    print(
        f"RESULT tasks={len(rows)} held={held} max_err_cm={100 * max(r[2] for r in rows):.1f} "
        f"rigid_held={sum(r[0] for r in rows)} squeeze_m={args.squeeze_m:g} sim={args.sim}"
        + "".join(f" {k}={v:g}" for k, v in overrides.items())
        + (" frozen=1" if args.freeze else "")
        + (" line_facing=1" if args.line_facing else "")
    )


if __name__ == "__main__":
    main()
