"""Articulated hands: the 30 finger joints, their degrees of freedom, geometry and forward kinematics.

Conventions (on top of :mod:`zerohoi_env.skeleton`'s: metres, z up, wxyz, the zero pose a T-pose
facing +x with the arms out along +-y and the palms down):

* Joint order is SMPL-X/MANO's: index, middle, pinky, ring, thumb, three joints each (``L_Index1``
  the knuckle, ``L_Index3`` the last), the left hand's 15 then the right hand's 15.
* Every finger chain hangs off the **wrist** body (``L_Wrist``/``R_Wrist``), as in SMPL-X where the
  finger roots are children of the wrist: the thumb's base (CMC) sits near the wrist, so it cannot
  be a child of the SMPL ``L_Hand`` point at the middle knuckle. ``L_Middle1`` lies at that point's
  x and y, 5 mm further palmar (the knuckle's joint centre, not its back). In a fingered body the
  ``L_Hand``/``R_Hand`` body carries no geometry.
* ``hand_rot`` (T, 30, 4): each finger joint's rotation relative to its parent (the wrist for the
  ``*1`` joints), wxyz, with every rest frame aligned with the wrist's (MANO's identity rest
  orientations). Identity everywhere is the flat hand of the T-pose; :func:`relaxed_hand_rot` is the
  default when a motion has none.
* ``angles`` (T, 42): the hinge angles of the articulated hand in ``DOF_NAMES`` order, radians.
  Signs: positive flexion curls toward the palm, positive abduction moves a finger toward the
  thumb, positive thumb abduction lifts the thumb palmar away from the index, positive thumb twist
  pronates it (nail turning toward the fingers). Each joint's rotation is the product of its hinge
  rotations in the listed order (intrinsic, first hinge nearest the parent), as MuJoCo composes the
  hinges of one body.
* Geometry: one capsule per finger joint, from the joint to the next joint (the third joint's to the
  fingertip point). ``tip`` points are the centres of the distal capsules' end caps, so a fingertip
  surface lies ``radius`` beyond them. The palm is one box on the wrist body.

All numbers are our own rounded values for an average adult hand (18.3 cm wrist to middle tip,
8.3 cm palm breadth), given for the left hand and mirrored across the x-z plane for the right.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from zerohoi_env import rotations as rot
from zerohoi_env.skeleton import BODY_INDEX, L_WRIST, R_WRIST, REST_OFFSETS

SIDES = ("L", "R")
FINGERS = ("Index", "Middle", "Pinky", "Ring", "Thumb")
JOINTS_PER_FINGER = 3
JOINTS_PER_HAND = len(FINGERS) * JOINTS_PER_FINGER
NUM_FINGER_JOINTS = 2 * JOINTS_PER_HAND
FINGER_JOINT_NAMES: tuple[str, ...] = tuple(f"{s}_{f}{k}" for s in SIDES for f in FINGERS for k in (1, 2, 3))
WRIST_BODIES = (L_WRIST, R_WRIST)
"""The skeleton body each hand's fingers hang off (left, right)."""
DENSITY_KG_M3 = 1000.0
FINGER_ARMATURE_KG_M2 = 0.002
"""Armature of every finger hinge, kg m^2. The phalanges' own inertia (about 1e-5 kg m^2) is far
too small for the body's 1/150 s step at these gains; with this the stiffest hinge (kp 12) has
sqrt(kp / armature) = 77 rad/s, 0.5 rad per step. Other values are untried."""

# Directions in the left wrist frame: fingers along +y, palm normal -z, thumb side +x.
_THUMB_DIR = np.array([0.62, 0.78, -0.02]) / np.linalg.norm([0.62, 0.78, -0.02])
_THUMB_CLOSE = np.array([-0.6, 0.0, -0.8]) - np.dot([-0.6, 0.0, -0.8], _THUMB_DIR) * _THUMB_DIR
_THUMB_CLOSE /= np.linalg.norm(_THUMB_CLOSE)
_THUMB_FLEX_AXIS = np.cross(_THUMB_DIR, _THUMB_CLOSE)  # turns the thumb toward the palm centre
HINGE_AXES_LEFT: dict[str, dict[str, np.ndarray]] = {
    "finger": {"abd": np.array([0.0, 0.0, -1.0]), "flex": np.array([-1.0, 0.0, 0.0])},
    # Palmar abduction about the closing direction lifts the thumb off the palm plane (it turns the
    # thumb toward -flex_axis: +x, -z); the twist is about the thumb's own long axis.
    "thumb": {"abd": _THUMB_CLOSE, "flex": _THUMB_FLEX_AXIS, "twist": _THUMB_DIR},
}
"""Hinge axes (unit, left hand, joint frame = wrist frame at rest) of each DoF kind."""


@dataclass(frozen=True)
class FingerJoint:
    """One row of the hand table (left hand; the right mirrors it)."""

    name: str
    offset_m: tuple[float, float, float]
    """Position relative to the parent joint (the wrist for ``*1``), wrist-frame axes."""
    dofs: tuple[str, ...]
    """Hinge kinds in composition order: "abd", "flex", "twist"."""
    range_deg: tuple[tuple[float, float], ...]
    relaxed_deg: tuple[float, ...]
    kp: float
    """Position gain, N m/rad (every DoF of the joint)."""
    kd: float
    """Velocity gain, N m s/rad."""
    force_limit_nm: float
    radius_m: float
    """Radius of the capsule from this joint to the next (or to the fingertip point)."""


def _finger(
    name: str,
    knuckle: tuple[float, float, float],
    lengths: tuple[float, float, float],
    radii: tuple[float, float, float],
    abd_deg: tuple[float, float],
    relaxed_deg: tuple[float, float, float],
) -> tuple[FingerJoint, ...]:
    mcp = FingerJoint(f"{name}1", knuckle, ("abd", "flex"), (abd_deg, (-20.0, 90.0)), (0.0, relaxed_deg[0]), 8.0, 0.15, 4.0, radii[0])
    pip = FingerJoint(f"{name}2", (0.0, lengths[0], 0.0), ("flex",), ((0.0, 105.0),), (relaxed_deg[1],), 5.0, 0.10, 2.5, radii[1])
    dip = FingerJoint(f"{name}3", (0.0, lengths[1], 0.0), ("flex",), ((-10.0, 85.0),), (relaxed_deg[2],), 3.0, 0.06, 1.5, radii[2])
    return mcp, pip, dip


_THUMB_LENGTHS_M = (0.046, 0.032, 0.019)
HAND_TABLE: tuple[FingerJoint, ...] = (
    # name, knuckle (MCP) position on the wrist, phalanx lengths (the last one to the tip cap's
    # centre), capsule radii, abduction range, relaxed MCP/PIP/DIP flexion.
    *_finger("Index", (0.010, 0.080, -0.012), (0.040, 0.024, 0.016), (0.0100, 0.0090, 0.0080), (-10.0, 25.0), (10.0, 20.0, 10.0)),
    *_finger("Middle", (-0.013, 0.084, -0.012), (0.045, 0.028, 0.018), (0.0105, 0.0095, 0.0085), (-15.0, 15.0), (15.0, 25.0, 12.0)),
    *_finger("Pinky", (-0.053, 0.072, -0.013), (0.033, 0.020, 0.015), (0.0085, 0.0078, 0.0072), (-30.0, 10.0), (22.0, 30.0, 15.0)),
    *_finger("Ring", (-0.034, 0.080, -0.012), (0.042, 0.027, 0.017), (0.0095, 0.0088, 0.0080), (-20.0, 10.0), (18.0, 28.0, 14.0)),
    # Thumb: CMC saddle joint with an opposition twist (3 DoF), MCP and IP flexion (1 each).
    FingerJoint(
        "Thumb1",
        (0.014, 0.016, -0.011),
        ("abd", "flex", "twist"),
        ((-15.0, 70.0), (-20.0, 50.0), (-20.0, 45.0)),
        (20.0, 10.0, 10.0),
        12.0,
        0.20,
        6.0,
        0.0120,
    ),
    FingerJoint("Thumb2", tuple(_THUMB_LENGTHS_M[0] * _THUMB_DIR), ("flex",), ((-10.0, 60.0),), (10.0,), 8.0, 0.15, 4.0, 0.0105),
    FingerJoint("Thumb3", tuple(_THUMB_LENGTHS_M[1] * _THUMB_DIR), ("flex",), ((-20.0, 80.0),), (10.0,), 4.0, 0.08, 2.0, 0.0095),
)
"""The one table of the hand: offsets, DoF, limits, PD gains, force limits and capsule radii.

| joint        | DoF (order)            | range, degrees                        | kp N m/rad | kd   | force N m |
|--------------|------------------------|---------------------------------------|-----------:|-----:|----------:|
| finger MCP   | abduction, flexion     | abd per finger, flex -20..90          | 8          | 0.15 | 4         |
| finger PIP   | flexion                | 0..105                                | 5          | 0.10 | 2.5       |
| finger DIP   | flexion                | -10..85                               | 3          | 0.06 | 1.5       |
| thumb CMC    | abduction, flex, twist | -15..70, -20..50, -20..45             | 12         | 0.20 | 6         |
| thumb MCP    | flexion                | -10..60                               | 8          | 0.15 | 4         |
| thumb IP     | flexion                | -20..80                               | 4          | 0.08 | 2         |
"""
TIP_OFFSETS_LEFT_M = np.array(
    [[0.0, 0.016, 0.0], [0.0, 0.018, 0.0], [0.0, 0.015, 0.0], [0.0, 0.017, 0.0], _THUMB_LENGTHS_M[2] * _THUMB_DIR]
)
"""From each finger's third joint to its fingertip point (the distal capsule's end-cap centre), left hand."""

PALM_BOX_CENTER_LEFT_M = np.array([-0.0205, 0.038, -0.008])
PALM_BOX_HALF_M = np.array([0.0415, 0.042, 0.016])
"""The palm: one box on the wrist body, from the heel of the hand (4 mm behind the wrist) to the
knuckle row, 8.3 cm broad, 3.2 cm thick. Its palm face is 2.4 cm below the wrist axis, so the
flat fingers' undersides (knuckles 1.2 cm down, radius 1 cm) sit 2 mm above the palm plane."""
PALM_FACE_DEPTH_M = float(PALM_BOX_HALF_M[2] - PALM_BOX_CENTER_LEFT_M[2])
PALM_NORMAL_LOCAL = np.array([0.0, 0.0, -1.0])
"""The palm face's outward normal in the wrist frame (the palm box's -z face, both sides)."""
TOUCH_CLEARANCE_M = 0.0045
"""How far a reference's hand stays off a surface it touches (its palms,
:mod:`reference_builder.clearance`, and the phalanges of its shown pose,
:func:`reference_builder.finger_grasp.grasp_reference`): just over half the diagonal of IV's 5 mm
voxel (4.33 mm), the farthest outside the surface a surface-shell voxel centre can lie, so that a
touching hand encloses none (at 4 mm the fingers flat on YogaBallHold's ball still enclosed 6.4 cm^3
a frame). The grip works with the palm on the surface: the fingers close from there and the v2
env's residual base presses the palms back by this much (:mod:`zerohoi_env.sim.feedforward`)."""

FOREARM_TAPER = ((0.10, 0.45, 0.036), (0.45, 0.93, 0.022))
"""Proposed forearm (Elbow body) capsules: (start, end) as fractions of the elbow-to-wrist bone and
the radius in metres. With the wrist straight and the palm laid flat on a surface, the wrist-side
capsule (its last 12 cm) stays within 2.4 mm of that plane (the bone sinks 8 mm toward the elbow),
where today's single 4 cm capsule lies 2.1 cm under the palm face; the elbow-side 3.6 cm capsule
still dips 1.9 cm, so a palm-flat reference needs about 8 degrees of wrist extension to clear it."""

MIRROR = np.diag([1.0, -1.0, 1.0])


def _mirror_axis(axis: np.ndarray, side: int) -> np.ndarray:
    # A rotation axis is a pseudo-vector: reflecting y flips its x and z, keeping angle signs.
    return axis if side == 0 else -MIRROR @ axis


def _build_dofs():
    names, joint, axes, lower, upper, relaxed, kp, kd, limit = [], [], [], [], [], [], [], [], []
    for s, side in enumerate(SIDES):
        for j, row in enumerate(HAND_TABLE):
            kind = "thumb" if row.name.startswith("Thumb") else "finger"
            for d, dof in enumerate(row.dofs):
                names.append(f"{side}_{row.name}_{dof}")
                joint.append(s * JOINTS_PER_HAND + j)
                axes.append(_mirror_axis(HINGE_AXES_LEFT[kind][dof], s))
                lower.append(np.radians(row.range_deg[d][0]))
                upper.append(np.radians(row.range_deg[d][1]))
                relaxed.append(np.radians(row.relaxed_deg[d]))
                kp.append(row.kp)
                kd.append(row.kd)
                limit.append(row.force_limit_nm)
    return (
        tuple(names),
        np.array(joint),
        np.array(axes),
        np.array(lower),
        np.array(upper),
        np.array(relaxed),
        np.array(kp),
        np.array(kd),
        np.array(limit),
    )


(DOF_NAMES, DOF_JOINT, DOF_AXIS, DOF_LOWER_RAD, DOF_UPPER_RAD, RELAXED_ANGLES_RAD, DOF_KP, DOF_KD, DOF_FORCE_LIMIT_NM) = _build_dofs()
"""Per hinge (42 = 2 x 21, ``DOF_NAMES`` order): its finger joint, axis in that joint's frame,
limits, relaxed angle, PD gains and force limit."""
NUM_FINGER_DOFS = len(DOF_NAMES)
DOFS_PER_HAND = NUM_FINGER_DOFS // 2
DOF_KIND = np.array([n.rsplit("_", 1)[1] for n in DOF_NAMES])

FINGER_PARENTS = np.array([-1 if k == 0 else s * JOINTS_PER_HAND + f * 3 + k - 1 for s in range(2) for f in range(5) for k in range(3)])
"""Parent finger joint of each of the 30 (-1: the hand's wrist body)."""
FINGER_SIDE = np.repeat([0, 1], JOINTS_PER_HAND)
FINGER_REST_OFFSETS = np.array([np.array(row.offset_m) @ (MIRROR if s else np.eye(3)) for s in range(2) for row in HAND_TABLE])
TIP_OFFSETS_M = np.concatenate([TIP_OFFSETS_LEFT_M, TIP_OFFSETS_LEFT_M @ MIRROR])
"""(10, 3): fingertip points relative to the third joints, left hand's five then the right's."""
TIP_JOINTS = np.arange(2, NUM_FINGER_JOINTS, 3)
SEGMENT_RADIUS_M = np.array([row.radius_m for _ in range(2) for row in HAND_TABLE])


def _joint_frames() -> tuple[np.ndarray, np.ndarray]:
    """(30, 3, 3) right-handed frames whose first columns are each joint's hinge axes, and DoF counts."""
    frames = np.empty((NUM_FINGER_JOINTS, 3, 3))
    ndof = np.zeros(NUM_FINGER_JOINTS, dtype=int)
    for j in range(NUM_FINGER_JOINTS):
        axes = DOF_AXIS[DOF_JOINT == j]
        ndof[j] = len(axes)
        first = axes[0]
        # Complete with the finger's (or thumb's) long axis, which is orthogonal to every hinge
        # axis but the twist.
        along = (
            np.array([0.0, 1.0, 0.0])
            if FINGERS[(j % JOINTS_PER_HAND) // 3] != "Thumb"
            else _THUMB_DIR @ (MIRROR if j >= JOINTS_PER_HAND else np.eye(3))
        )
        second = axes[1] if len(axes) > 1 else along - np.dot(along, first) * first
        second = second / np.linalg.norm(second)
        frames[j] = np.stack([first, second, np.cross(first, second)], axis=1)
    return frames, ndof


JOINT_FRAMES, JOINT_NUM_DOFS = _joint_frames()


def angles_to_hand_rot(angles: np.ndarray) -> np.ndarray:
    """(T, 42) hinge angles -> (T, 30, 4) local finger rotations (products of the hinge rotations)."""
    angles = np.asarray(angles, dtype=np.float64)
    if angles.ndim != 2 or angles.shape[1] != NUM_FINGER_DOFS:
        raise ValueError(f"angles: expected shape (T, {NUM_FINGER_DOFS}), got {angles.shape}")
    q_dof = rot.from_axis_angle(angles[..., None] * DOF_AXIS)
    out = rot.identity((angles.shape[0], NUM_FINGER_JOINTS))
    for d in range(NUM_FINGER_DOFS):  # DOF_NAMES lists each joint's hinges in composition order
        out[:, DOF_JOINT[d]] = rot.multiply(out[:, DOF_JOINT[d]], q_dof[:, d])
    return out


def hand_rot_to_angles(hand_rot: np.ndarray) -> np.ndarray:
    """(T, 30, 4) local finger rotations -> (T, 42) hinge angles in (-pi, pi].

    Exact for rotations the hinges can make (intrinsic Euler angles about each joint's axes). Any
    other rotation (e.g. a 3-DoF MANO pose) is projected: its components about the joint's unused
    axes are dropped, the 1-DoF joints keep the twist about their hinge axis.
    """
    hand_rot = np.asarray(hand_rot, dtype=np.float64)
    if hand_rot.ndim != 3 or hand_rot.shape[1:] != (NUM_FINGER_JOINTS, 4):
        raise ValueError(f"hand_rot: expected shape (T, {NUM_FINGER_JOINTS}, 4), got {hand_rot.shape}")
    num = hand_rot.shape[0]
    q = rot.normalize(hand_rot)
    local = np.einsum("jki,tjkl,jlm->tjim", JOINT_FRAMES, rot.to_matrix(q), JOINT_FRAMES)
    euler = rot.to_scipy(rot.from_matrix(local).reshape(-1, 4)).as_euler("XYZ").reshape(num, NUM_FINGER_JOINTS, 3)
    # Swing-twist angle about the hinge axis for the 1-DoF joints: the least-squares projection.
    axis0 = JOINT_FRAMES[:, :, 0]
    twist = 2.0 * np.arctan2(np.sum(q[..., 1:] * axis0, axis=-1), q[..., 0])
    twist = np.angle(np.exp(1j * twist))
    angles = np.empty((num, NUM_FINGER_DOFS))
    for j in range(NUM_FINGER_JOINTS):
        dofs = np.flatnonzero(DOF_JOINT == j)
        angles[:, dofs] = twist[:, j, None] if len(dofs) == 1 else euler[:, j, : len(dofs)]
    return angles


def relaxed_hand_rot(num_frames: int = 1) -> np.ndarray:
    """(T, 30, 4) the default slightly curled hands (both sides)."""
    return angles_to_hand_rot(np.tile(RELAXED_ANGLES_RAD, (num_frames, 1)))


def _wrist_arrays(wrist_pos, wrist_rot, hand_rot) -> tuple[np.ndarray, np.ndarray, np.ndarray, bool]:
    wrist_pos = np.asarray(wrist_pos, dtype=np.float64)
    wrist_rot = np.asarray(wrist_rot, dtype=np.float64)
    hand_rot = np.asarray(hand_rot, dtype=np.float64)
    single = wrist_pos.ndim == 2
    if single:
        wrist_pos, wrist_rot, hand_rot = wrist_pos[None], wrist_rot[None], hand_rot[None]
    num = wrist_pos.shape[0]
    for name, arr, shape in (
        ("wrist_pos", wrist_pos, (num, 2, 3)),
        ("wrist_rot", wrist_rot, (num, 2, 4)),
        ("hand_rot", hand_rot, (num, NUM_FINGER_JOINTS, 4)),
    ):
        if arr.shape != shape:
            raise ValueError(f"{name}: expected shape {shape}, got {arr.shape}")
    return wrist_pos, wrist_rot, hand_rot, single


def finger_forward_kinematics(
    wrist_pos: np.ndarray, wrist_rot: np.ndarray, hand_rot: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """World finger joints from the two wrists' world poses and the local finger rotations.

    Args:
        wrist_pos: (T, 2, 3) world positions of ``L_Wrist``, ``R_Wrist`` (skeleton joints 20, 21).
        wrist_rot: (T, 2, 4) their global rotations, wxyz.
        hand_rot: (T, 30, 4) local finger rotations.

    Returns:
        ``(joint_pos (T, 30, 3), joint_rot (T, 30, 4), tip_pos (T, 10, 3))``; unbatched in (no T),
        unbatched out.
    """
    wrist_pos, wrist_rot, hand_rot, single = _wrist_arrays(wrist_pos, wrist_rot, hand_rot)
    num = wrist_pos.shape[0]
    pos = np.empty((num, NUM_FINGER_JOINTS, 3))
    glob = np.empty((num, NUM_FINGER_JOINTS, 4))
    for j in range(NUM_FINGER_JOINTS):  # parents come before children
        p = FINGER_PARENTS[j]
        parent_pos, parent_rot = (wrist_pos[:, FINGER_SIDE[j]], wrist_rot[:, FINGER_SIDE[j]]) if p < 0 else (pos[:, p], glob[:, p])
        pos[:, j] = parent_pos + rot.rotate(parent_rot, FINGER_REST_OFFSETS[j])
        glob[:, j] = rot.multiply(parent_rot, hand_rot[:, j])
    tips = pos[:, TIP_JOINTS] + rot.rotate(glob[:, TIP_JOINTS], TIP_OFFSETS_M)
    if single:
        return pos[0], glob[0], tips[0]
    return pos, glob, tips


def finger_capsules(wrist_pos: np.ndarray, wrist_rot: np.ndarray, hand_rot: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """World finger capsules: end points a, b (T, 30, 3) and radii (30,), one per finger joint."""
    pos, _, tips = finger_forward_kinematics(wrist_pos, wrist_rot, hand_rot)
    nxt = np.concatenate([pos[..., 1:, :], pos[..., :1, :]], axis=-2)
    tip_slot = np.zeros(NUM_FINGER_JOINTS, dtype=bool)
    tip_slot[TIP_JOINTS] = True
    nxt[..., tip_slot, :] = tips
    return pos, nxt, SEGMENT_RADIUS_M


def palm_boxes(wrist_pos: np.ndarray, wrist_rot: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """World palm boxes of both hands: centres (T, 2, 3), rotations (T, 2, 3, 3), half extents (2, 3)."""
    wrist_pos = np.asarray(wrist_pos, dtype=np.float64)
    wrist_rot = np.asarray(wrist_rot, dtype=np.float64)
    centers_local = np.stack([PALM_BOX_CENTER_LEFT_M, MIRROR @ PALM_BOX_CENTER_LEFT_M])
    return wrist_pos + rot.rotate(wrist_rot, centers_local), rot.to_matrix(wrist_rot), np.stack([PALM_BOX_HALF_M] * 2)


def points_in_hands(points: np.ndarray, wrist_pos: np.ndarray, wrist_rot: np.ndarray, hand_rot: np.ndarray) -> np.ndarray:
    """Whether points (T, N, 3) lie inside either articulated hand (palm box or finger capsules) -> (T, N).

    The inside test of "IV@zerohoi-hand-v2" (fingers instead of the v1 finger box)."""
    wrist_pos, wrist_rot, hand_rot, _ = _wrist_arrays(wrist_pos, wrist_rot, hand_rot)
    points = np.asarray(points, dtype=np.float64)
    a, b, radius = finger_capsules(wrist_pos, wrist_rot, hand_rot)
    ab = b - a
    inside = np.zeros(points.shape[:2], dtype=bool)
    for k in range(NUM_FINGER_JOINTS):
        ap = points - a[:, k, None]
        t = np.clip(np.sum(ap * ab[:, k, None], axis=-1) / np.sum(ab[:, k] ** 2, axis=-1)[:, None], 0.0, 1.0)
        inside |= np.linalg.norm(ap - t[..., None] * ab[:, k, None], axis=-1) <= radius[k]
    centers, rotations, half = palm_boxes(wrist_pos, wrist_rot)
    for s in range(2):
        local = np.einsum("tji,tnj->tni", rotations[:, s], points - centers[:, s, None])
        inside |= np.all(np.abs(local) <= half[s], axis=-1)
    return inside


def forearm_capsules(side: str) -> list[tuple[np.ndarray, np.ndarray, float]]:
    """The proposed tapered forearm in the Elbow body's frame: (a, b, radius) per ``FOREARM_TAPER`` row."""
    bone = REST_OFFSETS[BODY_INDEX[f"{side}_Wrist"]]
    return [(t0 * bone, t1 * bone, r) for t0, t1, r in FOREARM_TAPER]
