"""Grip through the arms: PD-target offsets that make the palms carry and squeeze the held object.

A reference puts the palms *on* the object's surface, so PD tracking of it presses with no force
at all and a two-handed box slides out between the palms. This is a Jacobian-transpose force
controller (Khatib's operational-space statics, ``tau = J^T F``) on top of the PD targets:

* each palm in contact pushes on the object with its share of ``m (a_ref - g)``, the force that
  carries the object along its reference path (weight plus acceleration);
* two palms that face each other also squeeze along the line between them, by the normal force
  that lets friction carry the tangential load ``safety`` times over (a single hand's grip is its
  fingers' closure; giving it the load's moment about the palm as well, ``(com - palm) x F``
  through the wrist, left FlagWave's zero action 44 cm off its reference instead of 35 and changed
  no other task, so it is not done);
* MuJoCo's position actuator applies ``kp (ctrl - q) - kd qdot``, so adding ``tau / kp`` to a
  hinge's target adds exactly ``tau`` to its torque (still clipped by the actuator's force limit).

The forces are the humanoid's own actuator torques along the arm chains (spine to wrist), not
external forces: nothing is applied to the object except through contact.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from zerohoi_env import hands
from zerohoi_env import rotations as rot
from zerohoi_env.objects import OBJECT_DENSITY_KG_M3, mass_properties

GRAVITY_M_S2 = np.array([0.0, 0.0, -9.81])
PALM_NORMAL_LOCAL = hands.PALM_NORMAL_LOCAL
CONTACT_DISTANCE_M = 0.04
"""A reference frame is a grip frame for a hand labelled in contact when its palm face centre is
within this distance of the object's surface (vertices)."""


@dataclass(frozen=True)
class GripConfig:
    """The grip controller's settings; ``enabled=False`` leaves the PD targets untouched."""

    enabled: bool = True
    friction: float = 1.0
    """Coefficient assumed for palm-object friction (the model's, ``SimConfig.friction``)."""
    safety: float = 6.0
    """Squeeze so that friction could carry this many times the tangential load. The palms touch
    along edges and fingertips, and the load has a moment about the line between them, so the
    simple share needs a large margin: root-held PD playback of WoodenBoxRaise (4.7 kg; measured on
    the fingered body under ``implicit``, with the trunk in the inverse dynamics) drops the box at
    frame 77 of 120 with 2, 94 with 4 and holds it with 6 (``benchmarks/grip.py``). The v5 env
    takes 8: on v4 physics with ``line_facing`` the box's largest error is 5.2 cm at 6 (lost at
    frame 96), 4.4 at 8 and 5.0 at 10 (lost at 103); without ``line_facing`` 8 drops GuitarPlay
    (70 of 90 frames), whose squeeze is then a shear along the neck."""
    max_squeeze_n: float = 400.0
    """Cap on each palm's squeeze force (about what an adult's two-handed press gives)."""
    line_facing: bool = False
    """Scale the squeeze by how squarely each palm faces along the line between them,
    ``(n_L . u)(-n_R . u)``, instead of by how squarely they face each other, ``-n_L . n_R``. Two
    hands round a pole, one above the other, face each other (MopFloor's: 1.00) while the line
    between them runs along the pole (0.10 x 0.10), so the default's squeeze is a shear along the
    pole that friction has to carry: MopFloor's upper hand pushes the mop down it (2.5 N) and the
    lower one up (5.6 N) against a 3.1 N load, GuitarPlay's hands 47 N each way along the neck. A
    box or a ball between the palms: 1.00 either way; CameraPhoto 0.94. Off up to the v4 env:
    root-held PD playback (``benchmarks/grip.py --line-facing``, v2 physics) holds MopFloor 32 -> 82
    of 105 frames but GuitarPlay 38 -> 27 of 90, and the tracked GuitarPlay (``cpu``, seed 0) ends
    8.1 cm off instead of 5.1 (FS 0.160 -> 0.237); on v3's gliding mop MopFloor holds either way.
    On in the v5 env: with v4's load-following finger gains the fingers hold the guitar, and the
    shear only pushes it out (root-held at ``safety`` 8: 90 of 90 frames with it, 70 without)."""


PALM_FACE_LOCAL_M = np.stack([hands.PALM_BOX_CENTER_LEFT_M, hands.PALM_BOX_CENTER_LEFT_M @ hands.MIRROR]) - np.array(
    [0.0, 0.0, hands.PALM_BOX_HALF_M[2]]
)
"""The palm face centres (left, right) in their wrist frames."""


def palm_face_centres(wrist_pos: np.ndarray, wrist_rot: np.ndarray) -> np.ndarray:
    """Palm face centres (..., 2, 3) in metres from wrist positions (..., 2, 3) and rotations (..., 2, 4)."""
    return wrist_pos + rot.rotate(wrist_rot, np.broadcast_to(PALM_FACE_LOCAL_M, wrist_rot.shape[:-1] + (3,)))


def grip_frames(palm_m: np.ndarray, object_vertices_m: np.ndarray, in_contact: tuple[bool, bool]) -> np.ndarray:
    """(T, 2) bool: the frames on which each hand grips, from reference palm centres (T, 2, 3),
    the posed object vertices (T, V, 3) and the task's per-hand contact flags (left, right)."""
    out = np.zeros(palm_m.shape[:2], dtype=bool)
    for s in range(2):
        if in_contact[s]:
            dist = np.linalg.norm(object_vertices_m - palm_m[:, s, None], axis=-1).min(axis=1)
            out[:, s] = dist < CONTACT_DISTANCE_M
    return out


GRIP_MOMENT_FULL_NM = 0.15
"""The gravity moment (N m) a grasp holds at the table's finger gains (:data:`zerohoi_env.hands.HAND_TABLE`);
a larger one stiffens the hand's fingers in proportion (:func:`finger_gain_scales`). People do the
same: grip force rises with the load force it must hold (Johansson and Westling, 1984). Root-held
PD playback on v3 physics (``benchmarks/grip.py``) holds FlagWave (0.95 N m, one hand) only with
the right hand's fingers at 6x and more (1x: 30 of 90 frames, 3x: 60, 5x: 82, 6x: 90), GuitarPlay
(0.46 N m per hand) at 3x and more, while UmbrellaWalk (0.14 N m) lets go at 2x (54 of 120 frames)
and VolleyballHold (0.08) at 3x (18 of 90): the ball on the open palm is pushed off. 0.15 keeps the
umbrella and the ball at 1x; ``benchmarks/README.md`` has the sweep."""
FINGER_GAIN_MAX = 6.0
"""The most the load stiffens a hand's fingers (kp times this; YogaBallHold's 1.08 N m per hand
asks for 7.2x and holds at any of them)."""


def load_moments_nm(palm_m: np.ndarray, holding: np.ndarray, com_m: np.ndarray, mass_kg: float) -> np.ndarray:
    """(2,) the largest gravity moment in N m the held object puts on each hand's grasp (left, right).

    ``palm_m`` (T, 2, 3) the palm face centres, ``holding`` (T, 2) the grip frames
    (:func:`grip_frames`), ``com_m`` (T, 3) the object's centre of mass. A hand holding alone
    takes the whole moment about its palm, ``|(com - p) x m g|``. Two hands holding together carry
    the weight with their forces, and so the moment about the palms' axis too, except the
    component along the line between the palms, which only the grasps' torsion can take; each hand
    takes half of it. A hand that holds nothing has 0."""
    weight = mass_kg * GRAVITY_M_S2
    moments = np.zeros(2)
    both = holding[:, 0] & holding[:, 1]
    if both.any():
        line = palm_m[both, 1] - palm_m[both, 0]
        line /= np.linalg.norm(line, axis=-1, keepdims=True)
        about_line = np.abs(np.sum(np.cross(com_m[both] - palm_m[both, 0], weight) * line, axis=-1))
        moments[:] = 0.5 * about_line.max()
    for s in range(2):
        alone = holding[:, s] & ~holding[:, 1 - s]
        if alone.any():
            moments[s] = max(moments[s], np.linalg.norm(np.cross(com_m[alone] - palm_m[alone, s], weight), axis=-1).max())
    return moments


def finger_gain_scales(moments_nm: np.ndarray) -> np.ndarray:
    """(2,) each hand's finger PD-gain factor: its load moment over :data:`GRIP_MOMENT_FULL_NM`,
    clipped to 1 .. :data:`FINGER_GAIN_MAX` (the damping follows with the square root, which keeps
    each finger's damping ratio)."""
    return np.clip(np.asarray(moments_nm, dtype=np.float64) / GRIP_MOMENT_FULL_NM, 1.0, FINGER_GAIN_MAX)


def bundle_finger_gains(bundle) -> np.ndarray:
    """(2,) the finger gain factors (:func:`finger_gain_scales`) of a
    :class:`~zerohoi_env.tasks.TaskBundle`'s hands, from its reference's load moments
    (:func:`load_moments_nm`; the object's mass and centre of mass at the model's density)."""
    ref = bundle.reference
    props = mass_properties(bundle.object_mesh, OBJECT_DENSITY_KG_M3)
    com = ref.object_pos + rot.rotate(ref.object_rot, np.broadcast_to(props.com, ref.object_pos.shape))
    wrists = list(hands.WRIST_BODIES)
    palms = palm_face_centres(ref.joints[:, wrists], ref.global_rot[:, wrists])
    in_contact = (bool(bundle.hand_contact.get("left")), bool(bundle.hand_contact.get("right")))
    # Distances are the same in the object's frame: two palm points per frame move there instead of
    # every vertex into the world (83 -> 60 ms on WoodenBoxRaise, the same grip frames on every task).
    palms_local = rot.rotate(rot.conjugate(ref.object_rot)[:, None], palms - ref.object_pos[:, None])
    holding = grip_frames(palms_local, bundle.object_mesh.vertices[None], in_contact)
    return finger_gain_scales(load_moments_nm(palms, holding, com, props.mass_kg))


def carry_load_n(mass_kg: float, object_pos_m: np.ndarray, fps: float) -> np.ndarray:
    """(T, 3) force in newtons the hands must exert on the object to move it along its reference
    positions (T, 3): ``m (a - g)``, with ``a`` the central second difference (zero at the ends)."""
    accel = np.zeros_like(object_pos_m)
    if len(object_pos_m) > 2:
        accel[1:-1] = (object_pos_m[2:] - 2.0 * object_pos_m[1:-1] + object_pos_m[:-2]) * fps**2
    return mass_kg * (accel - GRAVITY_M_S2)


def hand_forces(palm_m: np.ndarray, normal: np.ndarray, load_n: np.ndarray, cfg: GripConfig) -> np.ndarray:
    """Force (k, 3) in newtons each of k = 1 or 2 gripping palms exerts on the object.

    ``palm_m`` (k, 3) palm face centres, ``normal`` (k, 3) their outward unit normals, ``load_n``
    (3,) the carry load. The load is shared equally; two palms add an equal and opposite squeeze
    along the line between them, scaled by how squarely they face each other (``-n_L . n_R``,
    clipped at 0: two palms on top of a bar do not squeeze it), large enough that friction
    ``cfg.friction`` carries each palm's tangential share ``cfg.safety`` times (with
    ``cfg.line_facing``, scaled by how squarely each palm faces along that line instead)."""
    k = len(palm_m)
    share = np.broadcast_to(load_n / max(k, 1), (k, 3)).copy()
    if k != 2:
        return share
    gap = palm_m[1] - palm_m[0]
    length = np.linalg.norm(gap)
    if length < 1e-6:
        return share
    u = gap / length
    if cfg.line_facing:
        facing = max(0.0, float(normal[0] @ u)) * max(0.0, -float(normal[1] @ u))
    else:
        facing = max(0.0, -float(normal[0] @ normal[1]))
    if facing == 0.0:
        return share
    along = float(share[0] @ u)
    tangential = np.linalg.norm(share[0] - along * u)
    squeeze = min(cfg.safety * tangential / cfg.friction + abs(along), cfg.max_squeeze_n) * facing
    share[0] += squeeze * u
    share[1] -= squeeze * u
    return share


class GripController:
    """The grip's generalized force on a :class:`~zerohoi_env.sim.model.SimModel`'s body, frame by
    frame (divided by ``kp``, the hinges' part is a PD-target offset)."""

    def __init__(self, sim, active: np.ndarray, load_n: np.ndarray, cfg: GripConfig = GripConfig()):
        """``active`` (T, 2) grip frames and ``load_n`` (T, 3) carry loads of the reference."""
        m = sim.model
        self.sim, self.cfg = sim, cfg
        self.active, self.load = np.asarray(active, bool), np.asarray(load_n, float)
        self.wrist = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"{side}_Wrist") for side in hands.SIDES]
        self._jac = np.zeros((3, m.nv))

    def generalized_force(self, data: mujoco.MjData, t: int) -> np.ndarray:
        """``sum J^T F`` (nv,) over the gripping palms at reference frame ``t`` and the state
        ``data`` (positions and ``xpos``/``xquat`` as after ``mj_forward`` or a step): the hinges'
        torques and, in the root's rows, the wrench the grip passes on to the root (what the feet
        must carry)."""
        sides = np.flatnonzero(self.active[t]) if self.cfg.enabled else []
        tau = np.zeros(self.sim.model.nv)
        if len(sides) == 0:
            return tau
        wpos = np.stack([data.xpos[self.wrist[s]] for s in sides])
        wquat = np.stack([data.xquat[self.wrist[s]] for s in sides])
        palm = wpos + rot.rotate(wquat, PALM_FACE_LOCAL_M[sides])
        normal = rot.rotate(wquat, np.broadcast_to(PALM_NORMAL_LOCAL, (len(sides), 3)))
        forces = hand_forces(palm, normal, self.load[t], self.cfg)
        for s, p, f in zip(sides, palm, forces):
            mujoco.mj_jac(self.sim.model, data, self._jac, None, p, self.wrist[s])
            tau += self._jac.T @ f
        return tau
