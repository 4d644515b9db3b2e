"""Feedforward PD targets: what to add to the reference hinge angles so that PD tracking follows it.

MuJoCo's position actuator applies ``kp (ctrl - q) - kd qdot``. Played with ``ctrl = q_ref`` it
lags and sags: it damps the absolute velocity (a lag of ``kd / kp`` = 0.1 s times the speed, 5.5 cm
at a wrist moving 0.5 m/s), it gives no torque until the arm has sagged under its own weight and
the object's, and its palms touch a held object without pressing it. Three offsets, each the
exact torque a term needs divided by ``kp``, all evaluated on the reference's own states, so they
form one (T, nb) table computed once per task (on the drive's states, ``ReferenceArrays.qpos_drive`` and ``qvel_drive``:
the palms where the PD targets put them):

* velocity lead ``(kd / kp) qdot_ref`` (central differences), which cancels the damping lag
  (``kd`` the actuator's ``kv`` or the hinge's damping, :attr:`SimConfig.pd_damping`);
* inverse dynamics of the arms (``mj_inverse`` with contacts and dampers off): the torques of the
  arm hinges (collar to hand) that produce the reference accelerations against gravity. The legs
  and the trunk are left out: their torques depend on the ground reaction that contact-free
  inverse dynamics cannot know;
* the grip (:mod:`zerohoi_env.sim.grip`): ``J^T F`` of the palms' carry and squeeze forces.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np

from zerohoi_env import hands
from zerohoi_env.sim.grip import GripConfig, GripController, carry_load_n, grip_frames, palm_face_centres
from zerohoi_env.sim.model import body_group
from zerohoi_env.sim.reference import ReferenceArrays
from zerohoi_env.sim.support import Support

ARM_GROUPS = ("Thorax", "Shoulder", "Elbow", "Wrist", "Hand")
UPPER_BODY_GROUPS = ("Torso", "Spine", "Chest", "Neck", "Head", *ARM_GROUPS)
"""The trunk and the arms: every hinge above the root. With the root held (root-held playback)
their contact-free inverse dynamics is exact, the held root taking the reaction that the legs
would otherwise have to give."""


@dataclass(frozen=True)
class FeedforwardConfig:
    """Which feedforward terms the PD targets get (all on by default)."""

    velocity_lead: bool = True
    inverse_dynamics: bool = True
    grip: GripConfig = field(default_factory=GripConfig)
    inverse_dynamics_groups: tuple[str, ...] = ARM_GROUPS
    """The body groups (``sim.model.KP_KD`` keys) whose hinges get the inverse-dynamics torques:
    the arms. With the trunk, neck and head too, root-held playback tracks a little better, but
    with a free root WoodenBoxRaise's zero action falls at step 106 (body deviation) instead of
    keeping the box within 8.4 cm to the end: trunk torques from contact-free inverse dynamics push
    against the legs, which have none."""
    support: bool = False
    """Inverse dynamics of every hinge, the legs' with the ground reaction
    (:mod:`zerohoi_env.sim.support`): the root wrench of the inverse dynamics and of the grip is
    carried by the feet that touch the floor in the reference (``inverse_dynamics_groups`` is then
    ignored)."""
    seat: bool = False
    """With ``support``: a seat shares the ground reaction too, where the reference's pelvis or thighs
    touch the object and the object stands on the floor (``Support(sim, seat=True)``)."""


def central_velocity(qvel_forward: np.ndarray) -> np.ndarray:
    """(T, n) central differences from (T, n) forward differences (``q[t+1] - q[t]`` times fps)."""
    return 0.5 * (qvel_forward + np.concatenate([qvel_forward[:1], qvel_forward[:-1]]))


def central_acceleration(qvel_forward: np.ndarray, fps: float) -> np.ndarray:
    """(T, n) central second differences from forward differences; zero at the first frame."""
    return np.concatenate([np.zeros_like(qvel_forward[:1]), np.diff(qvel_forward, axis=0) * fps])


def feedforward_offsets(
    sim,
    ref: ReferenceArrays,
    object_vertices_m: np.ndarray,
    hand_contact: tuple[bool, bool],
    cfg: FeedforwardConfig = FeedforwardConfig(),
) -> np.ndarray:
    """(T, nb) offsets in radians to add to ``ref.hinge`` for the body hinges of ``sim``.

    ``object_vertices_m`` (T, V, 3) the posed reference object, ``hand_contact`` the task's
    (left, right) hand contact flags."""
    m = sim.model
    nb = sim.hinge_qpos.size
    kp = m.actuator_gainprm[:nb, 0]
    qvel = central_velocity(ref.qvel_drive)
    out = np.zeros((ref.num_frames, nb))
    if cfg.velocity_lead:
        # The PD damping sits in the actuator (kv) or, with SimConfig.pd_damping="joint", in the
        # hinge's passive damping: either way kd q_dot is what the target must lead by.
        kd = -m.actuator_biasprm[:nb, 2] + m.dof_damping[sim.hinge_dof]
        out += kd / kp * qvel[:, sim.hinge_dof]
    want_grip = cfg.grip.enabled and any(hand_contact) and sim.has_object
    if not (cfg.inverse_dynamics or want_grip):
        return out
    groups = [body_group(m.joint(m.dof_jntid[i]).name.rsplit("_", 1)[0]) for i in sim.hinge_dof]
    driven = np.array([cfg.support or g in cfg.inverse_dynamics_groups for g in groups])
    support = Support(sim, seat=cfg.seat) if cfg.support and cfg.inverse_dynamics else None
    qacc = central_acceleration(ref.qvel_drive, ref.fps)
    wrists = list(hands.WRIST_BODIES)
    active = grip_frames(palm_face_centres(ref.body_pos[:, wrists], ref.body_quat[:, wrists]), object_vertices_m, hand_contact)
    grip = GripController(sim, active, carry_load_n(sim.object_mass_kg, ref.object_pos, ref.fps), cfg.grip)
    d = mujoco.MjData(m)
    flags = m.opt.disableflags
    # Contacts off (see the module docstring) and dampers off: the velocity lead already pays the
    # PD damping, which joint damping would otherwise put into the inverse dynamics a second time.
    m.opt.disableflags = flags | mujoco.mjtDisableBit.mjDSBL_CONTACT | mujoco.mjtDisableBit.mjDSBL_DAMPER
    try:
        for t in range(ref.num_frames):
            d.qpos[:] = ref.qpos_drive[t]
            d.qvel[:] = qvel[t]
            d.qacc[:] = qacc[t]
            mujoco.mj_inverse(m, d)
            held = grip.generalized_force(d, t) if want_grip else np.zeros(m.nv)
            if cfg.inverse_dynamics:
                tau = d.qfrc_inverse.copy()
                if support is not None:
                    tau -= support.ground_reaction(d, tau[sim.root_dof] + held[sim.root_dof])
                out[t, driven] += tau[sim.hinge_dof][driven] / kp[driven]
            out[t] += held[sim.hinge_dof] / kp
    finally:
        m.opt.disableflags = flags
    return out
