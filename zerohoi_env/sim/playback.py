"""PD playback with the humanoid's root held on the reference path: grip without balance.

The root's position and orientation are set from the reference before every physics substep,
with a large root armature (:data:`ROOT_HOLD_ARMATURE`) so that it does not fall between them,
and the body hinges play the reference back through their PD controllers (plus the feedforward
of :mod:`zerohoi_env.sim.feedforward`), so only the grip decides whether the object stays. The
harness of ``benchmarks/grip.py`` and of the grip tests; not an env option.
"""

from __future__ import annotations

import mujoco
import numpy as np

from zerohoi_env import hands
from zerohoi_env import rotations as rot
from zerohoi_env.sim.feedforward import FeedforwardConfig, feedforward_offsets
from zerohoi_env.sim.hands import hand_rot_to_finger_hinges
from zerohoi_env.sim.model import SimConfig, bundle_model
from zerohoi_env.sim.reference import prepare_reference
from zerohoi_env.skeleton import BODY_NAMES
from zerohoi_env.tasks import TaskBundle

HELD_ERR_M = 0.05
"""An object is held on a frame when it is within this distance of its reference."""
ROOT_HOLD_ARMATURE = 1e4
"""Armature (kg, kg m^2) put on the root's six DoFs for this harness only, so that the root is a
kinematic driver: setting the root's qpos/qvel before each substep alone lets it fall under the
body's weight within the substep and snaps it back at the next, which shakes the hands by about
0.2 mm at 150 Hz and walked the microphone out of a closed hand at about 0.2 cm per frame (held
13 of 90 frames; 90 of 90 in the wrist's frame with this armature, and with gravity compensation
of the body apart from the right arm). 1e3 and 1e5 hold too."""


def bundle_fingers(bundle: TaskBundle) -> tuple[np.ndarray, np.ndarray] | None:
    """The bundle's own finger start angles and PD targets (T, 42), or None when it has no grip:
    the fingers start as the drive has them (touching the object from the palms the PD targets
    hold) and close to its squeezed grasp (``grip.npz``)."""
    if bundle.grip is None:
        return None
    return hand_rot_to_finger_hinges(bundle.drive_or_reference.hand_rot_or_relaxed), hand_rot_to_finger_hinges(bundle.grip)


def root_held_playback(
    bundle: TaskBundle,
    cfg: SimConfig,
    finger_start=None,
    finger_target=None,
    slip=None,
    ff: FeedforwardConfig = FeedforwardConfig(),
    body_err=None,
    body_pos=None,
) -> np.ndarray:
    """Object position error (T,) in metres of root-held PD playback; NaN after a blow-up.

    ``slip``, a (T,) array, receives the in-hand error: the object's position in the frame of the
    holding wrist, against the reference's (the smaller over the hands in contact), which leaves out
    the arm's own tracking error. ``body_err``, a (T,) array, receives the mean distance in metres
    of the 24 body frames from the reference's (MPJPE).

    The body's PD targets are the reference hinges (the bundle's drive's where it has one) plus :func:`feedforward_offsets` (velocity lead,
    arm inverse dynamics, grip forces; ``ff`` turns each off)."""
    sim = bundle_model(bundle, cfg)
    ref = prepare_reference(bundle.reference, sim, drive=bundle.drive)
    r = bundle.reference
    hand_contact = (bundle.hand_contact["left"], bundle.hand_contact["right"])
    targets = ref.hinge_target + feedforward_offsets(sim, ref, r.object_vertices(bundle.object_mesh.vertices), hand_contact, ff)
    m, d = sim.model, mujoco.MjData(sim.model)
    m.dof_armature[sim.root_dof] = ROOT_HOLD_ARMATURE
    d.qpos[:] = ref.qpos_drive[0]
    d.qvel[:] = ref.qvel_drive[0]
    nb = sim.hinge_qpos.size
    if cfg.fingers:
        d.qpos[sim.finger_qpos] = finger_start[0]
    mujoco.mj_forward(m, d)
    err = np.full(ref.num_frames, np.nan)
    err[0] = 0.0
    rq, rd = sim.root_qpos, sim.root_dof
    sides = [s for s, k in enumerate(("left", "right")) if bundle.hand_contact[k]]
    wrist_ids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"{hands.SIDES[s]}_Wrist") for s in sides]
    rel_ref = [
        rot.rotate(rot.conjugate(r.global_rot[:, hands.WRIST_BODIES[s]]), r.object_pos - r.joints[:, hands.WRIST_BODIES[s]]) for s in sides
    ]
    bodies = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name) for name in BODY_NAMES]
    for out in (slip, body_err, body_pos):
        if out is not None:
            out[:] = np.nan
    for out in (slip, body_err):
        if out is not None:
            out[0] = 0.0
    if body_pos is not None:
        body_pos[0] = d.xpos[bodies]
    for t in range(1, ref.num_frames):
        d.ctrl[:nb] = targets[t]
        if cfg.fingers:
            d.ctrl[nb:] = finger_target[t]
        for k in range(sim.substeps):
            w = (k + 1) / sim.substeps
            d.qpos[rq[:3]] = (1 - w) * ref.qpos[t - 1, rq[:3]] + w * ref.qpos[t, rq[:3]]
            d.qpos[rq[3:]] = rot.slerp(ref.qpos[t - 1, rq[3:]], ref.qpos[t, rq[3:]], w)
            d.qvel[rd] = ref.qvel[t - 1, rd]
            mujoco.mj_step(m, d)
        if not np.isfinite(d.qpos).all():
            break
        err[t] = np.linalg.norm(d.qpos[sim.object_qpos[:3]] - ref.object_pos[t])
        if body_err is not None:
            body_err[t] = np.linalg.norm(d.xpos[bodies] - ref.body_pos[t], axis=-1).mean()
        if body_pos is not None:
            body_pos[t] = d.xpos[bodies]
        if slip is not None and sides:
            obj = d.qpos[sim.object_qpos[:3]]
            slip[t] = min(
                np.linalg.norm(rot.rotate(rot.conjugate(d.xquat[b]), obj - d.xpos[b]) - rr[t]) for b, rr in zip(wrist_ids, rel_ref)
            )
    return err


def held_frames(err: np.ndarray) -> int:
    """Frames from the start on which the object was held (``err`` (T,) in metres, NaN = lost)."""
    bad = ~(err <= HELD_ERR_M)
    return int(np.argmax(bad)) if bad.any() else len(err)
