"""Grasp heuristic: where the object sits relative to the hands that hold it, and back.

Each category names, in its template's construction frame, the surface point each palm touches,
the inward surface normal there (from the palm into the object) and the direction the fingers
point. The hand side of that contact is the palm face of the articulated hand's palm box
(:mod:`zerohoi_env.hands`, the one definition of the palm): its centre, ``PALM_FACE_DEPTH_M`` below
the wrist axis, its outward normal (the wrist body's local -z) and the finger direction (local +-y).

Two refinements for the fingered hand (issue 13, "Hands that can hold"):

- a *handle* contact (a pole, a bar, a neck, a grip) touches the palm face between its centre and
  the knuckles, ``HANDLE_SET_BACK_M`` short of the mean finger knuckle (``HANDLE_Y_M`` from the
  wrist along the fingers), so the fingers wrap around it and the thumb base stays clear of it;
- a *pressed* contact (the palms of a two-handed hold of a box or a ball) puts the palm face
  ``press_m`` inside the surface (``PALM_PRESS_M``), so that PD tracking of the reference squeezes
  the object between the palms.

- :func:`palm_frames` poses the palm contacts of a motion.
- :func:`place_object` is the milestone stage's heuristic: given the contact labels' hand flags,
  the object pose that puts its grasp points on the contacting palms (a rigid Kabsch fit of the
  contact points and of points one decimetre along the normals and finger directions). With one
  hand the pose follows that hand alone; a category may name the hand that anchors it (the
  guitar's fretting hand) when both touch it.
- :func:`palm_targets` is the inverse the motion primitives use: palm poses for an object path.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from reference_builder import templates
from zerohoi_env import hands
from zerohoi_env import rotations as rot
from zerohoi_env.skeleton import L_WRIST, R_WRIST

_PALM_FACE_LEFT = hands.PALM_BOX_CENTER_LEFT_M * np.array([1.0, 1.0, 0.0]) - np.array([0.0, 0.0, hands.PALM_FACE_DEPTH_M])
PALM_POINT_LOCAL = np.stack([_PALM_FACE_LEFT, hands.MIRROR @ _PALM_FACE_LEFT])
"""Centre of the palm face of each hand, in the Wrist body's frame (left, right), metres."""
PALM_NORMAL_LOCAL = hands.PALM_NORMAL_LOCAL
FINGER_LOCAL = np.array([[0.0, 1.0, 0.0], [0.0, -1.0, 0.0]])
_KNUCKLES = [row for row in hands.HAND_TABLE if row.name[-1] == "1" and not row.name.startswith("Thumb")]
_KNUCKLE_Y_M = float(np.mean([row.offset_m[1] for row in _KNUCKLES]))
HANDLE_SET_BACK_M = 0.031
"""How far short of the mean finger knuckle (MCP joint centre) a handle held by both hands touches
the palm face: 1 cm beyond the palm face's centre. Measured on fresh builds (``zerohoi suite NAME --pose6d gt``, root-held
PD playback on ``SimConfig.v2()``, object error at the end / largest), 7 mm (the handle under the
knuckles) against 31 mm: BarbellLift 87.7 / 103.8 cm against **0.8 / 2.5**, FlagWave 200 / 201 against
46 / 50, UmbrellaWalk 512 against 35, GuitarPlay 123 against 118, CameraPhoto 1.9 / 5.3 against
1.9 / 4.6, MopFloor 7.2 / 12.7 against 9.7 / 13.0, MicrophoneSpeak 1.0 / 1.7 against 1.9 / 2.1.
Under the knuckles each proximal phalanx touches the handle at its root and stops, and the rest of
the finger curls beyond it (``benchmarks/README.md``)."""
HANDLE_Y_M = _KNUCKLE_Y_M - HANDLE_SET_BACK_M
"""Distance from the wrist along the fingers at which a two-handed handle touches the palm face (0.048 m)."""
POWER_SET_BACK_M = 0.022
"""The set-back of a handle held in one hand (a power grasp, :attr:`HandContact.power`): near
enough to the knuckles that the proximal phalanges reach it before their 90-degree limit, so the
fingers, closed joint by joint (``finger_grasp.close_hand(wrap=True)``), lay all three phalanges on
it. Fresh builds (``--pose6d gt``, root-held PD playback on ``SimConfig.v2()``, frames held):
UmbrellaWalk 18 -> 120 of 120, FlagWave 13 -> 30 of 90 (largest error 48 -> 9 cm), MicrophoneSpeak
held either way; at 19, 25 or 28 mm the umbrella is lost again (28-70 frames); two-handed holds
are better off with the fingertip grasp at :data:`HANDLE_SET_BACK_M` (MopFloor, wrapped at 22 mm:
34 of 105 frames instead of 105; ``benchmarks/README.md``)."""
POWER_HANDLE_Y_M = _KNUCKLE_Y_M - POWER_SET_BACK_M
PALM_PRESS_M = 0.003
"""How far inside the surface a pressed contact (two-handed palm hold) puts the palm face."""
_LEVER_M = 0.1


@dataclass(frozen=True)
class HandContact:
    point: tuple[float, float, float]
    """Surface point the palm centre touches (construction frame, metres)."""
    normal: tuple[float, float, float]
    """Inward surface normal at the point (from the palm into the object)."""
    finger: tuple[float, float, float]
    """Direction the fingers point along, in the object frame."""
    handle: bool = False
    """A handle: it touches the palm face under the knuckles (``HANDLE_Y_M``), not at its centre."""
    power: bool = False
    """A handle held by this hand alone: a power grasp, nearer the knuckles (``POWER_HANDLE_Y_M``)
    and wrapped by the fingers (:func:`contacts_for` sets it)."""
    press_m: float = 0.0
    """How far inside the surface the palm face goes (a squeezing two-handed hold); negative, how
    far off it the palm hovers (a strumming hand over the strings)."""

    def palm_point(self) -> np.ndarray:
        """Where the palm centre (``PALM_POINT_LOCAL``) goes, construction frame: the contact
        point, moved back along the fingers for a handle and pressed along the normal."""
        y = POWER_HANDLE_Y_M if self.power else HANDLE_Y_M
        shift = y - PALM_POINT_LOCAL[0, 1] if self.handle else 0.0
        return np.asarray(self.point, float) - shift * np.asarray(self.finger, float) + self.press_m * np.asarray(self.normal, float)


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
    power: bool = True
    """Whether a handle held in one hand is a power grasp (:attr:`HandContact.power`): the
    templates' handles are poles the fingers can wrap. A grasp found on a user's mesh
    (:mod:`reference_builder.mesh_grasp`) keeps the fingertip grasp: its handle may sit close over
    a body, as a suitcase's does (4.75 cm gap), where the wrapped fingers went 15 mm into the case
    and the contact check refused the build ('a man holds a suitcase' of the prompt suite)."""


def _pressed(c: HandContact) -> HandContact:
    return replace(c, press_m=PALM_PRESS_M)


def _side(half: float, inward_y: float = -1.0) -> tuple[HandContact, HandContact]:
    return (
        _pressed(HandContact((0.0, half, 0.0), (0.0, inward_y, 0.0), (1.0, 0.0, 0.0))),
        _pressed(HandContact((0.0, -half, 0.0), (0.0, -inward_y, 0.0), (1.0, 0.0, 0.0))),
    )


def _ball(radius: float) -> GraspSpec:
    left, right = _side(radius)
    return GraspSpec(left, right, HandContact((0.0, 0.0, -radius), (0.0, 0.0, 1.0), (1.0, 0.0, 0.0)), seat=(0.0, 0.0, radius))


def _pole(z: float, radius: float) -> HandContact:
    return HandContact((0.0, -radius, z), (0.0, 1.0, 0.0), (1.0, 0.0, 0.0), handle=True)


def _microphone_radius(z: float) -> float:
    """The microphone template's tapered handle (a cone, 2.2 cm radius 10 cm above its apex at -0.2)."""
    return 0.022 * (z + 0.2) / 0.3


GRASPS: dict[str, GraspSpec] = {
    # Boxes are held by their two ends (the faces across the longest side, local +-x).
    # ... low on the end faces, so an overhead hold keeps the box above the head within reach.
    "wooden_box": GraspSpec(
        _pressed(HandContact((0.225, 0.0, -0.07), (-1.0, 0.0, 0.0), (0.0, -1.0, 0.0))),
        _pressed(HandContact((-0.225, 0.0, -0.07), (1.0, 0.0, 0.0), (0.0, -1.0, 0.0))),
        HandContact((0.0, 0.0, -0.15), (0.0, 0.0, 1.0), (1.0, 0.0, 0.0)),
        seat=(0.0, 0.0, 0.15),
    ),
    "box": GraspSpec(*_side(0.15), HandContact((0.0, 0.0, -0.15), (0.0, 0.0, 1.0), (1.0, 0.0, 0.0)), seat=(0.0, 0.0, 0.15)),
    "barbell": GraspSpec(
        HandContact((0.30, 0.0, 0.015), (0.0, 0.0, -1.0), (0.0, -1.0, 0.0), handle=True),
        HandContact((-0.30, 0.0, 0.015), (0.0, 0.0, -1.0), (0.0, -1.0, 0.0), handle=True),
        HandContact((0.0, 0.0, 0.015), (0.0, 0.0, -1.0), (0.0, -1.0, 0.0), handle=True),
    ),
    "guitar": GraspSpec(
        # Fretting hand behind the neck, strumming hand over the sound hole, its palm 1.5 cm above
        # the top (over the strings): on the top itself, no turn of the elbow kept the forearm out
        # of the lower bout.
        HandContact((0.20, 0.0, -0.0175), (0.0, 0.0, 1.0), (0.0, 1.0, 0.0), handle=True),
        HandContact((-0.17, 0.0, 0.05), (0.0, 0.0, -1.0), (0.0, -1.0, 0.0), press_m=-0.015),
        HandContact((0.20, 0.0, -0.0175), (0.0, 0.0, 1.0), (0.0, 1.0, 0.0), handle=True),
        anchor="left",
    ),
    "umbrella": GraspSpec(None, None, _pole(-0.48, 0.018)),
    # The grip centred on the handle below the head (the hand spans z -0.06..0.02).
    "microphone": GraspSpec(None, None, _pole(-0.02, _microphone_radius(-0.02))),
    "flag": GraspSpec(None, None, _pole(0.35, 0.015)),
    "mop": GraspSpec(
        HandContact((0.0, 0.0125, 1.25), (0.0, -1.0, 0.0), (1.0, 0.0, 0.0), handle=True),
        HandContact((0.0, -0.0125, 1.0), (0.0, 1.0, 0.0), (1.0, 0.0, 0.0), handle=True),
        _pole(1.1, 0.0125),
    ),
    "camera": GraspSpec(
        _pressed(HandContact((0.0, 0.065, 0.0), (0.0, -1.0, 0.0), (1.0, 0.0, 0.0))),
        HandContact((0.045, -0.0675, 0.0), (0.0, 1.0, 0.0), (1.0, 0.0, 0.0), handle=True),
        HandContact((0.045, -0.0675, 0.0), (0.0, 1.0, 0.0), (1.0, 0.0, 0.0), handle=True),
    ),
    "chair": GraspSpec(
        *_side(0.23),
        HandContact((-0.2125, 0.0, templates.CHAIR_SEAT_M + 0.45), (0.0, 0.0, -1.0), (1.0, 0.0, 0.0)),
        seat=(0.0, 0.0, templates.CHAIR_SEAT_M),
    ),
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
    return replace(
        c, point=tuple(np.asarray(c.point) * flip), normal=tuple(np.asarray(c.normal) * flip), finger=tuple(np.asarray(c.finger) * flip)
    )


def contacts_for(spec: GraspSpec, left: bool, right: bool) -> dict[int, HandContact]:
    """Hand index (0 left, 1 right) -> its contact, for the hands that hold the object; a handle
    held by one hand alone is a power grasp (:attr:`HandContact.power`)."""
    if left and right and spec.left is not None and spec.right is not None:
        return {0: spec.left, 1: spec.right}
    single = spec.single or spec.right or spec.left
    if single is None:
        return {}
    single = replace(single, power=single.handle and spec.power)
    if right:
        return {1: single}
    if left:
        return {0: _mirror(single)}
    return {}


def power_sides(category: str, sides: tuple[int, ...]) -> tuple[int, ...]:
    """Of the holding hands ``sides``, those whose grasp of a ``category`` object is a power grasp
    (a handle held in one hand, :attr:`HandContact.power`)."""
    held = contacts_for(grasp_spec(category), 0 in sides, 1 in sides)
    return tuple(s for s in sides if s in held and held[s].power)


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
        p = c.palm_point() + offset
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
    """World palm centre, outward palm normal and finger direction (each (T, 3)) for a contact
    (the centre moved back from a handle and pressed in, :meth:`HandContact.palm_point`)."""
    p = contact.palm_point() + np.asarray(frame_offset_m, dtype=np.float64)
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
