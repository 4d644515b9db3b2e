"""Parametric motion primitives on the skeleton at 30 fps: the offline text-to-motion prior.

A primitive is a body plan (pelvis path, trunk lean, footsteps) plus an object path; the palms of
the holding hands are put on the object's grasp points (``grasp.py``) by two-bone IK, the feet on
their footsteps, so a planted foot is exactly still (a standing primitive has zero kinematic foot
sliding) and a held object moves rigidly with the hands. Free arms hang and swing.

Conventions: the person starts at the origin facing +x (the skeleton's zero-pose direction) and
walks along +x; heights are absolute (floor at z = 0). Every primitive takes the duration, the
object template's category and frame offset, the hand flags, and a seed that varies small
details (sway phase and amplitude), so the same seed gives the same motion.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, fields, replace

import numpy as np
from scipy.ndimage import gaussian_filter1d, maximum_filter1d

from reference_builder import gait, grasp, ik
from zerohoi_env import rotations as rot
from zerohoi_env.body import center_of_mass
from zerohoi_env.motion import HOIMotion
from zerohoi_env.skeleton import ANKLE_HEIGHT_M, NUM_BODIES, REST_OFFSETS, forward_kinematics, rest_joints, rest_pose
from zerohoi_env.tasks import Support

FPS = 30.0
_REST = rest_joints()
_HIP_FROM_PELVIS = REST_OFFSETS[[1, 2]]
STAND_PELVIS_Z = 0.935
"""Standing pelvis height: 1.3 cm below the straight-leg height, so knees are never locked."""
FOOT_REST = _REST[[7, 8]].copy()
"""Standing ankle positions (left, right) with the pelvis over the origin."""
FOOT_CENTRE_AHEAD_M = 0.5 * REST_OFFSETS[10, 0]
"""How far the middle of a foot (where a walk's zero-moment point rests) lies ahead of its ankle:
half the way to the toe joint."""
COM_PASSES = 3
SWING_SHARE = 0.9
"""Share of a step that the moving foot swings; the rest is double support (0.055 s at 0.55 s
steps)."""
SWING_VERTICAL = 0.05
"""Fraction of a swing at each end in which the foot only lifts or lowers: it clears the floor
before it travels and comes down onto its footprint (moving forward from lift-off, the toe
travelled 5 cm within 3 cm of the floor, foot sliding by CHOIS's measure)."""
SWING_RISE_POWER = 0.5
SWING_FALL_POWER = 1.0
"""The swinging ankle is ``lift * sin(pi u) ** p`` above its standing height at swing phase ``u``,
with ``p`` the rise power in the first half and the fall power in the second: a quick lift-off
(the toe clears CHOIS's 4 cm toe threshold within the vertical-only share) and a touch-down at
about 0.6 m/s, as a heel strikes, not the 1.4 m/s of a square-root fall.

The swing as a whole is what the simulated legs can follow. It was ``sin^2`` up and down, with
the travel a minimum-jerk ease over the middle 70 % of a swing 0.8 of a step long. On the built-in
UmbrellaWalk (0.9 m/s, 0.55 s steps) the foot then peaked at 5.9 m/s (a person's swing foot at
that pace: about 3.5), the inverse dynamics asked the swing hip for up to 1077 N m (its actuator
stops at 400), and root-held PD playback landed the swinging feet 28 cm short of their
footprints on average (45 at most): the tracked walk shuffled after them, and its feet slid.
With a cosine travel over 90 % of a swing 0.9 of a step long and these powers: 3.5 m/s, 470
N m, 2.2 cm short, and the kinematic foot sliding 0.033 mm/frame instead of 0.090
(``benchmarks/README.md``)."""
CARRY_SMOOTH_S = 0.2
"""Standard deviation (s) of the Gaussian that smooths the pelvis path a walking hand carries an
object along. The pelvis surges once a step while the legs swing (0.5 -> 1.3 m/s, up to 8.8
m/s^2 in a 4 s walk at 30 fps; 0.15 -> 1.23 and 17 with the faster swing before
:data:`SWING_SHARE`: the whole-body centre-of-mass correction of :func:`walking_plan`): a hand fixed
to it jerks the object out of a one-handed grip (root-held PD playback dropped the umbrella at
frame 17, at the first surge); a real arm absorbs the surge. At the 1.8 Hz step rate this keeps
1.4 m/s^2 of it at the umbrella; the arm takes up the rest (3.8 cm)."""
STAND_COM_Z = float(center_of_mass(*forward_kinematics(*rest_pose(1)))[0, 2])
"""Height of the standing body's centre of mass (1.00 m): the cart-table height of a walk."""
SEAT_DEPTH_BELOW_PELVIS_M = 0.165
"""Pelvis joint height above a seat surface when sitting: the thigh capsules rest on the seat at
the hips and the pelvis capsule is 3 cm above it (the body's thighs reach lower than its pelvis).
At 0.15 the thighs were 1.5 cm into every seat."""


class PrimitiveError(ValueError):
    """A primitive asked for something it cannot do (unknown name, bad duration)."""


@dataclass
class PrimitiveResult:
    motion: HOIMotion
    """Human motion with the object path (object_pos/rot) of the primitive."""
    primitive: str
    params: dict


def _ax(axis: str, angle) -> np.ndarray:
    v = {"x": (1.0, 0, 0), "y": (0, 1.0, 0), "z": (0, 0, 1.0)}[axis]
    angle = np.asarray(angle, dtype=np.float64)
    return rot.from_axis_angle(angle[..., None] * np.asarray(v))


def min_jerk(u: np.ndarray) -> np.ndarray:
    """Minimum-jerk ease 0 -> 1 over u in [0, 1] (clipped outside)."""
    u = np.clip(u, 0.0, 1.0)
    return u**3 * (10 - 15 * u + 6 * u**2)


def cosine_ease(u: np.ndarray) -> np.ndarray:
    """Cosine ease 0 -> 1 over u in [0, 1] (clipped outside): the smooth ease with the lowest peak
    acceleration (pi^2 / 2 against minimum jerk's 5.77), at a peak speed of pi / 2."""
    return 0.5 - 0.5 * np.cos(np.pi * np.clip(u, 0.0, 1.0))


def swing_lift(u: np.ndarray) -> np.ndarray:
    """Share (0..1) of a swing's lift at swing phase ``u`` in [0, 1] (:data:`SWING_RISE_POWER`)."""
    power = np.where(u <= 0.5, SWING_RISE_POWER, SWING_FALL_POWER)
    return np.sin(np.pi * np.clip(u, 0.0, 1.0)) ** power


def keyframe_path(times: np.ndarray, keys: list[tuple[float, np.ndarray]]) -> np.ndarray:
    """Piecewise minimum-jerk interpolation through (time_s, value) keys; held outside them."""
    out = np.empty((len(times),) + np.shape(keys[0][1]))
    out[:] = keys[0][1]
    for (t0, v0), (t1, v1) in zip(keys[:-1], keys[1:]):
        s = min_jerk((times - t0) / max(t1 - t0, 1e-9))
        sel = times >= t0
        out[sel] = (np.asarray(v0) + s[sel, None] * (np.asarray(v1) - np.asarray(v0))).reshape(out[sel].shape)
    return out


@dataclass
class BodyPlan:
    times: np.ndarray
    pelvis: np.ndarray  # (T, 3)
    lean_rad: np.ndarray  # (T,) forward trunk lean (negative leans back)
    feet: np.ndarray  # (T, 2, 3) ankle targets
    arm_swing_rad: np.ndarray  # (T, 2) free-arm swing (forward positive)
    head_pitch_rad: np.ndarray  # (T,) nod (positive looks down)
    hip_pitch_rad: np.ndarray | None = None
    """(T,) forward tilt of the pelvis itself (bending at the hips to reach low); None: upright."""


def standing_plan(times: np.ndarray, rng: np.random.Generator, sway_m: float = 0.006) -> BodyPlan:
    num = len(times)
    phase = rng.uniform(0, 2 * np.pi)
    pelvis = np.zeros((num, 3))
    pelvis[:, 1] = sway_m * np.sin(2 * np.pi * 0.25 * times + phase)
    pelvis[:, 2] = STAND_PELVIS_Z + 0.003 * np.sin(2 * np.pi * 0.3 * times + phase)
    feet = np.broadcast_to(FOOT_REST, (num, 2, 3)).copy()
    return BodyPlan(times, pelvis, np.zeros(num), feet, np.zeros((num, 2)), np.zeros(num))


def walking_plan(
    times: np.ndarray, rng: np.random.Generator, speed_m_s: float = 0.9, step_s: float = 0.55, start_s: float = 0.3
) -> BodyPlan:
    """Footsteps along +x: a half step to start, full steps, a closing half step; feet are
    exactly still in stance; the pelvis carries the body's centre of mass along the path whose
    zero-moment point stays on the stance foot (:mod:`reference_builder.gait`), with a small
    vertical bob."""
    num = len(times)
    duration = times[-1]
    swing_s = SWING_SHARE * step_s
    feet = np.broadcast_to(FOOT_REST, (num, 2, 3)).copy()
    n_steps = max(2, int((duration - start_s - swing_s - 0.2) // step_s) + 1)
    pos = FOOT_REST[:, 0].copy()
    stride = speed_m_s * step_s
    lift = 0.09 + rng.uniform(-0.01, 0.01)
    support = np.zeros(num)  # +1 left stance, -1 right stance, 0 double
    for k in range(n_steps):
        foot = 1 - (k % 2)  # right first
        other = 1 - foot
        if k == n_steps - 1:
            target = pos[other]
        else:
            target = pos[other] + stride
        t0 = start_s + k * step_s
        u = (times - t0) / swing_s
        active = (u >= 0) & (u <= 1)
        s = cosine_ease((u - SWING_VERTICAL) / (1.0 - 2.0 * SWING_VERTICAL))
        feet[:, foot, 0] = np.where(times >= t0, pos[foot] + s * (target - pos[foot]), feet[:, foot, 0])
        feet[active, foot, 2] = ANKLE_HEIGHT_M + lift * swing_lift(u[active])
        support[active] = 1.0 if other == 0 else -1.0
        later = times > t0 + swing_s
        feet[later, foot, 0] = target
        pos[foot] = target
    pelvis = np.zeros((num, 3))
    pressure = feet[:, :, :2] + np.array([FOOT_CENTRE_AHEAD_M, 0.0])
    zmp = gait.zmp_reference(times, pressure, support)
    com = gait.com_from_zmp(times, zmp, STAND_COM_Z)
    pelvis[:, :2] = com - zmp[:1]  # the standing pelvis is over the feet's centre
    kernel = np.exp(-0.5 * (np.arange(-12, 13) / 5.0) ** 2)
    kernel /= kernel.sum()
    sway = np.convolve(np.pad(support, 12, mode="edge"), kernel, mode="valid")
    moving = np.convolve(np.pad((support != 0).astype(float), 12, mode="edge"), kernel, mode="valid")
    pelvis[:, 2] = STAND_PELVIS_Z - 0.02 * moving + 0.008 * np.abs(sway)
    swing = np.zeros((num, 2))
    rel = feet[:, 1, 0] - feet[:, 0, 0]
    swing[:, 0] = 0.6 * rel
    swing[:, 1] = -0.6 * rel
    plan = BodyPlan(times, pelvis, 0.05 * moving, feet, swing, np.zeros(num))
    # The swinging legs and arms move the body's centre of mass too: shift the pelvis until the
    # whole body's follows the planned path (each pass moves it by the last pass's miss; three
    # leave under a millimetre).
    planned_z = pelvis[:, 2].copy()
    for _ in range(COM_PASSES):
        whole = center_of_mass(*forward_kinematics(*compose(plan, {})))[:, :2]
        plan.pelvis[:, :2] += (com - com[:1]) - (whole - whole[:1])
        plan.pelvis[:, 2] = planned_z - _stretch_dip(plan.pelvis, feet)
    return plan


LEG_REACH = 0.983
"""The most a stance leg stretches, as a fraction of its straight length (hip to ankle): the
standing pose's (its pelvis 1.3 cm below the straight-leg height)."""


def _stretch_dip(pelvis: np.ndarray, feet: np.ndarray) -> np.ndarray:
    """(T,) how far to lower the pelvis so that every planted foot (ankle at its standing height)
    stays within :data:`LEG_REACH` of its hip, widened by 4 frames each way and smoothed (a
    smooth dip, not a kinked one: the pelvis's vertical acceleration moves the ZMP too).

    A walk's pelvis between two planted feet half a stride apart is further from each ankle than
    a leg at standing height reaches (UmbrellaWalk: 0.25 m horizontally against 0.24): the IK
    lifted the trailing foot off the floor before its swing. People dip there too, at the end of
    each step."""
    dip = np.zeros(len(pelvis))
    length = np.linalg.norm(REST_OFFSETS[4]) + np.linalg.norm(REST_OFFSETS[7])
    for side, hip in ((0, 1), (1, 2)):
        planted = np.abs(feet[:, side, 2] - ANKLE_HEIGHT_M) < 1e-9
        d = np.linalg.norm(pelvis[:, :2] + REST_OFFSETS[hip, :2] - feet[:, side, :2], axis=1)
        highest = feet[:, side, 2] + np.sqrt(np.maximum((LEG_REACH * length) ** 2 - d**2, 0.0)) - REST_OFFSETS[hip, 2]
        dip = np.maximum(dip, np.where(planted, pelvis[:, 2] - highest, 0.0))
    wide = maximum_filter1d(np.maximum(dip, 0.0), size=9, mode="nearest")
    return gaussian_filter1d(wide, sigma=2.0, mode="nearest", truncate=3.0)


def _free_arm(local: np.ndarray, side: int, swing: np.ndarray) -> None:
    s = 1.0 if side == 0 else -1.0
    shoulder = 16 + side
    elbow = 18 + side
    local[:, shoulder] = rot.multiply(_ax("y", -swing), _ax("x", -s * np.radians(76.0) * np.ones(len(swing))))
    local[:, elbow] = _ax("z", -s * np.radians(18.0) * np.ones(len(swing)))


ARM_POLES = np.array([[-0.4, 0.7, -1.0], [-0.4, -0.7, -1.0]])
LEG_POLE = np.array([1.0, 0.0, 0.0])


def compose(
    plan: BodyPlan, palms: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]], reach: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Root positions and local rotations from a plan and the palm poses of the holding hands;
    ``reach`` (T,) in [0, 1] blends each holding arm (slerp of its local rotations) from hanging
    free (0) to its palm pose (1), so hands reach for an object and let go of it."""
    num = len(plan.times)
    local = rot.identity((num, NUM_BODIES))
    for body, share in ((3, 0.3), (6, 0.35), (9, 0.35)):
        local[:, body] = _ax("y", share * plan.lean_rad)
    local[:, 15] = _ax("y", plan.head_pitch_rad - plan.lean_rad * 0.5)
    if plan.hip_pitch_rad is not None:
        local[:, 0] = _ax("y", plan.hip_pitch_rad)
    for side in (0, 1):
        if side not in palms:
            _free_arm(local, side, plan.arm_swing_rad[:, side])
    root = plan.pelvis
    for side, chain in ((0, ik.LEFT_LEG), (1, ik.RIGHT_LEG)):
        local = ik.two_bone_ik(root, local, chain, plan.feet[:, side], LEG_POLE, end_rot=rot.identity((num,)))
    for side, (point, normal, finger) in palms.items():
        wrist, wrist_rot = grasp.wrist_pose_for_palm(point, normal, finger, side)
        chain = ik.LEFT_ARM if side == 0 else ik.RIGHT_ARM
        # Elbow away from the held surface (against the palm normal) as well as down and out,
        # so the forearm leaves the object at an angle instead of lying along it.
        pole = ARM_POLES[side] + 1.5 * -normal
        free = local.copy()
        _free_arm(free, side, plan.arm_swing_rad[:, side])
        local = ik.two_bone_ik(root, local, chain, wrist, pole, end_rot=wrist_rot)
        local = ik.twist_to_parent(local, chain[2])
        if reach is not None:
            for body in chain:
                local[:, body] = rot.slerp(free[:, body], local[:, body], reach)
    return root, local


REACH_BLEND_S = 0.4
"""How long a hand takes to reach for the object before its hold starts, and to hang free after."""


def reach_weight(times: np.ndarray, hold_s: tuple[float, float] | None) -> np.ndarray | None:
    """(T,) arm blend of :func:`compose`: 1 in the hold window, a minimum-jerk ramp of
    :data:`REACH_BLEND_S` outside it; None without a window (the hands hold throughout)."""
    if hold_s is None:
        return None
    before = min_jerk((times - (hold_s[0] - REACH_BLEND_S)) / REACH_BLEND_S)
    after = 1.0 - min_jerk((times - hold_s[1]) / REACH_BLEND_S)
    return np.minimum(np.where(times < hold_s[0], before, 1.0), np.where(times > hold_s[1], after, 1.0))


def pose_from_anchor(anchor_world: np.ndarray, anchor_local: np.ndarray, object_rot: np.ndarray) -> np.ndarray:
    """Object positions that put the local point ``anchor_local`` (centred frame) at ``anchor_world``."""
    return anchor_world - rot.rotate(object_rot, np.broadcast_to(anchor_local, anchor_world.shape))


# --------------------------------------------------------------------------- object paths
# Base orientations of held objects (object frame -> world) for a person facing +x.
_R_ACROSS = _ax("z", np.pi / 2)  # local x across the body (left)
_R_GUITAR = rot.multiply(_ax("x", np.radians(20.0)), rot.from_matrix(np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])))


@dataclass
class Context:
    times: np.ndarray
    category: str
    offset: np.ndarray  # template frame offset (construction -> centred)
    left: bool
    right: bool
    rng: np.random.Generator
    size: np.ndarray | None = None
    """Bounding-box extents of the template (metres)."""
    hold_s: tuple[float, float] | None = None
    """When the holding hands are on the object (start, end seconds), set by a primitive whose
    hands reach for it or let it go; None: throughout."""
    contacts: dict[int, grasp.HandContact] | None = None
    """The palms' contacts, set by a primitive that holds the object otherwise than by the
    category's grasp (push: the back face); None: ``grasp.contacts_for`` of the category."""
    supports: tuple[Support, ...] = ()
    """Static boxes of the scene that a primitive puts the object on (a table)."""
    carrier: tuple[np.ndarray, np.ndarray] | None = None
    """Where the palms go instead of onto the object path (pos (T, 3), rot (T, 4)): the hand path of
    a throw, which goes on after the object has left it; None: the object path."""

    def local(self, construction_point) -> np.ndarray:
        return np.asarray(construction_point, dtype=np.float64) + self.offset


def _held_in_front(ctx: Context, plan: BodyPlan, rel: np.ndarray, q: np.ndarray):
    """Object centre at pelvis + rel (pelvis-yaw frame; the person faces +x)."""
    return plan.pelvis + rel, np.broadcast_to(q, (len(ctx.times), 4)).copy()


_FRONT_HOLD: dict[str, tuple[tuple[float, float, float], np.ndarray]] = {
    "wooden_box": ((0.36, 0.0, 0.24), _R_ACROSS),
    "box": ((0.33, 0.0, 0.24), rot.identity()),
    "yoga_ball": ((0.45, 0.0, 0.2), rot.identity()),
    "volleyball": ((0.33, 0.0, 0.2), rot.identity()),
    "sphere": ((0.36, 0.0, 0.2), rot.identity()),
    "cylinder": ((0.33, 0.0, 0.2), rot.identity()),
    "barbell": ((0.33, 0.0, 0.27), _R_ACROSS),
    "camera": ((0.30, 0.0, 0.2), rot.identity()),
    "chair": ((0.45, 0.0, 0.0), rot.identity()),
    # Back against the belly and 5 cm higher than 20 cm out: with the guitar there the strumming
    # arm reaches over the lower bout (its elbow turned up by ``clearance.clear_arms``) instead of
    # through it, and the back, the forearm and the fretting hand all touch it (each within 3 mm).
    "guitar": ((0.13, 0.12, 0.25), _R_GUITAR),
}


def _front_spec(ctx: Context) -> tuple[tuple[float, float, float], np.ndarray]:
    """Where a two-handed hold puts the object's centre (pelvis frame) and how it is turned: the
    category's entry, or, for an object with no template (a user mesh), its longer horizontal axis
    across the body (``mesh_grasp.across_axis``) and its back face 14 cm in front of the pelvis."""
    if ctx.category in _FRONT_HOLD or ctx.size is None:
        return _FRONT_HOLD.get(ctx.category, ((0.35, 0.0, 0.22), rot.identity()))
    from reference_builder.mesh_grasp import across_axis

    a = across_axis(ctx.size)
    depth = float(ctx.size[1 - a])
    return (max(0.33, 0.14 + 0.5 * depth), 0.0, 0.22), (_R_ACROSS if a == 0 else rot.identity())


def _front_hold(ctx: Context, plan: BodyPlan):
    if ctx.left != ctx.right:
        # One hand: palm up under the object at the side of the body (a ball, a box), or a
        # pole-like object upright in front of the holding hand.
        s = 1.0 if ctx.left else -1.0
        spec = grasp.contacts_for(grasp.grasp_spec(ctx.category), ctx.left, ctx.right)
        contact = next(iter(spec.values()))
        q = rot.identity((len(ctx.times),))
        if np.allclose(contact.normal, (0, 0, 1)):
            palm_world = plan.pelvis + np.array([0.28, 0.22 * s, 0.2])
        else:
            palm_world = plan.pelvis + np.array([0.30, 0.18 * s, 0.12])
        return pose_from_anchor(palm_world, ctx.local(contact.point), q), q
    rel, q = _front_spec(ctx)
    return _held_in_front(ctx, plan, np.asarray(rel), q)


def _strum(ctx: Context, plan: BodyPlan):
    return _front_hold(ctx, plan)


def _barbell_lift(ctx: Context, plan: BodyPlan):
    """Barbell front raise: from the hang in front of the thighs to chest height and back."""
    t = ctx.times
    d = t[-1]
    hang = np.array([0.15, 0.0, 0.04])
    top = np.array([0.33, 0.0, 0.27])
    rel = keyframe_path(t, [(0.15 * d, hang), (0.45 * d, top), (0.7 * d, top), (0.95 * d, hang)])
    q_hang = rot.multiply(_ax("y", -np.pi / 2), _R_ACROSS)
    q_top = _R_ACROSS
    s = keyframe_path(
        t, [(0.15 * d, np.array([0.0])), (0.45 * d, np.array([1.0])), (0.7 * d, np.array([1.0])), (0.95 * d, np.array([0.0]))]
    )[:, 0]
    q = rot.slerp(np.broadcast_to(q_hang, (len(t), 4)), np.broadcast_to(q_top, (len(t), 4)), s)
    return plan.pelvis + rel, q


def _lift(ctx: Context, plan: BodyPlan):
    if ctx.category == "barbell":
        return _barbell_lift(ctx, plan)
    t = ctx.times
    d = t[-1]
    rel_top, q = _front_spec(ctx)
    low = np.asarray(rel_top) + np.array([0.02, 0.0, -0.3])
    rel = keyframe_path(t, [(0.15 * d, low), (0.5 * d, np.asarray(rel_top)), (0.75 * d, np.asarray(rel_top)), (0.95 * d, low)])
    return plan.pelvis + rel, np.broadcast_to(q, (len(t), 4)).copy()


def _raise(ctx: Context, plan: BodyPlan):
    """Object from the chest to above the head and back, over the head rather than through it;
    the trunk leans back a little while the object is up."""
    t = ctx.times
    d = t[-1]
    rel_chest, q = _front_spec(ctx)
    chest = np.asarray(rel_chest, dtype=float)
    high_front = np.array([0.29, 0.0, 0.89])
    over = np.array([0.0, 0.0, 0.98])
    keys = [(0.1 * d, chest), (0.3 * d, high_front), (0.42 * d, over), (0.62 * d, over), (0.74 * d, high_front), (0.92 * d, chest)]
    rel = keyframe_path(t, keys)
    plan.lean_rad[:] = (
        -np.radians(8.0)
        * keyframe_path(
            t, [(0.2 * d, np.array([0.0])), (0.42 * d, np.array([1.0])), (0.62 * d, np.array([1.0])), (0.84 * d, np.array([0.0]))]
        )[:, 0]
    )
    return plan.pelvis + rel, np.broadcast_to(q, (len(t), 4)).copy()


def _speak(ctx: Context, plan: BodyPlan):
    """Microphone head in front of the mouth, tilted towards it; a gentle bob while speaking."""
    t = ctx.times
    d = t[-1]
    q = np.broadcast_to(_ax("y", -np.radians(35.0)), (len(t), 4)).copy()
    mouth = np.array([0.17, -0.01, 0.59])
    rest = np.array([0.28, -0.14, 0.38])
    s = keyframe_path(t, [(0.05 * d, np.array([0.0])), (0.3 * d, np.array([1.0]))])[:, 0]
    rel = rest + s[:, None] * (mouth - rest) + np.array([0, 0, 0.008]) * np.sin(2 * np.pi * 1.5 * t)[:, None]
    head = ctx.local((0.0, 0.0, 0.11))
    plan.head_pitch_rad[:] = 0.05 * np.sin(2 * np.pi * 0.7 * t)
    return pose_from_anchor(plan.pelvis + rel, head, q), q


def _wave(ctx: Context, plan: BodyPlan):
    """Pole held up in the hand, swung side to side about the forward axis."""
    t = ctx.times
    s = 1.0 if ctx.left and not ctx.right else -1.0
    hand = plan.pelvis + np.array([0.28, 0.2 * s, 0.36])
    angle = np.radians(22.0) * np.sin(2 * np.pi * 0.8 * t) * min_jerk(t / 0.6)[:] + np.radians(8.0) * -s
    q = _ax("x", angle)  # cloth (local +x) ahead of the hand, so the fingers wrap the pole pointing forward
    contact = next(iter(grasp.contacts_for(grasp.grasp_spec(ctx.category), ctx.left, ctx.right).values()))
    return pose_from_anchor(hand, ctx.local(contact.point), q), q


def _walk_hold(ctx: Context, plan: BodyPlan):
    if ctx.category == "umbrella" or (ctx.left != ctx.right and ctx.category in ("flag", "microphone", "mop")):
        s = 1.0 if ctx.left and not ctx.right else -1.0
        q = rot.identity((len(ctx.times),))
        carried = gaussian_filter1d(plan.pelvis, sigma=CARRY_SMOOTH_S * FPS, axis=0, mode="nearest")
        hand = carried + np.array([0.27, 0.17 * s, 0.2])
        contact = next(iter(grasp.contacts_for(grasp.grasp_spec(ctx.category), ctx.left, ctx.right).values()))
        return pose_from_anchor(hand, ctx.local(contact.point), q), q
    return _front_hold(ctx, plan)


def _mop(ctx: Context, plan: BodyPlan):
    """Mop head sliding side to side on the floor in front; the pole pivots near the chest."""
    t = ctx.times
    head = np.zeros((len(t), 3))
    head[:, 0] = plan.pelvis[:, 0] + 0.55
    head[:, 1] = 0.22 * np.sin(2 * np.pi * 0.6 * t) * min_jerk(t / 0.8)
    pivot = plan.pelvis + np.array([0.12, -0.02, 0.48])
    axis = pivot - head
    q_tilt = rot.between_vectors(np.broadcast_to([0.0, 0.0, 1.0], axis.shape), axis)
    q = q_tilt
    plan.lean_rad[:] = np.radians(14.0)
    plan.pelvis[:, 2] -= 0.03
    base = ctx.local((0.0, 0.0, 0.0))
    return pose_from_anchor(head, base, q), q


def _photo(ctx: Context, plan: BodyPlan):
    t = ctx.times
    d = t[-1]
    chest = np.array([0.30, 0.0, 0.2])
    eye = np.array([0.20, 0.0, 0.64])
    rel = keyframe_path(t, [(0.1 * d, chest), (0.4 * d, eye), (0.75 * d, eye), (0.95 * d, chest)])
    return plan.pelvis + rel, rot.identity((len(t),))


def _sit_support(ctx: Context, plan: BodyPlan):
    return None


PUSH_HAND_HEIGHT_M = 1.0
"""Preferred height of the pushing hands above the floor (lower on a lower object)."""


def push_contacts(size_m, offset) -> dict[int, grasp.HandContact]:
    """Palms pressed on the back face (local -x) of an object pushed along +x, fingers up, 40 cm
    apart at most, at :data:`PUSH_HAND_HEIGHT_M` or 5 cm below the top of a lower object."""
    size = np.asarray(size_m, dtype=float)
    half = 0.5 * size
    z = float(np.clip(PUSH_HAND_HEIGHT_M - half[2], -half[2] + 0.03, half[2] - 0.05))
    y = float(min(0.2, max(half[1] - 0.03, 0.0)))
    out = {}
    for side, sy in ((0, y), (1, -y)):
        p = np.array([-half[0], sy, z]) - np.asarray(offset, dtype=float)
        out[side] = grasp.HandContact(tuple(p), (1.0, 0.0, 0.0), (0.0, 0.0, 1.0), press_m=grasp.PALM_PRESS_M)
    return out


PUSH_KNEE_CLEARANCE_M = 0.2
"""Least distance from the standing knees to the back face of a pushed object: a walking knee
swings forward of its standing place by about this much."""


def _slide_along_walk(plan: BodyPlan, crouch, spot: np.ndarray, n: int, lean_rad):
    """Push and pull: the walking ``plan`` crouched for the grasp (pelvis moved and lowered, the
    hips taking ``HIP_SHARE`` of the pitch, the trunk at ``lean_rad``, no arm swing), and the
    object's (n, 3) positions and rotations sliding on the floor at ``spot`` along the walk."""
    walk_x = plan.pelvis[:, 0].copy()
    plan.pelvis[:, 0] += crouch.pelvis[0]
    plan.pelvis[:, 2] += crouch.pelvis[2] - STAND_PELVIS_Z
    plan.lean_rad[:] = lean_rad
    plan.hip_pitch_rad = np.full(n, HIP_SHARE * crouch.pitch_rad)
    plan.arm_swing_rad[:] = 0.0
    pos = np.zeros((n, 3))
    pos[:, 0] = walk_x + spot[0]
    pos[:, 2] = spot[2]
    return pos, rot.identity((n,))


def _push(ctx: Context, plan: BodyPlan):
    """The object slides on the floor (resting on it, unrotated) ahead of the walking person, palms
    on its back face (:func:`push_contacts`); the pelvis height and trunk pitch come from
    :func:`crouch_for_reach` for those palms (a low box is pushed bent over, a cart upright), and
    the object is as near as the walking knees allow."""
    size = np.asarray(ctx.size if ctx.size is not None else (0.3, 0.3, 0.3), dtype=float)
    n = len(ctx.times)
    contacts = {k: v for k, v in push_contacts(size, ctx.offset).items() if (ctx.left, ctx.right)[k]}
    ctx.contacts = contacts
    spot, crouch = floor_spot(size, rot.identity(), contacts, ctx.offset, clearance_m=PUSH_KNEE_CLEARANCE_M)
    return _slide_along_walk(plan, crouch, spot, n, plan.lean_rad + (1 - HIP_SHARE) * crouch.pitch_rad)


ARM_LENGTH_M = float(np.linalg.norm(REST_OFFSETS[18]) + np.linalg.norm(REST_OFFSETS[20]))
"""Shoulder to wrist with the arm straight (0.51 m)."""
REACH_SHARE = 0.96
"""A wrist target counts as reachable within this share of :data:`ARM_LENGTH_M` from the shoulder."""
KNEE_CLEARANCE_M = 0.08
"""Least distance from the knee joints, forward, to the back face of an object on the floor."""
_CROUCH_Z_M = np.linspace(STAND_PELVIS_Z, 0.45, 25)
_CROUCH_PITCH_RAD = np.radians(np.linspace(0.0, 90.0, 37))
HIP_SHARE = 0.55
"""Share of a crouch's forward trunk pitch taken at the hips (the pelvis tilts); the spine bends the rest."""
NEAR_WEIGHT_PER_M = 0.5
"""Crouch cost per metre of distance to an object on the floor: a nearer spot wins a near tie."""
HIPS_BACK_M = 0.12
"""How far the pelvis moves back at a full forward pitch (the counterweight of a bending trunk)."""


@dataclass(frozen=True)
class Crouch:
    pelvis: np.ndarray
    """Pelvis position (3,), the person's feet at their standing footprint."""
    pitch_rad: float
    """Forward trunk pitch: :data:`HIP_SHARE` of it at the hips, the rest as spine lean."""
    knee_x_m: float
    """Forwardmost knee joint (x) in this pose."""
    reach_m: float
    """Largest shoulder-to-wrist-target distance."""
    cost: float
    """How far the pose is from standing upright (0; 2 at the deepest squat fully bent)."""

    @property
    def reachable(self) -> bool:
        return self.reach_m <= REACH_SHARE * ARM_LENGTH_M


def _crouch_grid():
    """Every (pelvis height, trunk pitch) of the search grid: pelvis positions, pitches, shoulders
    (N, 2, 3) and forwardmost knee x (N,), by the same trunk and leg model as :func:`compose`."""
    from zerohoi_env.skeleton import forward_kinematics

    z, pitch = (a.ravel() for a in np.meshgrid(_CROUCH_Z_M, _CROUCH_PITCH_RAD, indexing="ij"))
    n = len(z)
    pelvis = np.stack([-HIPS_BACK_M * np.sin(np.minimum(pitch, np.pi / 2)), np.zeros(n), z], axis=-1)
    feet = np.broadcast_to(FOOT_REST, (n, 2, 3)).copy()
    plan = BodyPlan(np.zeros(n), pelvis, (1 - HIP_SHARE) * pitch, feet, np.zeros((n, 2)), np.zeros(n), HIP_SHARE * pitch)
    joints, _ = forward_kinematics(*compose(plan, {}))
    return pelvis, pitch, joints[:, [16, 17]], joints[:, [4, 5], 0].max(axis=1)


_GRID: list = []


def crouch_for_reach(wrist_targets_m: np.ndarray, hands: tuple[int, ...]) -> Crouch:
    """IK on the pelvis height and trunk pitch: the highest, most upright standing-footprint pose
    whose shoulders reach the wrist targets (``wrist_targets_m`` (2, 3), rows for ``hands``), by a
    search over a grid of pelvis heights (standing down to a 0.45 m squat) and forward trunk
    pitches (0 to 90 degrees) that weighs squatting and bending equally; the nearest miss when
    none reaches."""
    if not _GRID:
        _GRID.append(_crouch_grid())
    pelvis, pitch, shoulders, knee_x = _GRID[0]
    idx = list(hands)
    dist = np.linalg.norm(shoulders[:, idx] - np.asarray(wrist_targets_m)[idx][None], axis=-1).max(axis=1)
    cost = ((STAND_PELVIS_Z - pelvis[:, 2]) / 0.45) ** 2 + (pitch / np.radians(90.0)) ** 2
    ok = dist <= REACH_SHARE * ARM_LENGTH_M
    i = int(np.argmin(np.where(ok, cost, np.inf))) if ok.any() else int(np.argmin(dist))
    return Crouch(pelvis[i].copy(), float(pitch[i]), float(knee_x[i]), float(dist[i]), float(cost[i]))


def _wrists_for(object_pos: np.ndarray, q: np.ndarray, contacts: dict[int, grasp.HandContact], offset) -> np.ndarray:
    """(2, 3) wrist positions that put the palms on ``contacts`` of an object at one pose."""
    out = np.zeros((2, 3))
    for side, c in contacts.items():
        point, normal, finger = grasp.palm_targets(object_pos[None], q[None], c, offset)
        out[side] = grasp.wrist_pose_for_palm(point, normal, finger, side)[0][0]
    return out


def _turned_corners(size_m, q: np.ndarray) -> np.ndarray:
    """(8, 3) corners of a box of extents ``size_m`` about its centre, turned by ``q``."""
    corners = np.array(np.meshgrid(*[[-0.5, 0.5]] * 3)).reshape(3, -1).T * np.asarray(size_m, dtype=float)
    return rot.rotate(np.broadcast_to(q, (8, 4)), corners)


def floor_spot(
    size_m, q: np.ndarray, contacts: dict[int, grasp.HandContact], offset, clearance_m: float = KNEE_CLEARANCE_M
) -> tuple[np.ndarray, Crouch]:
    """Where an object rests on the floor in front (its centre, its lowest point on the floor) and
    the crouch that reaches it: of the spots from 0.2 to 0.9 m ahead whose back face clears the
    knees by ``clearance_m`` and whose grasp the shoulders reach, the one with the most upright
    crouch (a nearer one on a tie: :data:`NEAR_WEIGHT_PER_M`); else the nearest miss."""
    turned = _turned_corners(size_m, q)
    back = float(-turned[:, 0].min())
    best, miss = None, None
    for x in np.arange(0.2, 0.9, 0.02):
        pos = np.array([x, 0.0, -float(turned[:, 2].min())])
        crouch = crouch_for_reach(_wrists_for(pos, q, contacts, offset), tuple(contacts))
        if crouch.reachable and x - back >= crouch.knee_x_m + clearance_m:
            score = crouch.cost + NEAR_WEIGHT_PER_M * x
            if best is None or score < best[0]:
                best = (score, pos, crouch)
        elif miss is None or crouch.reach_m < miss[1].reach_m:
            miss = (pos, crouch)
    return (best[1], best[2]) if best is not None else miss


FLOOR_REACH_SHARE = 0.25
"""Share of a floor lift's duration after which the hands are on the object (the crouch is done)."""


def floor_lift(ctx: Context, plan: BodyPlan, top_rel: np.ndarray, q_top: np.ndarray, reach_s: float = 0.35, down: bool = False, spot=None):
    """ "From the floor": the object rests on the floor in front (:func:`floor_spot`), the person
    crouches (pelvis down and back, hips and spine bent, by :func:`crouch_for_reach`) until the
    palms are on its grasp points, and it rises to the held pose ``top_rel`` (pelvis frame) while the
    body straightens.

    The crouch eases in over the first quarter of the duration (the arms reach for the grasp), holds
    until ``reach_s`` of it, and eases out by 70 %; the object rests until ``reach_s``, then rises
    with a minimum-jerk profile. ``down``: the same timeline run backwards (put down: from the held
    pose to the floor, then the hands let go and the person stands up). ``spot``: (object centre,
    crouch) where it rests instead of :func:`floor_spot`'s (a table: :func:`table_spot`). Returns the
    object path; ``plan`` is changed in place."""
    d = ctx.times[-1]
    t = d - ctx.times if down else ctx.times
    n = len(t)
    q = np.broadcast_to(q_top, (n, 4)).copy()
    if spot is None:
        contacts = grasp.contacts_for(grasp.grasp_spec(ctx.category), ctx.left, ctx.right)
        spot = floor_spot(ctx.size if ctx.size is not None else (0.3, 0.3, 0.3), q_top, contacts, ctx.offset)
    floor_pos, crouch = spot
    reached_s = FLOOR_REACH_SHARE * d
    bend = keyframe_path(
        t, [(0.0, np.array([0.0])), (reached_s, np.array([1.0])), (reach_s * d, np.array([1.0])), (0.7 * d, np.array([0.0]))]
    )[:, 0]
    ctx.hold_s = (0.0, d - reached_s) if down else (reached_s, d)
    plan.pelvis[:, 0] += crouch.pelvis[0] * bend
    plan.pelvis[:, 2] += (crouch.pelvis[2] - STAND_PELVIS_Z) * bend
    plan.lean_rad[:] = plan.lean_rad + (1 - HIP_SHARE) * crouch.pitch_rad * bend
    plan.hip_pitch_rad = HIP_SHARE * crouch.pitch_rad * bend
    top_world = plan.pelvis + np.asarray(top_rel)
    rise = keyframe_path(t, [(reach_s * d, np.array([0.0])), (0.75 * d, np.array([1.0]))])[:, 0]
    pos = floor_pos[None] + rise[:, None] * (top_world - floor_pos[None])
    return pos, q


TABLE_HALF_SIZE_M = (0.3, 0.5, 0.365)
"""A table 0.6 m deep, 1 m wide and 0.73 m high (a dining table's height)."""
TABLE_GAP_M = 0.25
"""From the standing pelvis to the table's near edge: the belly (about 15 cm ahead) clears it."""
TABLE_INSET_M = 0.05
"""How far past the near edge the object's back face is set down."""


def table_spot(ctx: Context, q: np.ndarray, contacts: dict[int, grasp.HandContact]) -> tuple[Support, np.ndarray, Crouch]:
    """The table in front (:data:`TABLE_HALF_SIZE_M`, its near edge :data:`TABLE_GAP_M` ahead of
    the pelvis), where the object rests on it (its back face :data:`TABLE_INSET_M` past the edge,
    its lowest point on the top) and the lean that reaches it (:func:`crouch_for_reach`)."""
    turned = _turned_corners(ctx.size if ctx.size is not None else (0.3, 0.3, 0.3), q)
    hx, hy, hz = TABLE_HALF_SIZE_M
    table = Support("table", (TABLE_GAP_M + hx, 0.0, hz), TABLE_HALF_SIZE_M)
    pos = np.array([TABLE_GAP_M + TABLE_INSET_M - float(turned[:, 0].min()), 0.0, table.top_m - float(turned[:, 2].min())])
    return table, pos, crouch_for_reach(_wrists_for(pos, q, contacts, ctx.offset), tuple(contacts))


def _put_down_on_table(ctx: Context, plan: BodyPlan):
    """Put down onto a table: :func:`floor_lift`'s put down, ending on :func:`table_spot`'s table,
    which the task's scene holds (``ctx.supports``)."""
    rel, q = _front_spec(ctx)
    contacts = grasp.contacts_for(grasp.grasp_spec(ctx.category), ctx.left, ctx.right)
    table, spot, crouch = table_spot(ctx, q, contacts)
    ctx.supports = (table,)
    pos, rot_path = floor_lift(ctx, plan, np.asarray(rel, dtype=float), q, down=True, spot=(spot, crouch))
    # Hanging free, an arm swings down through the table top: the letting-go hands first draw back
    # over it to 10 cm behind its near edge and 10 cm up, while the arms blend to hanging (REACH_BLEND_S).
    back = float(spot[0] - table.bounds_m[0][0]) + 0.10
    out = min_jerk((ctx.times - ctx.hold_s[1]) / (0.5 * REACH_BLEND_S))[:, None]
    ctx.carrier = (pos + out * np.array([-back, 0.0, 0.10]), rot_path)
    return pos, rot_path


def _lift_from_floor(ctx: Context, plan: BodyPlan):
    rel, q = _front_spec(ctx)
    return floor_lift(ctx, plan, np.asarray(rel, dtype=float), q)


def _put_down(ctx: Context, plan: BodyPlan):
    rel, q = _front_spec(ctx)
    return floor_lift(ctx, plan, np.asarray(rel, dtype=float), q, down=True)


def _pull(ctx: Context, plan: BodyPlan):
    """The person walks backwards (the ``pull`` body plan) holding the object by its grasp points
    (a box by its sides), or, where those are out of reach from a standing footprint (a chair's
    side grasp is at its legs), by the near face where a push puts the palms; it slides on the floor
    after them, as near as the knees allow, with the pelvis height and trunk pitch of
    :func:`crouch_for_reach` for that grasp."""
    size = np.asarray(ctx.size if ctx.size is not None else (0.3, 0.3, 0.3), dtype=float)
    n = len(ctx.times)
    contacts = grasp.contacts_for(grasp.grasp_spec(ctx.category), ctx.left, ctx.right)
    spot, crouch = floor_spot(size, rot.identity(), contacts, ctx.offset, clearance_m=PUSH_KNEE_CLEARANCE_M)
    if not crouch.reachable:
        contacts = {k: v for k, v in push_contacts(size, ctx.offset).items() if (ctx.left, ctx.right)[k]}
        spot, crouch = floor_spot(size, rot.identity(), contacts, ctx.offset, clearance_m=PUSH_KNEE_CLEARANCE_M)
    ctx.contacts = contacts
    return _slide_along_walk(plan, crouch, spot, n, (1 - HIP_SHARE) * crouch.pitch_rad)


def side_grip(spec: grasp.GraspSpec, left: bool, right: bool) -> dict[int, grasp.HandContact]:
    """One hand around the side of a vessel: that hand's contact of the two-handed side hold, when
    the category has one; otherwise its usual grasp (:func:`grasp.contacts_for`)."""
    if left != right:
        own = spec.left if left else spec.right
        if own is not None:
            return {0 if left else 1: own}
    return grasp.contacts_for(spec, left, right)


DRINK_TILT_DEG = 110.0
"""How far a drinking vessel turns from upright at the mouth (its bottom up and forward)."""
MOUTH_FROM_PELVIS_M = np.array([0.12, 0.0, 0.6])
"""The mouth, in front of the face, from the standing pelvis."""


def _drink(ctx: Context, plan: BodyPlan):
    """Drink: a vessel held upright at the side of the body is brought up until its top rim is at
    the mouth and tilted :data:`DRINK_TILT_DEG` about the side axis (bottom up and forward), held
    while the head tips back, then lowered again. The hand holds it by its side (the category's
    side grasp of that hand, else its one-hand grasp)."""
    t = ctx.times
    d = t[-1]
    s = 1.0 if ctx.left and not ctx.right else -1.0
    size = np.asarray(ctx.size if ctx.size is not None else (0.1, 0.1, 0.2), dtype=float)
    rim = np.array([0.0, 0.0, 0.5 * size[2]])  # top centre, centred frame
    up = keyframe_path(
        t, [(0.15 * d, np.array([0.0])), (0.45 * d, np.array([1.0])), (0.75 * d, np.array([1.0])), (0.95 * d, np.array([0.0]))]
    )[:, 0]
    q = _ax("y", -np.radians(DRINK_TILT_DEG) * up)
    side = np.array([0.30, 0.2 * s, 0.05 + 0.5 * size[2]])
    rim_rel = side + up[:, None] * (MOUTH_FROM_PELVIS_M - side)
    plan.head_pitch_rad[:] = -np.radians(15.0) * up
    ctx.contacts = side_grip(grasp.grasp_spec(ctx.category), ctx.left, ctx.right)
    return pose_from_anchor(plan.pelvis + rim_rel, rim, q), q


def _raise_from_floor(ctx: Context, plan: BodyPlan):
    """From the floor to the chest (first half), then overhead (the raise path, time-shifted)."""
    t = ctx.times
    d = t[-1]
    rel, q = _front_spec(ctx)
    pos_floor, _ = floor_lift(ctx, plan, np.asarray(rel, dtype=float), q, reach_s=0.25)
    high_front = np.array([0.29, 0.0, 0.89])
    over = np.array([0.0, 0.0, 0.98])
    chest = np.asarray(rel, dtype=float)
    up = keyframe_path(t, [(0.55 * d, chest), (0.7 * d, high_front), (0.8 * d, over)])
    pos = np.where((t >= 0.55 * d)[:, None], plan.pelvis + up, pos_floor)
    return pos, np.broadcast_to(q, (len(t), 4)).copy()


GRAVITY_M_S2 = 9.81
ROLL_TIME_S = 0.8
"""Time constant of a rolling object's exponential slow-down on the floor."""


def free_flight(t: np.ndarray, start_pos: np.ndarray, start_vel: np.ndarray, rest_z_m: float) -> np.ndarray:
    """(T, 3) positions of an object let go at t = 0 (earlier rows: ``start_pos``): a ballistic arc
    until its centre comes down to ``rest_z_m`` (it rests on the floor), then a roll along the
    landing velocity's horizontal part, slowing down exponentially (:data:`ROLL_TIME_S`)."""
    tt = np.clip(t, 0.0, None)
    vz = float(start_vel[2])
    drop = float(start_pos[2] - rest_z_m)
    t_land = (vz + np.sqrt(max(vz**2 + 2 * GRAVITY_M_S2 * max(drop, 0.0), 0.0))) / GRAVITY_M_S2
    fly = np.minimum(tt, t_land)
    pos = start_pos + fly[:, None] * start_vel
    pos[:, 2] -= 0.5 * GRAVITY_M_S2 * fly**2
    roll = np.clip(tt - t_land, 0.0, None)
    travel = ROLL_TIME_S * (1.0 - np.exp(-roll / ROLL_TIME_S))
    pos[:, :2] += travel[:, None] * np.asarray(start_vel[:2])[None]
    pos[tt >= t_land, 2] = rest_z_m
    return pos


def rolling_rotation(path: np.ndarray, radius_m: float) -> np.ndarray:
    """(T, 4) rotations of a ball of ``radius_m`` rolling without slipping along ``path`` (T, 3) on
    the floor: each step turns it about the horizontal axis across the step by distance / radius."""
    step = np.diff(path[:, :2], axis=0, prepend=path[:1, :2])
    axis = np.stack([-step[:, 1], step[:, 0], np.zeros(len(step))], axis=-1)
    dq = rot.from_axis_angle(axis / max(radius_m, 1e-3))
    q = rot.identity((len(path),))
    for i in range(1, len(path)):
        q[i] = rot.multiply(dq[i], q[i - 1])
    return rot.normalize(q)


THROW_RELEASE_DEG = -15.0
"""Arm angle from the vertical (behind negative) at which a throw lets go: the arc's tangent then
points 15 degrees above the horizon."""


def _throw(ctx: Context, plan: BodyPlan):
    """Overhead throw: the object goes from the chest to a wind-up behind the head, then swings
    forward on an arc about the shoulders (two hands) or the throwing shoulder (one hand) with a
    minimum-jerk angle; it leaves the hands at :data:`THROW_RELEASE_DEG` with the arc's velocity and
    flies (:func:`free_flight`), while the hands follow through down in front. The object turns with
    the arc so the palms stay behind it."""
    t = ctx.times
    d = t[-1]
    n = len(t)
    one = ctx.left != ctx.right
    s = 1.0 if ctx.left else -1.0
    contacts = grasp.contacts_for(grasp.grasp_spec(ctx.category), ctx.left, ctx.right)
    grip_m = max(float(np.linalg.norm(c.palm_point() + ctx.offset)) for c in contacts.values())
    pivot = np.array([-0.03, 0.17 * s if one else 0.0, 0.45])
    radius = 0.42 + grip_m
    start_deg, end_deg = -70.0, 100.0
    t0, t1 = 0.35 * d, 0.35 * d + 0.45
    u = (t - t0) / (t1 - t0)
    theta = np.radians(start_deg + (end_deg - start_deg) * min_jerk(u))
    # Before the swing the object comes up from the chest to the wind-up.
    chest, _ = _front_spec(ctx)
    wind = pivot + radius * np.array([np.sin(np.radians(start_deg)), 0.0, np.cos(np.radians(start_deg))])
    arc = pivot + radius * np.stack([np.sin(theta), np.zeros(n), np.cos(theta)], axis=-1)
    lift = keyframe_path(t, [(0.05 * d, np.asarray(chest, dtype=float)), (t0, wind)])
    rel = np.where((t < t0)[:, None], lift, arc)
    tilt = np.where(t < t0, np.radians(start_deg) * min_jerk((t - 0.05 * d) / (t0 - 0.05 * d)), theta)
    _, q0 = _front_spec(ctx)
    q = rot.multiply(_ax("y", tilt), np.broadcast_to(q0, (n, 4)))
    carrier = (plan.pelvis + rel, q)
    release = int(np.argmax((t >= t0) & (theta >= np.radians(THROW_RELEASE_DEG))))
    ctx.hold_s = (0.0, float(t[release]))
    ctx.carrier = carrier
    dtheta = np.gradient(theta, t)[release]
    vel = radius * dtheta * np.array([np.cos(theta[release]), 0.0, -np.sin(theta[release])])
    size = np.asarray(ctx.size if ctx.size is not None else (0.2, 0.2, 0.2), dtype=float)
    pos = carrier[0].copy()
    after = t >= t[release]
    pos[after] = free_flight(t[after] - t[release], carrier[0][release], vel, 0.5 * float(size[2]))
    q_obj = q.copy()
    q_obj[after] = q[release]
    plan.lean_rad[:] = np.radians(10.0) * np.sin(np.clip(theta, 0.0, np.pi / 2)) * (t >= t0) - np.radians(6.0) * (t < t0) * min_jerk(
        (t - 0.05 * d) / (t0 - 0.05 * d)
    )
    return pos, q_obj


KICK_FOOT = 1
"""The kicking foot (right); the left one stands."""
TOE_AHEAD_M = 0.14
"""How far in front of the ankle joint the toe cap strikes."""
KICK_ARC_PER_M2 = 0.8
"""Curvature of the kicking ankle's path (height gain per squared metre from the strike point):
the heel comes up about 0.3 m behind, the follow-through about 0.1 m."""


def _kick(ctx: Context, plan: BodyPlan):
    """Kick: the object rests on the floor in front of the kicking foot; that ankle swings back,
    then forward on a low arc through the object (its x by minimum jerk, its height a parabola
    lowest where the toe meets the object) to a follow-through and back down; the pelvis shifts over
    the standing foot. The object is still until the toe reaches it, then leaves at 1.3 times the
    foot's speed and rolls (:func:`free_flight`, :func:`rolling_rotation`)."""
    t = ctx.times
    d = t[-1]
    n = len(t)
    size = np.asarray(ctx.size if ctx.size is not None else (0.2, 0.2, 0.2), dtype=float)
    half = 0.5 * size
    foot0 = FOOT_REST[KICK_FOOT].copy()
    hit_x = foot0[0] + 0.28
    ball = np.array([hit_x + TOE_AHEAD_M + half[0], foot0[1], half[2]])
    t0, t1 = 0.3 * d, 0.3 * d + 0.55
    back_x, through_x = foot0[0] - 0.3, hit_x + 0.35
    u = (t - t0) / (t1 - t0)
    x = back_x + (through_x - back_x) * min_jerk(u)
    low_z = ANKLE_HEIGHT_M + 0.025
    arc_z = low_z + KICK_ARC_PER_M2 * (x - hit_x) ** 2
    wind = keyframe_path(t, [(0.1 * d, foot0), (t0, np.array([back_x, foot0[1], low_z + KICK_ARC_PER_M2 * (back_x - hit_x) ** 2]))])
    settle = keyframe_path(
        t, [(t1, np.array([through_x, foot0[1], low_z + KICK_ARC_PER_M2 * (through_x - hit_x) ** 2])), (t1 + 0.5, foot0)]
    )
    swing = np.stack([x, np.full(n, foot0[1]), arc_z], axis=-1)
    plan.feet[:, KICK_FOOT] = np.where((t < t0)[:, None], wind, np.where((t <= t1)[:, None], swing, settle))
    # Weight over the standing foot, a slight lean back through the kick.
    shift = keyframe_path(t, [(0.0, np.array([0.0])), (0.25 * d, np.array([1.0])), (t1 + 0.3, np.array([1.0])), (d, np.array([0.0]))])[:, 0]
    plan.pelvis[:, 1] += 0.07 * shift * (1.0 if KICK_FOOT == 1 else -1.0)
    plan.pelvis[:, 2] -= 0.04 * shift
    plan.lean_rad[:] -= np.radians(6.0) * shift
    hit = int(np.argmax((t >= t0) & (x >= hit_x)))
    foot_speed = float(np.gradient(x, t)[hit])
    pos = np.broadcast_to(ball, (n, 3)).copy()
    after = t >= t[hit]
    pos[after] = free_flight(t[after] - t[hit], ball, np.array([1.3 * foot_speed, 0.0, 0.0]), float(half[2]))
    return pos, rolling_rotation(pos, float(half[2]))


PrimitiveFn = Callable[[Context, BodyPlan], tuple[np.ndarray, np.ndarray] | None]

PRIMITIVES: dict[str, tuple[str, PrimitiveFn, float]] = {
    # name: (body plan, object path, default duration in seconds)
    "stand_hold": ("stand", _front_hold, 3.0),
    "walk_hold": ("walk", _walk_hold, 4.0),
    "carry": ("walk", _front_hold, 4.0),
    "sit_down": ("sit", _sit_support, 3.5),
    "stand_up": ("rise", _sit_support, 3.5),
    "lift": ("stand", _lift, 3.5),
    "raise_overhead": ("stand", _raise, 4.0),
    "strum_guitar": ("stand", _strum, 3.0),
    "speak_microphone": ("stand", _speak, 3.0),
    "mop": ("stand", _mop, 3.5),
    "wave_flag": ("stand", _wave, 3.0),
    "take_photo": ("stand", _photo, 3.5),
    "push": ("push", _push, 4.0),
    "lift_from_floor": ("stand", _lift_from_floor, 4.0),
    "raise_from_floor": ("stand", _raise_from_floor, 5.0),
    "put_down": ("stand", _put_down, 4.0),
    "put_down_on_table": ("stand", _put_down_on_table, 4.0),
    "pull": ("pull", _pull, 4.0),
    "drink": ("stand", _drink, 3.5),
    "throw": ("stand", _throw, 3.0),
    "kick": ("stand", _kick, 3.0),
}

ACTION_PRIMITIVE: dict[str, str] = {
    "sit": "sit_down",
    "stand_up": "stand_up",
    "raise": "raise_overhead",
    "lift": "lift",
    "play": "strum_guitar",
    "speak": "speak_microphone",
    "mop": "mop",
    "wave": "wave_flag",
    "photo": "take_photo",
    "bounce": "stand_hold",
    "carry": "carry",
    "walk": "walk_hold",
    "hold": "stand_hold",
    "push": "push",
    "throw": "throw",
    "kick": "kick",
    "put_down": "put_down",
    "pull": "pull",
    "drink": "drink",
}
"""The primitive each parsed action maps to (``bounce`` holds: intermittent contact is a failure
case of the paper's tracker, so the suite holds the ball; recorded as a substitute, see
:data:`SUBSTITUTES`)."""
SUBSTITUTES: dict[str, str] = {"bounce": "the ball is held, not bounced (intermittent contact is not supported)"}
FROM_FLOOR: dict[str, str] = {"lift": "lift_from_floor", "hold": "lift_from_floor", "carry": "lift_from_floor", "raise": "raise_from_floor"}
"""The primitive of an action with the ``from_floor`` modifier (the object starts on the floor)."""
ONTO_TABLE: dict[str, str] = {"put_down": "put_down_on_table"}
"""The primitive of an action with the ``onto_table`` modifier (the object ends on a table)."""


def require_seat(name: str, category: str) -> grasp.GraspSpec:
    """The grasp spec of ``category``, which primitive ``name`` (sit_down, stand_up) needs a seat in."""
    spec = grasp.grasp_spec(category)
    if spec.seat is None:
        noun = category.replace("_", " ")
        raise PrimitiveError(
            f"cannot {'sit on' if name.startswith('sit') else 'stand up from'} {'an' if noun[0] in 'aeiou' else 'a'} {noun}: it has no seat; seats: "
            + ", ".join(c for c, g in grasp.GRASPS.items() if g.seat is not None)
        )
    return spec


def sitting_plan(times: np.ndarray, rng: np.random.Generator, seat_top_m: float, seat_x_m: float) -> BodyPlan:
    """Stand, lower onto a seat behind the pelvis with the trunk leaning forward, sit upright."""
    d = times[-1]
    plan = standing_plan(times, rng, sway_m=0.002)
    seated = np.array([seat_x_m, 0.0, seat_top_m + SEAT_DEPTH_BELOW_PELVIS_M])
    start = np.array([0.0, 0.0, STAND_PELVIS_Z])
    plan.pelvis[:] = keyframe_path(times, [(0.15 * d, start), (0.7 * d, seated)])
    plan.lean_rad[:] = keyframe_path(
        times, [(0.15 * d, np.array([0.0])), (0.45 * d, np.array([np.radians(38.0)])), (0.8 * d, np.array([np.radians(8.0)]))]
    )[:, 0]
    return plan


def rising_plan(times: np.ndarray, rng: np.random.Generator, seat_top_m: float, seat_x_m: float) -> BodyPlan:
    """Sit, lean forward over the feet, rise to standing: :func:`sitting_plan` run backwards in
    time (every per-frame target reversed), as standing up retraces sitting down."""
    plan = sitting_plan(times, rng, seat_top_m, seat_x_m)
    targets = [f.name for f in fields(plan) if f.name != "times" and getattr(plan, f.name) is not None]
    return replace(plan, **{name: getattr(plan, name)[::-1].copy() for name in targets})


def generate(
    name: str,
    category: str,
    frame_offset_m,
    size_m,
    left: bool,
    right: bool,
    duration_s: float | None = None,
    seed: int = 0,
    speed_m_s: float = 0.9,
) -> PrimitiveResult:
    """Run primitive ``name`` (see :data:`PRIMITIVES`) for an object of ``category`` whose
    template has the given frame offset and bounding-box size (``mesh.metadata``)."""
    if name not in PRIMITIVES:
        raise PrimitiveError(f"unknown motion primitive {name!r}; primitives: {', '.join(PRIMITIVES)}")
    body, path_fn, default_s = PRIMITIVES[name]
    duration = float(default_s if duration_s is None else duration_s)
    if not 0.5 <= duration <= 30.0:
        raise PrimitiveError(f"duration_s must be within 0.5..30 s, got {duration}")
    rng = np.random.default_rng(seed)
    num = int(round(duration * FPS))
    times = np.arange(num) / FPS
    offset = np.asarray(frame_offset_m, dtype=np.float64)
    size = np.asarray(size_m, dtype=np.float64)
    ctx = Context(times, category, offset, bool(left), bool(right), rng, size)
    params: dict = {"duration_s": duration, "seed": int(seed)}
    if body == "walk":
        plan = walking_plan(times, rng, speed_m_s=speed_m_s)
        params["speed_m_s"] = speed_m_s
    elif body in ("push", "pull"):
        # Pushing walks forwards, pulling backwards, both at half the walking speed.
        sign = 1.0 if body == "push" else -1.0
        plan = walking_plan(times, rng, speed_m_s=0.5 * sign * speed_m_s)
        params["speed_m_s"] = 0.5 * sign * speed_m_s
    elif body in ("sit", "rise"):
        spec = require_seat(name, category)
        seat_top = float(ctx.local(spec.seat)[2] + 0.5 * size[2])
        plan = (sitting_plan if body == "sit" else rising_plan)(times, rng, seat_top_m=seat_top, seat_x_m=-0.30)
        params["seat_height_m"] = seat_top
    else:
        plan = standing_plan(times, rng)
    path = path_fn(ctx, plan)
    palms = {}
    if path is None:
        # A support object (a seat) stands on the floor under the seated pelvis.
        spec = grasp.grasp_spec(category)
        seat_local = ctx.local(spec.seat)
        q = rot.identity((num,))
        seated = 0 if body == "rise" else -1
        seat_world = np.array([plan.pelvis[seated, 0] - 0.03, 0.0, seat_local[2] + 0.5 * size[2]])
        object_pos = pose_from_anchor(np.broadcast_to(seat_world, (num, 3)), seat_local, q)
        object_rot = q
        for side in (0, 1):
            plan.arm_swing_rad[:, side] = 0.0
    else:
        object_pos, object_rot = path
        object_rot = rot.normalize(object_rot)
        held = ctx.contacts if ctx.contacts is not None else grasp.contacts_for(grasp.grasp_spec(category), ctx.left, ctx.right)
        hand_pos, hand_rot = ctx.carrier if ctx.carrier is not None else (object_pos, object_rot)
        for side, contact in held.items():
            point, normal, finger = grasp.palm_targets(hand_pos, rot.normalize(hand_rot), contact, offset)
            if name == "strum_guitar" and side == 1:
                strum = 0.035 * np.sin(2 * np.pi * 2.0 * times)
                point = point + strum[:, None] * rot.rotate(object_rot, np.broadcast_to([0.0, 1.0, 0.0], point.shape))
            palms[side] = (point, normal, finger)
    root, local = compose(plan, palms, reach_weight(times, ctx.hold_s))
    if ctx.hold_s is not None:
        params["hold_s"] = [round(float(x), 4) for x in ctx.hold_s]
    if ctx.supports:
        params["supports"] = [b.as_dict() for b in ctx.supports]
    motion = HOIMotion(
        fps=FPS,
        root_pos=root,
        local_rot=local,
        object_pos=object_pos,
        object_rot=rot.positive_w(object_rot),
        meta={"kind": "motion_prior", "primitive": name},
    )
    return PrimitiveResult(motion, name, params)
