"""The human body's surface geometry, the one body of the whole project.

The simulation (collision geoms and masses), the metrics (hand volumes for IV, palm points) and
the 6-DoF fit (penetration and contact losses) all take their human geometry from here.

Each body carries primitives in its *local frame*: origin at the body's joint, axes given by the
body's global rotation (in the zero pose these are the world axes: x forward, y left, z up). Most
bones are capsules; feet, toes and hands are boxes (flat soles, flat palms). In the zero pose (a
T-pose) the palms face down (-z), so the palm side of each hand box is its local -z face.

Radii and box sizes are our own numbers for an average adult: about 70 kg at a uniform density of
1000 kg/m^3 and 1.71 m tall. Overlapping primitives count their shared volume twice, as MuJoCo's
geom-derived inertia does.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from zerohoi_env import rotations as rot
from zerohoi_env.skeleton import BODY_INDEX, L_ELBOW, L_HAND, L_WRIST, NUM_BODIES, R_ELBOW, R_HAND, R_WRIST, REST_OFFSETS

DENSITY_KG_M3 = 1000.0


@dataclass(frozen=True)
class Capsule:
    body: int
    a: tuple[float, float, float]  # segment end points in the body's local frame, metres
    b: tuple[float, float, float]
    radius_m: float


@dataclass(frozen=True)
class Box:
    body: int
    center: tuple[float, float, float]  # in the body's local frame, axis-aligned with it
    half_m: tuple[float, float, float]


def _bone(body: str, child: str, radius_m: float, trim: float = 0.1) -> Capsule:
    """A capsule along the bone from ``body``'s joint to ``child``'s, trimmed at both ends."""
    off = REST_OFFSETS[BODY_INDEX[child]]
    return Capsule(BODY_INDEX[body], tuple(trim * off), tuple((1.0 - trim) * off), radius_m)


def _across(body: str, x: float, z: float, half_width: float, radius_m: float) -> Capsule:
    """A capsule across the body (along y) at local (x, z): pelvis and trunk segments."""
    return Capsule(BODY_INDEX[body], (x, -half_width, z), (x, half_width, z), radius_m)


def _mirror(y_sign: float, v: tuple[float, float, float]) -> tuple[float, float, float]:
    return (v[0], y_sign * v[1], v[2])


def _sided() -> tuple[list[Capsule], list[Box]]:
    capsules, boxes = [], []
    for side, s in (("L", 1.0), ("R", -1.0)):
        capsules += [
            _bone(f"{side}_Hip", f"{side}_Knee", 0.075, trim=0.12),
            _bone(f"{side}_Knee", f"{side}_Ankle", 0.056, trim=0.12),
            _bone(f"{side}_Thorax", f"{side}_Shoulder", 0.045, trim=0.2),
            _bone(f"{side}_Shoulder", f"{side}_Elbow", 0.049),
            _bone(f"{side}_Elbow", f"{side}_Wrist", 0.040),
        ]
        boxes += [
            # Foot from heel to the toe joint, sole on the floor when standing (ankle 8 cm up).
            Box(BODY_INDEX[f"{side}_Ankle"], _mirror(s, (0.035, 0.010, -0.055)), (0.095, 0.045, 0.025)),
            Box(BODY_INDEX[f"{side}_Toe"], _mirror(s, (0.025, 0.0, -0.014)), (0.025, 0.045, 0.014)),
            # Palm from the wrist to the base of the middle finger (the hand point) ...
            Box(BODY_INDEX[f"{side}_Wrist"], _mirror(s, (-0.006, 0.040, -0.004)), (0.042, 0.045, 0.015)),
            # ... and the fingers beyond it.
            Box(BODY_INDEX[f"{side}_Hand"], _mirror(s, (0.0, 0.042, -0.005)), (0.040, 0.042, 0.011)),
        ]
    return capsules, boxes


_SIDED_CAPSULES, _SIDED_BOXES = _sided()

CAPSULES: tuple[Capsule, ...] = tuple(
    [
        _across("Pelvis", -0.015, -0.035, 0.065, 0.100),
        _across("Torso", -0.010, 0.070, 0.055, 0.095),
        _across("Spine", 0.000, 0.030, 0.065, 0.100),
        _across("Chest", -0.015, 0.110, 0.075, 0.105),
        _bone("Neck", "Head", 0.045, trim=0.0),
        Capsule(BODY_INDEX["Head"], (0.010, 0.0, 0.060), (0.010, 0.0, 0.090), 0.095),
    ]
    + _SIDED_CAPSULES
)
BOXES: tuple[Box, ...] = tuple(_SIDED_BOXES)

HAND_BOX_INDEX = np.array(
    [i for side in ("L", "R") for i, b in enumerate(BOXES) if b.body in (BODY_INDEX[f"{side}_Wrist"], BODY_INDEX[f"{side}_Hand"])]
)
"""Rows of ``BOXES`` forming the two hand volumes: left palm, left fingers, right palm, right fingers."""
HAND_BOX_SIDE = np.array([0, 0, 1, 1])

_CAP_A = np.array([c.a for c in CAPSULES])
_CAP_B = np.array([c.b for c in CAPSULES])
_CAP_R = np.array([c.radius_m for c in CAPSULES])
_CAP_BODY = np.array([c.body for c in CAPSULES])
_BOX_C = np.array([b.center for b in BOXES])
_BOX_H = np.array([b.half_m for b in BOXES])
_BOX_BODY = np.array([b.body for b in BOXES])


def unit_cube_surface(ticks: np.ndarray) -> np.ndarray:
    """(6 * len(ticks)^2, 3) points on the surface of the cube [-1, 1]^3: on each face the grid
    ``ticks`` x ``ticks`` (values in [-1, 1]). Scaled by a box's half extents and posed by its
    rotation, points on that box."""
    u, v = np.meshgrid(ticks, ticks, indexing="ij")
    u, v = u.ravel(), v.ravel()
    faces = []
    for axis in range(3):
        for sign in (-1.0, 1.0):
            p = np.empty((u.size, 3))
            p[:, axis] = sign
            p[:, (axis + 1) % 3] = u
            p[:, (axis + 2) % 3] = v
            faces.append(p)
    return np.concatenate(faces)


def capsule_volume_m3(radius_m: np.ndarray, length_m: np.ndarray) -> np.ndarray:
    return np.pi * radius_m**2 * length_m + 4.0 / 3.0 * np.pi * radius_m**3


_CAP_MASS_KG = DENSITY_KG_M3 * capsule_volume_m3(_CAP_R, np.linalg.norm(_CAP_B - _CAP_A, axis=1))
_BOX_MASS_KG = DENSITY_KG_M3 * 8.0 * np.prod(_BOX_H, axis=1)


def body_masses_kg() -> np.ndarray:
    """(24,) mass of each body from its primitives at ``DENSITY_KG_M3``."""
    masses = np.zeros(NUM_BODIES)
    np.add.at(masses, _CAP_BODY, _CAP_MASS_KG)
    np.add.at(masses, _BOX_BODY, _BOX_MASS_KG)
    return masses


def total_mass_kg() -> float:
    return float(body_masses_kg().sum())


def center_of_mass(joints: np.ndarray, global_rot: np.ndarray) -> np.ndarray:
    """(T, 3) the whole body's centre of mass (the v0 body's primitives at ``DENSITY_KG_M3``, each
    capsule's and box's mass at its centre; unbatched in, unbatched out)."""
    joints = np.asarray(joints, dtype=np.float64)
    single = joints.ndim == 2
    a, b, _, _ = posed_capsules(joints, global_rot)
    centers = posed_boxes(joints, global_rot)[0]
    weighted = np.einsum("tcx,c->tx", 0.5 * (a + b), _CAP_MASS_KG) + np.einsum("tbx,b->tx", centers, _BOX_MASS_KG)
    com = weighted / (_CAP_MASS_KG.sum() + _BOX_MASS_KG.sum())
    return com[0] if single else com


def _batched(joints: np.ndarray, global_rot: np.ndarray | None) -> tuple[np.ndarray, np.ndarray | None, bool]:
    joints = np.asarray(joints, dtype=np.float64)
    single = joints.ndim == 2
    if single:
        joints = joints[None]
        global_rot = None if global_rot is None else np.asarray(global_rot, dtype=np.float64)[None]
    if joints.ndim != 3 or joints.shape[1:] != (NUM_BODIES, 3):
        raise ValueError(f"joints: expected shape (T, {NUM_BODIES}, 3), got {joints.shape}")
    if global_rot is not None:
        global_rot = np.asarray(global_rot, dtype=np.float64)
        if global_rot.shape != joints.shape[:2] + (4,):
            raise ValueError(f"global_rot: expected shape {joints.shape[:2] + (4,)}, got {global_rot.shape}")
    return joints, global_rot, single


def posed_capsules(joints: np.ndarray, global_rot: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """World capsules: end points a, b (T, C, 3), radii (C,), body index of each (C,)."""
    joints, global_rot, _ = _batched(joints, global_rot)
    q = global_rot[:, _CAP_BODY]
    origin = joints[:, _CAP_BODY]
    return origin + rot.rotate(q, _CAP_A), origin + rot.rotate(q, _CAP_B), _CAP_R, _CAP_BODY


def posed_boxes(joints: np.ndarray, global_rot: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """World boxes: centres (T, B, 3), rotations (T, B, 3, 3), half extents (B, 3), body index (B,)."""
    joints, global_rot, _ = _batched(joints, global_rot)
    q = global_rot[:, _BOX_BODY]
    return joints[:, _BOX_BODY] + rot.rotate(q, _BOX_C), rot.to_matrix(q), _BOX_H, _BOX_BODY


def hand_rotations_from_joints(joints: np.ndarray) -> np.ndarray:
    """(T, 4, 4) global rotations of [L_Wrist, L_Hand, R_Wrist, R_Hand] from joint positions alone.

    Joints fix the bone directions but not the twist about them. We take the smallest rotation that
    carries the zero-pose forearm direction (elbow to wrist) onto the posed one, then the smallest
    further rotation that carries the hand bone (wrist to hand point) onto its posed direction: the
    palm keeps the forearm's zero twist, as a joints-only method gives no better information.
    """
    joints = np.asarray(joints, dtype=np.float64)
    out = []
    for elbow, wrist, hand in ((L_ELBOW, L_WRIST, L_HAND), (R_ELBOW, R_WRIST, R_HAND)):
        forearm = rot.between_vectors(REST_OFFSETS[wrist], joints[:, wrist] - joints[:, elbow])
        rest_hand_dir = rot.rotate(forearm, REST_OFFSETS[hand])
        q = rot.multiply(rot.between_vectors(rest_hand_dir, joints[:, hand] - joints[:, wrist]), forearm)
        out += [q, q]
    return np.stack(out, axis=1)


def hand_boxes(joints: np.ndarray, global_rot: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The two hand volumes as four boxes: centres (T, 4, 3), rotations (T, 4, 3, 3), half extents
    (4, 3) and side (4,) (0 left, 1 right), in the order left palm, left fingers, right palm, right
    fingers. Without ``global_rot`` the hands are posed from the elbow, wrist and hand joints."""
    joints, global_rot, _ = _batched(joints, global_rot)
    bodies = _BOX_BODY[HAND_BOX_INDEX]
    q = global_rot[:, bodies] if global_rot is not None else hand_rotations_from_joints(joints)
    centers = joints[:, bodies] + rot.rotate(q, _BOX_C[HAND_BOX_INDEX])
    return centers, rot.to_matrix(q), _BOX_H[HAND_BOX_INDEX], HAND_BOX_SIDE


def points_in_boxes(points: np.ndarray, centers: np.ndarray, rotations: np.ndarray, half: np.ndarray) -> np.ndarray:
    """Which points lie inside any of the boxes: points (T, N, 3), boxes (T, B, ...) -> (T, N) bool."""
    inside = np.zeros(points.shape[:2], dtype=bool)
    for k in range(centers.shape[1]):
        local = np.einsum("tji,tnj->tni", rotations[:, k], points - centers[:, k, None])
        inside |= np.all(np.abs(local) <= half[k], axis=-1)
    return inside


def points_in_hands(points: np.ndarray, joints: np.ndarray, global_rot: np.ndarray | None = None) -> np.ndarray:
    """Analytic inside test against both hand volumes: points (T, N, 3) or (N, 3) -> (T, N) bool."""
    centers, rotations, half, _ = hand_boxes(joints, global_rot)
    points = np.asarray(points, dtype=np.float64)
    if points.ndim == 2:
        points = np.broadcast_to(points, (centers.shape[0],) + points.shape)
    if points.ndim != 3 or points.shape[0] != centers.shape[0] or points.shape[2] != 3:
        raise ValueError(f"points: expected shape (T={centers.shape[0]}, N, 3) or (N, 3), got {points.shape}")
    return points_in_boxes(points, centers, rotations, half)


def _box_mesh(center: np.ndarray, rotation: np.ndarray, half: np.ndarray):
    import trimesh

    transform = np.eye(4)
    transform[:3, :3] = rotation
    transform[:3, 3] = center
    return trimesh.creation.box(extents=2.0 * half, transform=transform)


def hand_meshes(joints: np.ndarray, global_rot: np.ndarray | None = None):
    """Closed (watertight, manifold) meshes of the left and right hand volumes for one frame."""
    import trimesh

    centers, rotations, half, side = hand_boxes(joints, global_rot)
    meshes = []
    for s in (0, 1):
        parts = [_box_mesh(centers[0, k], rotations[0, k], half[k]) for k in np.flatnonzero(side == s)]
        meshes.append(trimesh.boolean.union(parts, engine="manifold"))
    return meshes[0], meshes[1]


def body_mesh(joints: np.ndarray, global_rot: np.ndarray):
    """All primitives of one frame as one mesh (each component closed; components overlap)."""
    import trimesh

    a, b, radius, _ = posed_capsules(joints, global_rot)
    centers, rotations, half, _ = posed_boxes(joints, global_rot)
    parts = []
    for k in range(len(radius)):
        axis = b[0, k] - a[0, k]
        length = float(np.linalg.norm(axis))
        transform = np.eye(4)
        transform[:3, :3] = rot.to_matrix(rot.between_vectors(np.array([0.0, 0.0, 1.0]), axis))
        transform[:3, 3] = 0.5 * (a[0, k] + b[0, k])
        parts.append(trimesh.creation.capsule(height=length, radius=float(radius[k]), count=[12, 12], transform=transform))
    parts += [_box_mesh(centers[0, k], rotations[0, k], half[k]) for k in range(len(half))]
    return trimesh.util.concatenate(parts)


def _palm_grid() -> np.ndarray:
    """(4, 16, 3) palm-side points of each hand box, in its body's local frame."""
    rows = []
    for k in HAND_BOX_INDEX:
        c, h = np.array(BOXES[k].center), np.array(BOXES[k].half_m)
        xs = c[0] + h[0] * np.linspace(-0.75, 0.75, 4)
        ys = c[1] + h[1] * np.linspace(-0.75, 0.75, 4)
        gx, gy = np.meshgrid(xs, ys, indexing="ij")
        rows.append(np.stack([gx.ravel(), gy.ravel(), np.full(gx.size, c[2] - h[2])], axis=1))
    return np.stack(rows)  # (4 boxes, 16, 3)


_PALM_LOCAL = _palm_grid()


def palm_points(joints: np.ndarray, global_rot: np.ndarray | None = None) -> np.ndarray:
    """(T, 2, P, 3) world points on the palm side of each hand (palm and fingers), left then right."""
    joints, global_rot, _ = _batched(joints, global_rot)
    centers, rotations, _, _ = hand_boxes(joints, global_rot)
    local = _PALM_LOCAL - _BOX_C[HAND_BOX_INDEX][:, None]  # relative to each box centre
    world = centers[:, :, None] + np.einsum("tkij,kpj->tkpi", rotations, local)
    return world.reshape(joints.shape[0], 2, 2 * _PALM_LOCAL.shape[1], 3)


def capsule_signed_distance(points: np.ndarray, a: np.ndarray, b: np.ndarray, radius: np.ndarray) -> np.ndarray:
    """Signed distance (N, C) from points (N, 3) to capsules a, b (C, 3), radius (C,)."""
    ab = b - a
    ap = points[:, None] - a[None]
    t = np.clip(np.sum(ap * ab, axis=-1) / np.maximum(np.sum(ab * ab, axis=-1), 1e-12), 0.0, 1.0)
    closest = a[None] + t[..., None] * ab[None]
    return np.linalg.norm(points[:, None] - closest, axis=-1) - radius[None]


def box_signed_distance(points: np.ndarray, centers: np.ndarray, rotations: np.ndarray, half: np.ndarray) -> np.ndarray:
    """Signed distance (N, B) from points (N, 3) to oriented boxes (B, 3), (B, 3, 3), (B, 3)."""
    local = np.abs(np.einsum("bji,nbj->nbi", rotations, points[:, None] - centers[None])) - half[None]
    outside = np.linalg.norm(np.maximum(local, 0.0), axis=-1)
    inside = np.minimum(local.max(axis=-1), 0.0)
    return outside + inside


def body_signed_distance(points: np.ndarray, joints: np.ndarray, global_rot: np.ndarray) -> np.ndarray:
    """(N,) signed distance in metres from points (N, 3) to the posed body of one frame (<0 inside).

    The union of the primitives' exact signed distances (their minimum): exact outside the body,
    a lower bound on the depth inside where primitives overlap.
    """
    points = np.asarray(points, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 3:
        raise ValueError(f"points: expected shape (N, 3), got {points.shape}")
    a, b, radius, _ = posed_capsules(joints, global_rot)
    centers, rotations, half, _ = posed_boxes(joints, global_rot)
    d_cap = capsule_signed_distance(points, a[0], b[0], radius)
    d_box = box_signed_distance(points, centers[0], rotations[0], half)
    return np.minimum(d_cap.min(axis=1), d_box.min(axis=1))
