"""A reference ``HOIMotion`` turned into the per-frame arrays the tracking env reads each step.

Conventions of the arrays (T frames at the reference rate, SMPL body order):

* ``hinge`` (T, 69): intrinsic x-y-z Euler angles of bodies 1..23 (the model's hinges),
  unwrapped over time so PD targets never jump by 2 pi.
* ``qpos`` (T, nq) / ``qvel`` (T, nv): full MuJoCo states; velocities are forward differences
  (``mj_differentiatePos`` from frame t to t+1, the last frame repeating the previous one).
* ``body_pos`` (T, 24, 3), ``body_quat`` (T, 24, 4) wxyz, ``body_rotmat`` (T, 24, 3, 3): world
  poses by the skeleton's forward kinematics.
* ``body_vel`` (T, 24, 3), ``body_angvel`` (T, 24, 3): world velocities as backward differences
  (frame t minus frame t-1, times fps; frame 0 repeats frame 1), the same rule the env applies to
  the simulated bodies across one policy step.
* ``object_pos`` (T, 3), ``object_quat`` (T, 4), ``object_rotmat`` (T, 3, 3), ``object_vel``,
  ``object_angvel`` (T, 3) world, backward differences.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from zerohoi_env import rotations as rot
from zerohoi_env.motion import HOIMotion
from zerohoi_env.sim.model import SimModel
from zerohoi_env.skeleton import NUM_BODIES, forward_kinematics


def local_rot_to_hinges(local_rot: np.ndarray) -> np.ndarray:
    """(T, 24, 4) local rotations -> (T, 69) hinge angles (intrinsic x-y-z Euler, unwrapped)."""
    local_rot = np.asarray(local_rot, dtype=np.float64)
    euler = rot.to_scipy(local_rot[:, 1:].reshape(-1, 4)).as_euler("XYZ").reshape(local_rot.shape[0], -1)
    return np.unwrap(euler, axis=0)


def _differences(m: mujoco.MjModel, qpos: np.ndarray, fps: float) -> np.ndarray:
    """(T, nv) forward differences of (T, nq) positions times ``fps`` (the last repeats the one before)."""
    qvel = np.zeros((len(qpos), m.nv))
    for t in range(len(qpos) - 1):
        mujoco.mj_differentiatePos(m, qvel[t], 1.0 / fps, qpos[t], qpos[t + 1])
    qvel[-1] = qvel[-2]
    return qvel


def _wrap(angle: np.ndarray) -> np.ndarray:
    """Angles (rad) wrapped into [-pi, pi): each target stays on its reference angle's branch."""
    return (angle + np.pi) % (2.0 * np.pi) - np.pi


def hinges_to_local_rot(root_quat: np.ndarray, hinge: np.ndarray) -> np.ndarray:
    """(T, 4) root orientations and (T, 69) hinge angles -> (T, 24, 4) local rotations."""
    from scipy.spatial.transform import Rotation

    hinge = np.asarray(hinge, dtype=np.float64)
    num = hinge.shape[0]
    local = np.empty((num, NUM_BODIES, 4))
    local[:, 0] = root_quat
    local[:, 1:] = rot.from_scipy(Rotation.from_euler("XYZ", hinge.reshape(-1, 3))).reshape(num, NUM_BODIES - 1, 4)
    return rot.positive_w(local)


def angular_velocity(quat: np.ndarray, fps: float) -> np.ndarray:
    """World angular velocity (T, ..., 3) of rotations (T, ..., 4) by backward differences."""
    dq = rot.multiply(quat[1:], rot.conjugate(quat[:-1]))
    omega = rot.to_axis_angle(rot.positive_w(dq)) * fps
    return np.concatenate([omega[:1], omega], axis=0)


def backward_velocity(x: np.ndarray, fps: float) -> np.ndarray:
    v = np.diff(x, axis=0) * fps
    return np.concatenate([v[:1], v], axis=0)


@dataclass
class ReferenceArrays:
    fps: float
    hinge: np.ndarray
    qpos: np.ndarray
    qvel: np.ndarray
    body_pos: np.ndarray
    body_quat: np.ndarray
    body_rotmat: np.ndarray
    body_vel: np.ndarray
    body_angvel: np.ndarray
    object_pos: np.ndarray
    object_quat: np.ndarray
    object_rotmat: np.ndarray
    object_vel: np.ndarray
    object_angvel: np.ndarray
    finger: np.ndarray
    """(T, 42) the reference's finger hinge angles ((T, 0) for a model without fingers)."""
    finger_target: np.ndarray
    """(T, 42) the finger PD targets (a bundle's grip where given, else ``finger``)."""
    hinge_target: np.ndarray
    """(T, 69) the body's PD targets before feedforward: the drive's hinges where given, else ``hinge``."""
    qpos_drive: np.ndarray
    """(T, nq) the drive's states: ``qpos`` with the hinges (and fingers) of the drive. Episodes
    start in them, so that hands shown clear of the object start on it, where the PD targets hold
    them, and the feedforward is evaluated on them."""
    qvel_drive: np.ndarray
    """(T, nv) their forward differences (as ``qvel``): the palm clearance moves an arm on the
    frames that need it, whose own differences are not the motion the PD targets drive."""

    @property
    def num_frames(self) -> int:
        return self.hinge.shape[0]


def prepare_reference(
    motion: HOIMotion, sim: SimModel, finger_targets: np.ndarray | None = None, drive: HOIMotion | None = None
) -> ReferenceArrays:
    """Precompute every per-frame reference quantity of ``motion`` for the model ``sim``.

    ``finger_targets`` (T, 30, 4), for a fingered model: the finger PD targets (a bundle's
    :attr:`~zerohoi_env.tasks.TaskBundle.finger_targets`); default the motion's own finger pose.
    ``drive``: the motion whose hinges are the body's PD targets and whose pose (body hinges and
    fingers) episodes start in (a bundle's ``drive``); None: ``motion`` itself, exactly.
    """
    if not motion.has_rotations or not motion.has_object:
        raise ValueError("motion: the tracking reference needs body rotations and an object pose")
    fps = float(motion.fps)
    num = motion.num_frames
    m = sim.model
    hinge = local_rot_to_hinges(motion.local_rot)
    root_quat = rot.positive_w(rot.normalize(motion.local_rot[:, 0]))
    object_quat = rot.positive_w(rot.normalize(motion.object_rot))
    # Body poses from the hinge angles actually used (identical to the reference's rotations up to
    # the Euler round trip, about 1e-15).
    local = hinges_to_local_rot(root_quat, hinge)
    body_pos, body_quat = forward_kinematics(motion.root_pos, local)

    qpos = np.tile(m.qpos0, (num, 1))
    qpos[:, sim.root_qpos[:3]] = motion.root_pos
    qpos[:, sim.root_qpos[3:]] = root_quat
    qpos[:, sim.hinge_qpos] = hinge
    qpos[:, sim.object_qpos[:3]] = motion.object_pos
    qpos[:, sim.object_qpos[3:]] = object_quat
    finger = np.zeros((num, 0))
    finger_target = finger
    if sim.finger_qpos.size:
        from zerohoi_env.sim.hands import hand_rot_to_finger_hinges

        finger = hand_rot_to_finger_hinges(motion.hand_rot_or_relaxed)
        finger_target = finger if finger_targets is None else hand_rot_to_finger_hinges(finger_targets)
        qpos[:, sim.finger_qpos] = finger
    hinge_target = hinge if drive is None else hinge + _wrap(local_rot_to_hinges(drive.local_rot) - hinge)
    qpos_drive = qpos.copy()
    qpos_drive[:, sim.hinge_qpos] = hinge_target
    if drive is not None and sim.finger_qpos.size:
        qpos_drive[:, sim.finger_qpos] = hand_rot_to_finger_hinges(drive.hand_rot_or_relaxed)
    qvel = _differences(m, qpos, fps)
    qvel_drive = qvel if drive is None else _differences(m, qpos_drive, fps)

    return ReferenceArrays(
        fps=fps,
        hinge=hinge,
        qpos=qpos,
        qvel=qvel,
        body_pos=body_pos,
        body_quat=body_quat,
        body_rotmat=rot.to_matrix(body_quat),
        body_vel=backward_velocity(body_pos, fps),
        body_angvel=angular_velocity(body_quat, fps),
        object_pos=np.asarray(motion.object_pos, dtype=np.float64).copy(),
        object_quat=object_quat,
        object_rotmat=rot.to_matrix(object_quat),
        object_vel=backward_velocity(motion.object_pos, fps),
        object_angvel=angular_velocity(object_quat, fps),
        finger=finger,
        finger_target=finger_target,
        hinge_target=hinge_target,
        qpos_drive=qpos_drive,
        qvel_drive=qvel_drive,
    )
