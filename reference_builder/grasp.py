"""Grasp heuristic: where the object sits relative to the hands that hold it, and back.

Each category names, in its template's construction frame, the surface point each palm touches,
the inward surface normal there (from the palm into the object) and the direction the fingers
point. The hand side of that contact is the palm face of ``zerohoi_env.body``'s palm box: its
centre, its outward normal (the wrist body's local -z) and the finger direction (local +-y).

- :func:`palm_frames` poses the palm contacts of a motion.
- :func:`place_object` is the milestone stage's heuristic: given the contact labels' hand flags,
  the object pose that puts its grasp points on the contacting palms (a rigid Kabsch fit of the
  contact points and of points one decimetre along the normals and finger directions). With one
  hand the pose follows that hand alone; a category may name the hand that anchors it (the
  guitar's fretting hand) when both touch it.
- :func:`palm_targets` is the inverse the motion primitives use: palm poses for an object path.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from zerohoi_env import rotations as rot
from zerohoi_env.skeleton import L_WRIST, R_WRIST

PALM_POINT_LOCAL = np.array([[-0.006, 0.045, -0.019], [-0.006, -0.045, -0.019]])
"""Centre of the palm face of each hand, in the Wrist body's frame (left, right), metres."""
PALM_NORMAL_LOCAL = np.array([0.0, 0.0, -1.0])
FINGER_LOCAL = np.array([[0.0, 1.0, 0.0], [0.0, -1.0, 0.0]])
_LEVER_M = 0.1


@dataclass(frozen=True)
class HandContact:
    point: tuple[float, float, float]
    """Surface point the palm centre touches (construction frame, metres)."""
    normal: tuple[float, float, float]
    """Inward surface normal at the point (from the palm into the object)."""
    finger: tuple[float, float, float]
    """Direction the fingers point along, in the object frame."""


@dataclass(frozen=True)
class GraspSpec:
    left: HandContact | None
    right: HandContact | None
    single: HandContact | None
    """Contact of a one-handed hold (mirrored across the object's y for the left hand)."""
    anchor: str = "both"
    """Which hand(s) fix the pose when both touch: "both", "left" or "right"."""
    seat: tuple[float, float, float] | None = None
    """Top point of a seat (sitting on it), construction frame."""


def _side(half: float, inward_y: float = -1.0) -> tuple[HandContact, HandContact]:
    return (
        HandContact((0.0, half, 0.0), (0.0, inward_y, 0.0), (1.0, 0.0, 0.0)),
        HandContact((0.0, -half, 0.0), (0.0, -inward_y, 0.0), (1.0, 0.0, 0.0)),
    )


def _ball(radius: float) -> GraspSpec:
    left, right = _side(radius)
    return GraspSpec(left, right, HandContact((0.0, 0.0, -radius), (0.0, 0.0, 1.0), (1.0, 0.0, 0.0)), seat=(0.0, 0.0, radius))


def _pole(z: float, radius: float) -> HandContact:
    return HandContact((0.0, -radius, z), (0.0, 1.0, 0.0), (1.0, 0.0, 0.0))


GRASPS: dict[str, GraspSpec] = {
    # Boxes are held by their two ends (the faces across the longest side, local +-x).
    # ... low on the end faces, so an overhead hold keeps the box above the head within reach.
    "wooden_box": GraspSpec(
        HandContact((0.225, 0.0, -0.07), (-1.0, 0.0, 0.0), (0.0, -1.0, 0.0)),
        HandContact((-0.225, 0.0, -0.07), (1.0, 0.0, 0.0), (0.0, -1.0, 0.0)),
        HandContact((0.0, 0.0, -0.15), (0.0, 0.0, 1.0), (1.0, 0.0, 0.0)),
        seat=(0.0, 0.0, 0.15),
    ),
    "box": GraspSpec(*_side(0.15), HandContact((0.0, 0.0, -0.15), (0.0, 0.0, 1.0), (1.0, 0.0, 0.0)), seat=(0.0, 0.0, 0.15)),
    "barbell": GraspSpec(
        HandContact((0.30, 0.0, 0.015), (0.0, 0.0, -1.0), (0.0, -1.0, 0.0)),
        HandContact((-0.30, 0.0, 0.015), (0.0, 0.0, -1.0), (0.0, -1.0, 0.0)),
        HandContact((0.0, 0.0, 0.015), (0.0, 0.0, -1.0), (0.0, -1.0, 0.0)),
    ),
    "guitar": GraspSpec(
        # Fretting hand behind the neck, strumming hand on the top over the sound hole.
        HandContact((0.20, 0.0, -0.0175), (0.0, 0.0, 1.0), (0.0, 1.0, 0.0)),
        HandContact((-0.17, 0.0, 0.05), (0.0, 0.0, -1.0), (0.0, -1.0, 0.0)),
        HandContact((0.20, 0.0, -0.0175), (0.0, 0.0, 1.0), (0.0, 1.0, 0.0)),
        anchor="left",
    ),
    "umbrella": GraspSpec(None, None, _pole(-0.48, 0.018)),
    "microphone": GraspSpec(None, None, _pole(-0.03, 0.019)),
    "flag": GraspSpec(None, None, _pole(0.35, 0.015)),
    "mop": GraspSpec(
        HandContact((0.0, 0.0125, 1.25), (0.0, -1.0, 0.0), (1.0, 0.0, 0.0)),
        HandContact((0.0, -0.0125, 1.0), (0.0, 1.0, 0.0), (1.0, 0.0, 0.0)),
        _pole(1.1, 0.0125),
    ),
    "camera": GraspSpec(
        HandContact((0.0, 0.065, 0.0), (0.0, -1.0, 0.0), (1.0, 0.0, 0.0)),
        HandContact((0.03, -0.0675, 0.0), (0.0, 1.0, 0.0), (1.0, 0.0, 0.0)),
        HandContact((0.03, -0.0675, 0.0), (0.0, 1.0, 0.0), (1.0, 0.0, 0.0)),
    ),
    "chair": GraspSpec(*_side(0.23), HandContact((-0.2125, 0.0, 0.9), (0.0, 0.0, -1.0), (1.0, 0.0, 0.0)), seat=(0.0, 0.0, 0.45)),
    "yoga_ball": _ball(0.275),
    "volleyball": _ball(0.105),
    "sphere": _ball(0.15),
    "cylinder": GraspSpec(*_side(0.10), HandContact((0.0, 0.0, -0.15), (0.0, 0.0, 1.0), (1.0, 0.0, 0.0)), seat=(0.0, 0.0, 0.15)),
}


def grasp_spec(category: str) -> GraspSpec:
    """The category's grasp (a user mesh of unknown category is held like a box of its size)."""
    return GRASPS.get(category, GRASPS["box"])


def _mirror(c: HandContact) -> HandContact:
    flip = np.array([1.0, -1.0, 1.0])
    return HandContact(tuple(np.asarray(c.point) * flip), tuple(np.asarray(c.normal) * flip), tuple(np.asarray(c.finger) * flip))


def contacts_for(spec: GraspSpec, left: bool, right: bool) -> dict[int, HandContact]:
    """Hand index (0 left, 1 right) -> its contact, for the hands that hold the object."""
    if left and right and spec.left is not None and spec.right is not None:
        return {0: spec.left, 1: spec.right}
    single = spec.single or spec.right or spec.left
    if single is None:
        return {}
    if right:
        return {1: single}
    if left:
        return {0: _mirror(single)}
    return {}


def palm_frames(joints: np.ndarray, global_rot: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Palm centres, outward palm normals and finger directions, each (T, 2, 3) (left, right)."""
    q = global_rot[:, [L_WRIST, R_WRIST]]
    points = joints[:, [L_WRIST, R_WRIST]] + rot.rotate(q, PALM_POINT_LOCAL)
    normals = rot.rotate(q, np.broadcast_to(PALM_NORMAL_LOCAL, q.shape[:-1] + (3,)))
    fingers = rot.rotate(q, FINGER_LOCAL)
    return points, normals, fingers


def _correspondences(contacts: dict[int, HandContact], offset: np.ndarray):
    src, keys = [], []
    for hand, c in contacts.items():
        p = np.asarray(c.point) + offset
        src += [p, p + _LEVER_M * np.asarray(c.normal), p + _LEVER_M * np.asarray(c.finger)]
        keys.append(hand)
    return np.array(src), keys


def place_object(
    joints: np.ndarray, global_rot: np.ndarray, category: str, left: bool, right: bool, frame_offset_m=(0.0, 0.0, 0.0)
) -> tuple[np.ndarray, np.ndarray] | None:
    """Object poses (pos (T,3), rot (T,4)) that put the grasp points on the contacting palms, or
    None when no hand holds the object (its pose then comes from the motion prior's support)."""
    spec = grasp_spec(category)
    contacts = contacts_for(spec, left, right)
    if spec.anchor != "both" and len(contacts) == 2:
        hand = 0 if spec.anchor == "left" else 1
        contacts = {hand: contacts[hand]}
    if not contacts:
        return None
    src, hands = _correspondences(contacts, np.asarray(frame_offset_m, dtype=np.float64))
    points, normals, fingers = palm_frames(joints, global_rot)
    dst = []
    for hand in hands:
        p = points[:, hand]
        # The palm's outward normal points into the object, as the contact's inward normal does.
        dst += [p, p + _LEVER_M * normals[:, hand], p + _LEVER_M * fingers[:, hand]]
    dst = np.stack(dst, axis=1)
    r, t, _ = rot.kabsch(src, dst)
    return t, rot.positive_w(rot.from_matrix(r))


def palm_targets(
    object_pos: np.ndarray, object_rot: np.ndarray, contact: HandContact, frame_offset_m=(0.0, 0.0, 0.0)
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """World palm centre, outward palm normal and finger direction (each (T, 3)) for a contact."""
    p = np.asarray(contact.point) + np.asarray(frame_offset_m, dtype=np.float64)
    point = object_pos + rot.rotate(object_rot, np.broadcast_to(p, object_pos.shape))
    normal = rot.rotate(object_rot, np.broadcast_to(np.asarray(contact.normal, float), object_pos.shape))
    finger = rot.rotate(object_rot, np.broadcast_to(np.asarray(contact.finger, float), object_pos.shape))
    return point, normal, finger


def wrist_pose_for_palm(point: np.ndarray, normal: np.ndarray, finger: np.ndarray, hand: int) -> tuple[np.ndarray, np.ndarray]:
    """Wrist joint position (T,3) and Wrist-body global rotation (T,4) placing that hand's palm
    centre on ``point`` with its outward normal along ``normal`` and fingers along ``finger``."""
    from reference_builder.ik import frame_rotation

    q = frame_rotation(normal, finger, PALM_NORMAL_LOCAL, FINGER_LOCAL[hand])
    return point - rot.rotate(q, np.broadcast_to(PALM_POINT_LOCAL[hand], point.shape)), q
