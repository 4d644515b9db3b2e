"""Static torque of a one-hand grasp: how far the held object turns under a known torque.

The humanoid's root is held at the task's first frame, every PD target stays at that frame's
(the body's with the feedforward of ``benchmarks/grip.py``, the fingers' at the bundle's grip), and
a torque ramped in over ``RAMP_S`` is applied to the object: a fraction (``FRACTIONS``) of its
weight moment ``m g L`` (its mass times gravity times its largest extent: 3.3 N m for the umbrella,
0.05 for the microphone). The angle read ``HOLD_S`` later,
against the pose the object settles in without the torque:

- ``palm``, ``finger``: about the holding wrist's palm normal and finger axis (the object's weight
  cancelled by an applied force, so the torque alone loads the grasp); the tilt of the object's
  long axis (its local z, a pole's axis) in the wrist's frame;
- ``pole``: about the object's own z axis, its weight on; its twist about that axis in the
  wrist's frame (a pole turning in the fist: the flag's cloth swinging round).

A torque counts as held when the angle stays under ``HELD_DEG``. Tasks whose one holding hand
grips a handle (a power grasp, :func:`reference_builder.grasp.power_sides`; by default every such
built-in task; folders too). Measured on stop 21's builds in
``benchmarks/README.md`` (the grip section's torque table).

    python benchmarks/grip_torque.py [--tasks A,B or folders] [--sim v1|v2] [--solver-iterations N] [--impratio X]

Ends with ``RESULT tasks=.. palm=.. finger=.. pole=..``: of the tasks, the least of the largest
fractions each holds.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
from dataclasses import dataclass

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402
from grip import bundle_grip_targets  # noqa: E402

from reference_builder.grasp import power_sides  # noqa: E402
from reference_builder.ik import swing_twist  # noqa: E402
from zerohoi_env import hands  # noqa: E402
from zerohoi_env import rotations as rot  # noqa: E402
from zerohoi_env.sim.feedforward import UPPER_BODY_GROUPS, FeedforwardConfig, feedforward_offsets  # noqa: E402
from zerohoi_env.sim.grip import GripConfig  # noqa: E402
from zerohoi_env.sim.model import SimConfig, SimModel, bundle_model  # noqa: E402
from zerohoi_env.sim.playback import ROOT_HOLD_ARMATURE  # noqa: E402
from zerohoi_env.sim.reference import prepare_reference  # noqa: E402
from zerohoi_env.tasks import TaskBundle, list_tasks  # noqa: E402

FRACTIONS = (1 / 16, 1 / 8, 1 / 4, 1 / 2, 1.0)
RAMP_S = 0.5
HOLD_S = 1.0
HELD_DEG = 10.0
AXES = ("palm", "finger", "pole")
_LOCAL_AXIS = {"palm": np.array([0.0, 0.0, 1.0]), "finger": np.array([0.0, 1.0, 0.0])}
_Z = np.array([0.0, 0.0, 1.0])


def one_hand_side(bundle: TaskBundle) -> int | None:
    """The hand that grips a handle alone, or None."""
    held = tuple(s for s, key in enumerate(("left", "right")) if bundle.hand_contact[key])
    power = power_sides(bundle.object_category, held)
    return power[0] if len(power) == 1 else None


@dataclass(frozen=True)
class Probe:
    """One task's model and frame-0 targets, made once and shared by every torque's rollout."""

    sim: SimModel
    qpos: np.ndarray
    qvel: np.ndarray
    root_qpos: np.ndarray
    body_target: np.ndarray
    finger_target: np.ndarray
    wrist: int
    moment_nm: float
    """``m g L``: the object's weight times its largest extent."""


def make_probe(bundle: TaskBundle, cfg: SimConfig) -> Probe:
    sim = bundle_model(bundle, cfg)
    sim.model.dof_armature[sim.root_dof] = ROOT_HOLD_ARMATURE
    ref = prepare_reference(bundle.reference, sim, drive=bundle.drive)
    ff = FeedforwardConfig(True, True, GripConfig(enabled=True), UPPER_BODY_GROUPS)
    contact = (bundle.hand_contact["left"], bundle.hand_contact["right"])
    vertices = bundle.reference.object_vertices(bundle.object_mesh.vertices)
    body_target = (ref.hinge_target + feedforward_offsets(sim, ref, vertices, contact, ff))[0]
    finger_start, finger_target, _ = bundle_grip_targets(bundle)
    qpos = ref.qpos_drive[0].copy()
    qpos[sim.finger_qpos] = finger_start[0]
    gravity = float(np.linalg.norm(sim.model.opt.gravity))
    return Probe(
        sim=sim,
        qpos=qpos,
        qvel=ref.qvel_drive[0].copy(),
        root_qpos=ref.qpos[0, sim.root_qpos],
        body_target=body_target,
        finger_target=finger_target[0],
        wrist=int(sim.body_ids[hands.WRIST_BODIES[one_hand_side(bundle)]]),
        moment_nm=sim.object_mass_kg * gravity * float(bundle.object_mesh.extents.max()),
    )


def final_rotation(probe: Probe, axis: str, torque_nm: float) -> np.ndarray:
    """(4,) the object's rotation in the wrist's frame ``HOLD_S`` after a ``torque_nm`` ramp about ``axis``."""
    sim, m = probe.sim, probe.sim.model
    obj, wrist = sim.object_body, probe.wrist
    d = mujoco.MjData(m)
    d.qpos[:] = probe.qpos
    d.qvel[:] = probe.qvel
    mujoco.mj_forward(m, d)
    direction = rot.rotate(d.xquat[wrist], _LOCAL_AXIS[axis]) if axis in _LOCAL_AXIS else rot.rotate(d.xquat[obj], _Z)
    nb = sim.hinge_qpos.size
    steps = int(round((RAMP_S + HOLD_S) / m.opt.timestep))
    for k in range(steps):
        d.ctrl[:nb] = probe.body_target
        d.ctrl[nb:] = probe.finger_target
        d.qpos[sim.root_qpos] = probe.root_qpos
        d.qvel[sim.root_dof] = 0.0
        d.xfrc_applied[obj, :3] = 0.0 if axis == "pole" else -m.body_mass[obj] * m.opt.gravity
        d.xfrc_applied[obj, 3:] = min(1.0, k * m.opt.timestep / RAMP_S) * torque_nm * direction
        mujoco.mj_step(m, d)
    return rot.multiply(rot.conjugate(d.xquat[wrist]), d.xquat[obj])


def turned_deg(loaded: np.ndarray, unloaded: np.ndarray, axis: str) -> float:
    """How far (degrees) the torque turned the object, against where it settles with none: the
    tilt of its z axis, or for ``pole`` its twist about it."""
    if axis == "pole":
        _, twist = swing_twist(rot.multiply(rot.conjugate(unloaded), loaded), _Z)
        return float(np.degrees(rot.angle_between(twist, rot.identity())))
    return float(np.degrees(np.arccos(np.clip(rot.rotate(loaded, _Z) @ rot.rotate(unloaded, _Z), -1.0, 1.0))))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--tasks", default="", help="comma-separated task names or folders (default: the one-hand built-in tasks)")
    p.add_argument("--sim", choices=("v1", "v2"), default="v2", help="the fingered body's physics: SimConfig.v1() or .v2()")
    p.add_argument("--impratio", type=float, default=None)
    p.add_argument("--solver-iterations", type=int, default=None)
    args = p.parse_args()
    overrides = {k: v for k, v in (("impratio", args.impratio), ("solver_iterations", args.solver_iterations)) if v is not None}
    cfg = dataclasses.replace(getattr(SimConfig, args.sim)(), **overrides)
    bundles = [TaskBundle.load(n) for n in (args.tasks.split(",") if args.tasks else sorted(list_tasks()))]
    bundles = [b for b in bundles if one_hand_side(b) is not None and b.grip is not None]
    if not bundles:
        raise SystemExit("grip_torque: no task whose one holding hand grips a handle, with a finger grip (grip.npz)")
    print(f"{'task':<16} {'m g L':>8} {'axis':<7} " + " ".join(f"{f'x{f:g}':>9}" for f in FRACTIONS) + "   held (angles in degrees)")
    strongest = {a: [] for a in AXES}
    for b in bundles:
        probe = make_probe(b, cfg)
        moment = probe.moment_nm
        for axis in AXES:
            settled = final_rotation(probe, axis, 0.0)
            angles = [turned_deg(final_rotation(probe, axis, f * moment), settled, axis) for f in FRACTIONS]
            held = 0.0  # the largest fraction under which it and every smaller one stay below HELD_DEG
            for f, a in zip(FRACTIONS, angles):
                if a >= HELD_DEG:
                    break
                held = f
            strongest[axis].append(held)
            print(f"{b.name:<16} {moment:>6.2f} N m {axis:<7}" + " ".join(f"{a:>9.1f}" for a in angles) + f"   x{held:g}", flush=True)
    print(
        f"RESULT tasks={len(bundles)} "
        + " ".join(f"{a}={min(v):g}" for a, v in strongest.items())
        + f" sim={args.sim}"
        + "".join(f" {k}={v:g}" for k, v in overrides.items())
    )


if __name__ == "__main__":
    main()
