"""Finger closure: curl the fingers of a posed hand onto an object's surface, GraspIt-style.

Given one hand's wrist pose and a watertight object mesh at its world pose, each finger closes by
a monotone flexion of all its joints together (the thumb first set to one of several opposition
levels, then flexed the same way). When a phalanx touches the surface, the joints proximal to it
stop and the distal ones go on closing, until the fingertip's phalanx touches or every joint is at
its limit. A power grasp (``wrap``: a handle held in one hand) closes one joint at a time, proximal
first, so the whole finger lies on the handle instead of its tip alone: on an umbrella's 36 mm grip,
root held and the object's weight cancelled, the fingertip grasp turned 12-34 degrees under 0.5-1 N m
about the palm normal and the wrapped one under 7 degrees at 4 N m (``benchmarks/README.md``).
"Touches" means the capsule's clearance (signed distance of its axis to the surface, positive
outside, minus its radius) has reached ``gap_m``; the search brackets the first touch on a grid of
curl steps and bisects it.

The squeeze targets flex every joint of each touching finger by one further common angle, chosen so
that the finger's deepest point would sit ``squeeze_depth_m`` inside the surface: PD tracking of
those targets presses the finger on with a force of about kp times the angle shortfall over the
lever, which is what holds an object by friction.

Distances use an exact point-to-triangle search over a bounding-volume hierarchy of the triangles,
with the sign from angle-weighted pseudo-normals (:class:`MeshDistance`), checked by the tests
against a brute-force winding number and trimesh's independent signed distance.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from metrics.sdf import closest_on_triangles, pseudo_normals
from zerohoi_env import hands
from zerohoi_env import rotations as rot

SAMPLES_PER_SEGMENT = 5
CURL_STEP = 0.025
"""Curl increment (fraction of each joint's closing range) between contact checks."""
BISECTION_STEPS = 8
OPEN_BISECTION_STEPS = 5
"""Bisections of how far a finger opens to clear the surface on a frame (to 1/32 of its flexion)."""
THUMB_OPPOSITION_ABD_RAD = np.radians(60.0)
THUMB_OPPOSITION_TWIST_RAD = np.radians(30.0)
"""The thumb's CMC abduction and twist at full opposition (level 1)."""
MAX_SQUEEZE_RAD = 0.8
TIP_BAND_M = (-0.002, 0.005)
"""A fingertip counts as touching when its clearance lies in this band."""


def _check_closed(mesh: trimesh.Trimesh) -> None:
    if not mesh.is_watertight:
        raise ValueError("mesh: finger closure needs a watertight mesh (the sign comes from its pseudo-normals)")
    if mesh.volume <= 0:
        raise ValueError(f"mesh: its faces point inwards (volume {mesh.volume:.3g} m^3); mesh.invert() turns them outwards")


class MeshDistance:
    """Exact signed distance (positive outside) and closest points to a watertight triangle mesh.

    A bounding-volume hierarchy over the triangles (median splits, leaves of ``LEAF_TRIANGLES``)
    finds the closest point without visiting every triangle: an upper bound from the triangles of
    the 4 nearest centroids, then the exact closest point on every triangle of the leaves whose box
    lies within that bound (so every triangle at least as near as the bound is among them); ties go
    to the lowest triangle index. The sign is that of ``(p - q) . n`` with ``n`` the angle-weighted
    pseudo-normal of the face, edge or vertex holding the closest point ``q`` (Baerentzen & Aanaes
    2005, :func:`metrics.sdf.pseudo_normals`), exact for a closed, consistently oriented mesh.

    Measured (2 shared cores): ``MUJOCO_GL=egl taskset -c 0 zerohoi build "a person lifts a box" --out /tmp/x``
    (default settings; a box of ~29,000 triangles after remeshing) took 4 min 33 s, its fingers stage
    237 s and 12.7 GB of memory with the former brute-force (points x triangles) sums, and 39 s, 3.8 s
    and 0.8 GB with this hierarchy, writing byte-identical reference.npz and grip.npz. The
    generalised winding number that later gave the sign (Jacobson et al.
    2013, summed over the same hierarchy with fan caps for far nodes) spent 166 s of BarbellLift's
    default build in the palms stage and 193 s in the fingers stage; the tests check the two signs
    agree on points on both sides of six shapes.
    """

    LEAF_TRIANGLES = 16
    CHUNK_POINTS = 256

    def __init__(self, mesh: trimesh.Trimesh):
        _check_closed(mesh)
        self._build(np.asarray(mesh.vertices, dtype=np.float64), np.asarray(mesh.faces, dtype=np.int64), pseudo_normals(mesh))

    def _build(self, vertices: np.ndarray, faces: np.ndarray, pseudo: np.ndarray) -> None:
        tri = vertices[faces]
        centroids = tri.mean(axis=1)
        order = np.arange(len(faces))
        # Nodes in creation order: their triangles are order[start:end]; leaves have no children.
        start, end, left = [0], [len(faces)], [-1]
        i = 0
        while i < len(start):
            s, e = start[i], end[i]
            if e - s > self.LEAF_TRIANGLES:
                idx = order[s:e]
                c = centroids[idx]
                mid = (e - s) // 2
                order[s:e] = idx[np.argpartition(c[:, int(np.argmax(np.ptp(c, axis=0)))], mid)]
                left[i] = len(start)
                start += [s, s + mid]
                end += [s + mid, e]
                left += [-1, -1]
            i += 1
        self.order = order  # the mesh's index of each stored triangle (stored in leaf order)
        tri = tri[order]
        self.a, self.b, self.c = tri[:, 0], tri[:, 1], tri[:, 2]
        self.pseudo = pseudo[order]
        self._centroids = cKDTree(centroids[order])
        self.start, self.end, self.left = np.array(start), np.array(end), np.array(left)
        self.lo = np.array([tri[s:e].reshape(-1, 3).min(axis=0) for s, e in zip(start, end)])
        self.hi = np.array([tri[s:e].reshape(-1, 3).max(axis=0) for s, e in zip(start, end)])

    def __call__(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Signed distances (N,) and closest surface points (N, 3) of points (N, 3)."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        dist, closest = np.empty(len(p)), np.empty((len(p), 3))
        for s in range(0, len(p), self.CHUNK_POINTS):
            chunk = p[s : s + self.CHUNK_POINTS]
            d, q, tri, feature = self._closest(chunk)
            side = np.einsum("ni,ni->n", chunk - q, self.pseudo[tri, feature])
            dist[s : s + len(chunk)] = np.where(side < 0, -d, d)
            closest[s : s + len(chunk)] = q
        return dist, closest

    def _closest(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Distances (N,), closest points (N, 3), their stored triangles (N,) and the feature of
        each triangle they lie on (N,; :func:`metrics.sdf.closest_on_triangles`' codes)."""
        k = min(4, len(self.a))
        near = self._centroids.query(p, k=k)[1].reshape(len(p), k)
        q, _ = closest_on_triangles(p[:, None], self.a[near], self.b[near], self.c[near])
        bound2 = (np.sqrt(np.sum((p[:, None] - q) ** 2, axis=-1).min(axis=1)) * (1 + 1e-9) + 1e-12) ** 2
        # Descend to the leaves whose box lies within each point's bound.
        pt, node = np.arange(len(p)), np.zeros(len(p), dtype=np.int64)
        leaf_pt, leaf_node = [], []
        while pt.size:
            gap = np.maximum(np.maximum(self.lo[node] - p[pt], p[pt] - self.hi[node]), 0.0)
            keep = np.sum(gap * gap, axis=1) <= bound2[pt]
            pt, node = pt[keep], node[keep]
            leaf = self.left[node] < 0
            leaf_pt.append(pt[leaf])
            leaf_node.append(node[leaf])
            pt, node = np.repeat(pt[~leaf], 2), (self.left[node[~leaf]][:, None] + np.arange(2)).ravel()
        leaf_node = np.concatenate(leaf_node)
        owner, tri = _expand(np.concatenate(leaf_pt), self.start[leaf_node], self.end[leaf_node] - self.start[leaf_node])
        q, feature = closest_on_triangles(p[owner], self.a[tri], self.b[tri], self.c[tri])
        dist2 = np.sum((p[owner] - q) ** 2, axis=-1)
        ranked = np.lexsort((self.order[tri], dist2, owner))
        first = ranked[np.flatnonzero(np.r_[True, np.diff(owner[ranked]) != 0])]
        return np.sqrt(dist2[first]), q[first], tri[first], feature[first]

    def outward_normal(self, points: np.ndarray) -> np.ndarray:
        sd, closest = self(points)
        d = (np.asarray(points) - closest) * np.sign(sd)[:, None]
        return d / np.maximum(np.linalg.norm(d, axis=-1, keepdims=True), 1e-12)


class LocalMeshDistance(MeshDistance):
    """:class:`MeshDistance` of the triangles within ``radius_m`` of ``center`` (a hand's reach).

    Distances and signs are exact for points within ``reach_m`` of the centre whose nearest surface
    point is closer than ``radius_m - reach_m`` (every nearer triangle is kept, with the whole
    mesh's pseudo-normals)."""

    def __init__(self, mesh: trimesh.Trimesh, center: np.ndarray, radius_m: float = 0.4):
        _check_closed(mesh)
        vertices, faces = np.asarray(mesh.vertices, dtype=np.float64), np.asarray(mesh.faces, dtype=np.int64)
        a, b, c = (vertices[faces[:, i]] for i in range(3))
        center = np.asarray(center, dtype=np.float64)
        near = np.linalg.norm(closest_on_triangles(center[None, None], a[None], b[None], c[None])[0][0] - center, axis=-1)
        keep = near <= radius_m
        self._build(vertices, faces[keep], pseudo_normals(mesh)[keep])
        self.kept = int(keep.sum())


def _expand(owner: np.ndarray, start: np.ndarray, count: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Flatten index ranges ``start[i]:start[i] + count[i]``, each tagged with ``owner[i]``."""
    total = int(count.sum())
    first = np.cumsum(count) - count
    return np.repeat(owner, count), np.arange(total) + np.repeat(start - first, count)


@dataclass(frozen=True)
class FingerGrasp:
    """The result of closing one hand. Angle arrays cover both hands (``hands.DOF_NAMES``); the other
    hand's entries are the start angles. Per-finger arrays are in ``hands.FINGERS`` order."""

    side: int
    angles: np.ndarray
    squeeze_angles: np.ndarray
    hand_rot: np.ndarray
    """(30, 4) the contact pose."""
    squeeze_hand_rot: np.ndarray
    """(30, 4) the pressed targets (PD targets, not a pose to display)."""
    tip_clearance_m: np.ndarray
    min_clearance_m: np.ndarray
    """Deepest point of each finger's capsules in the contact pose (negative: inside)."""
    in_contact: np.ndarray
    thumb_opposition: float


class _Hand:
    """One side's finger geometry against one object, for angle vectors of that hand."""

    def __init__(self, sdf: MeshDistance, wrist_pos: np.ndarray, wrist_rot: np.ndarray, side: int):
        self.sdf = sdf
        self.side = side
        self.wrist_pos = np.tile(np.asarray(wrist_pos, dtype=np.float64), (2, 1))
        self.wrist_rot = np.tile(np.asarray(wrist_rot, dtype=np.float64), (2, 1))
        self._t = np.linspace(0.0, 1.0, SAMPLES_PER_SEGMENT)

    def clearance(self, angles: np.ndarray, finger: int) -> tuple[np.ndarray, float, np.ndarray]:
        """Per-segment minimum clearance (3,), fingertip clearance and fingertip point of one finger."""
        a, b, radius = hands.finger_capsules(self.wrist_pos, self.wrist_rot, hands.angles_to_hand_rot(angles[None])[0])
        joints = self.side * hands.JOINTS_PER_HAND + 3 * finger + np.arange(3)
        pts = a[joints, None] + self._t[None, :, None] * (b - a)[joints, None]
        sd, _ = self.sdf(pts.reshape(-1, 3))
        seg = (sd.reshape(3, -1) - radius[joints, None]).min(axis=1)
        tip_clear = float(sd[-1] - radius[joints[-1]])
        return seg, tip_clear, pts[-1, -1]


def _flex_dofs(side: int, finger: int) -> np.ndarray:
    """(3,) the flexion DoF of each of the finger's joints (the thumb's CMC: its flexion hinge)."""
    joints = side * hands.JOINTS_PER_HAND + 3 * finger + np.arange(3)
    return np.array([np.flatnonzero((hands.DOF_JOINT == j) & (hands.DOF_KIND == "flex"))[0] for j in joints])


def _curl(hand: _Hand, start: np.ndarray, finger: int, gap_m: float, wrap: bool = False) -> np.ndarray:
    """Close one finger from ``start``; return its angles at first contact of each phalanx.

    With ``wrap``, one joint closes at a time, proximal first (the next starts when the one before
    touches or reaches its limit), so the proximal phalanx can reach a handle before the fingertip,
    sweeping round on a straight finger, lands on top of it."""
    dofs = _flex_dofs(hand.side, finger)
    span = hands.DOF_UPPER_RAD[dofs] - start[dofs]
    s = np.zeros(3)
    active = span > 0

    def at(curl):
        out = start.copy()
        out[dofs] = start[dofs] + curl * span
        return out

    def touching(curl, moving):
        return moving & (hand.clearance(at(curl), finger)[0] < gap_m)

    while active.any():
        # Segment i moves while any of joints 0..i does; the others' clearances are settled.
        moving = np.cumsum(active) > 0
        turning = (np.cumsum(active) == 1) & active if wrap else active
        step = np.where(turning, np.minimum(CURL_STEP, 1.0 - s), 0.0)
        hit = touching(s + step, moving)
        if not hit.any():
            s = s + step
            active &= s < 1.0 - 1e-9
            continue
        lo, hi = 0.0, 1.0
        for _ in range(BISECTION_STEPS):
            mid = 0.5 * (lo + hi)
            mid_hit = touching(s + mid * step, moving)
            if mid_hit.any():
                hi, hit = mid, mid_hit
            else:
                lo = mid
        s = s + lo * step
        # A touching phalanx stops itself and every joint proximal to it; distal joints go on.
        active[: np.flatnonzero(hit).max() + 1] = False
    return at(s)


THUMB_CLEAR_GRID = 9
"""Steps of the thumb's CMC abduction and flexion, each over its whole range, searched for a clear start."""


def _clear_thumb_start(hand: _Hand, start: np.ndarray, abd: int, flex: int) -> np.ndarray | None:
    """``start`` with the thumb's CMC abduction and flexion moved to the nearest pose (in radians)
    of a grid over their ranges that keeps the thumb ``TIP_BAND_M[0]`` or more off the object;
    None when none does."""
    grid = [
        (a, f)
        for a in np.linspace(hands.DOF_LOWER_RAD[abd], hands.DOF_UPPER_RAD[abd], THUMB_CLEAR_GRID)
        for f in np.linspace(hands.DOF_LOWER_RAD[flex], hands.DOF_UPPER_RAD[flex], THUMB_CLEAR_GRID)
    ]
    grid.sort(key=lambda af: (af[0] - start[abd]) ** 2 + (af[1] - start[flex]) ** 2)
    for a, f in grid:
        trial = start.copy()
        trial[abd], trial[flex] = a, f
        if hand.clearance(trial, 4)[0].min() >= TIP_BAND_M[0]:
            return trial
    return None


def _squeeze(hand: _Hand, contact: np.ndarray, finger: int, depth_m: float) -> np.ndarray:
    dofs = _flex_dofs(hand.side, finger)

    def at(delta):
        out = contact.copy()
        out[dofs] = np.minimum(contact[dofs] + delta, hands.DOF_UPPER_RAD[dofs])
        return out

    lo, hi = 0.0, MAX_SQUEEZE_RAD
    if hand.clearance(at(hi), finger)[0].min() > -depth_m:
        return at(hi)
    for _ in range(2 * BISECTION_STEPS):
        mid = 0.5 * (lo + hi)
        if hand.clearance(at(mid), finger)[0].min() > -depth_m:
            lo = mid
        else:
            hi = mid
    return at(hi)


def close_hand(
    object_mesh: trimesh.Trimesh,
    wrist_pos: np.ndarray,
    wrist_rot: np.ndarray,
    side: str,
    *,
    start_angles: np.ndarray | None = None,
    squeeze_depth_m: float = 0.006,
    gap_m: float = 0.0005,
    opposition_levels: int = 5,
    distance: MeshDistance | None = None,
    wrap: bool = False,
) -> FingerGrasp:
    """Close one hand's fingers onto an object.

    Args:
        object_mesh: watertight mesh at its world pose, metres.
        wrist_pos, wrist_rot: (3,), (4,) world pose of the hand's wrist body (skeleton joint 20 or 21).
        side: "L" or "R".
        start_angles: (42,) the open hand to close from (default: flat fingers, abduction and the
            thumb's twist at zero); a finger that already intersects the object there stays put.
        squeeze_depth_m: how far inside the surface the squeeze targets put each touching finger's
            deepest point.
        gap_m: clearance at which a phalanx counts as touching.
        opposition_levels: thumb opposition levels tried, evenly from 0 (in the palm plane) to 1.
        distance: the object's signed distance when already built (e.g. a :class:`LocalMeshDistance`
            around the wrist); default ``MeshDistance(object_mesh)``.
        wrap: a power grasp of a handle: each finger (and the thumb) closes one joint at a time,
            proximal first (:func:`_curl`), so the proximal and middle phalanges wrap the handle
            as well as the fingertip.
    """
    s = {"L": 0, "R": 1}[side]
    hand = _Hand(distance if distance is not None else MeshDistance(object_mesh), wrist_pos, wrist_rot, s)
    start = np.zeros(hands.NUM_FINGER_DOFS) if start_angles is None else np.asarray(start_angles, dtype=np.float64).copy()
    angles = start.copy()
    normals = []
    for f in range(4):
        closed = _curl(hand, start, f, gap_m, wrap)
        dofs = _flex_dofs(s, f)
        angles[dofs] = closed[dofs]
        seg, tip_clear, tip = hand.clearance(angles, f)
        if TIP_BAND_M[0] <= tip_clear <= TIP_BAND_M[1]:
            normals.append(hand.sdf.outward_normal(tip[None])[0])
    thumb = 4
    cmc = s * hands.JOINTS_PER_HAND + 12
    abd = np.flatnonzero((hands.DOF_JOINT == cmc) & (hands.DOF_KIND == "abd"))[0]
    twist = np.flatnonzero((hands.DOF_JOINT == cmc) & (hands.DOF_KIND == "twist"))[0]
    finger_normal = np.mean(normals, axis=0) if normals else np.zeros(3)
    best = None
    for level in np.linspace(0.0, 1.0, opposition_levels):
        trial = start.copy()
        trial[abd] = start[abd] + level * THUMB_OPPOSITION_ABD_RAD
        trial[twist] = start[twist] + level * THUMB_OPPOSITION_TWIST_RAD
        if hand.clearance(trial, thumb)[0].min() < TIP_BAND_M[0]:
            continue  # this opposition already drives the thumb into the object
        closed = _curl(hand, trial, thumb, gap_m, wrap)
        _, tip_clear, tip = hand.clearance(closed, thumb)
        touching = TIP_BAND_M[0] <= tip_clear <= TIP_BAND_M[1]
        # Prefer a touching thumb tip whose surface normal opposes the fingers' the most.
        score = (0 if touching else 1, float(hand.sdf.outward_normal(tip[None])[0] @ finger_normal) if touching else abs(tip_clear))
        if best is None or score < best[0]:
            best = (score, closed, level)
    thumb_dofs = np.flatnonzero(hands.DOF_JOINT // 3 == cmc // 3)
    opposition = 0.0
    if best is None:
        # Every opposition buries the thumb (GuitarPlay's fretting hand, its palm behind the neck:
        # 21.6 mm deep): start it instead from the clear CMC pose nearest the open hand.
        clear = _clear_thumb_start(hand, start, abd, _flex_dofs(s, thumb)[0])
        if clear is not None:
            best = (None, _curl(hand, clear, thumb, gap_m, wrap), 0.0)
    if best is not None:
        angles[thumb_dofs] = best[1][thumb_dofs]
        opposition = float(best[2])

    squeeze = angles.copy()
    tip_clear = np.empty(5)
    min_clear = np.empty(5)
    for f in range(5):
        seg, tip_clear[f], _ = hand.clearance(angles, f)
        min_clear[f] = seg.min()
        if TIP_BAND_M[0] <= tip_clear[f] <= TIP_BAND_M[1] or min_clear[f] < gap_m:
            dofs = _flex_dofs(s, f)
            squeeze[dofs] = _squeeze(hand, angles, f, squeeze_depth_m)[dofs]
    in_contact = (tip_clear >= TIP_BAND_M[0]) & (tip_clear <= TIP_BAND_M[1])
    return FingerGrasp(
        side=s,
        angles=angles,
        squeeze_angles=squeeze,
        hand_rot=hands.angles_to_hand_rot(angles[None])[0],
        squeeze_hand_rot=hands.angles_to_hand_rot(squeeze[None])[0],
        tip_clearance_m=tip_clear,
        min_clearance_m=min_clear,
        in_contact=in_contact,
        thumb_opposition=opposition,
    )


# ------------------------------------------------------------------ grasps along a reference motion

CONTACT_GAP_M = 0.02
"""A hand holds the object on the frames where its palm face is within this of the surface."""
BLEND_FRAMES = 5
"""Frames over which the hand turns from relaxed to its grasp before a contact span (and back after)."""
REUSE_POSITION_M = 0.0015
REUSE_ANGLE_DEG = 2.0
"""A key frame reuses an earlier key's closure when the object sits within these of it in the wrist's frame."""
HAND_REACH_RADIUS_M = 0.4
"""Closures see the object's triangles within this of the wrist (a fingertip reaches 0.2 m)."""


@dataclass(frozen=True)
class ReferenceGrasp:
    """Finger poses of a whole reference: what the hands show and what their PD targets press to."""

    hand_rot: np.ndarray
    """(T, 30, 4) the contact poses on the holding frames, relaxed elsewhere, blended between."""
    grip: np.ndarray
    """(T, 30, 4) the squeezed finger PD targets (the same blend)."""
    provenance: dict
    drive_hand_rot: np.ndarray | None = None
    """(T, 30, 4) with a separate ``drive``: the contact poses opened only where they enter the
    object from the drive's wrists (the fingers touching it, where an episode starts); None: the
    drive is the shown motion, and ``hand_rot`` is this."""


def _relative_pose(wrist_pos, wrist_rot, object_pos, object_rot):
    inv = rot.conjugate(wrist_rot)
    return rot.rotate(inv, object_pos - wrist_pos), rot.multiply(inv, object_rot)


class _WristInObject(NamedTuple):
    """Per frame: the object's pose in the wrist's frame, the wrist's in the object's, and the palm
    face's least signed distance to the object (m)."""

    rel_pos: np.ndarray  # (T, 3)
    rel_rot: np.ndarray  # (T, 4)
    pos: np.ndarray  # (T, 3)
    rot: np.ndarray  # (T, 4)
    palm_sd: np.ndarray  # (T,)


def _wrist_in_object(motion, body: int, palm_grid: np.ndarray, sdf: MeshDistance) -> _WristInObject:
    """The wrist ``body`` of ``motion`` against its object, frame by frame (:class:`_WristInObject`)."""
    rel_pos, rel_rot = _relative_pose(motion.joints[:, body], motion.global_rot[:, body], motion.object_pos, motion.object_rot)
    w_rot = rot.conjugate(rel_rot)
    w_pos = -rot.rotate(w_rot, rel_pos)
    palm = w_pos[:, None] + rot.rotate(w_rot[:, None], np.broadcast_to(palm_grid, (len(w_pos), *palm_grid.shape)))
    palm_sd, _ = sdf(palm.reshape(-1, 3))
    return _WristInObject(rel_pos, rel_rot, w_pos, w_rot, palm_sd.reshape(len(w_pos), -1).min(axis=1))


def _palm_face_grid(side: int) -> np.ndarray:
    """(15, 3) points on the palm face of one hand (3 across, 5 along), in its wrist frame."""
    c, h = hands.PALM_BOX_CENTER_LEFT_M, hands.PALM_BOX_HALF_M
    x, y = np.meshgrid(np.linspace(c[0] - 0.8 * h[0], c[0] + 0.8 * h[0], 3), np.linspace(c[1] - 0.9 * h[1], c[1] + 0.9 * h[1], 5))
    grid = np.stack([x.ravel(), y.ravel(), np.full(x.size, -hands.PALM_FACE_DEPTH_M)], axis=1)
    return grid if side == 0 else grid @ hands.MIRROR


def _blend_weights(mask: np.ndarray, blend: int) -> np.ndarray:
    """(T,) 1 on the masked frames, ramping linearly to 0 over ``blend`` frames outside them."""
    idx = np.flatnonzero(mask)
    if idx.size == 0:
        return np.zeros(mask.shape)
    dist = np.abs(np.arange(mask.size)[:, None] - idx[None]).min(axis=1)
    return np.clip(1.0 - dist / (blend + 1.0), 0.0, 1.0)


def _interpolate_keys(keys: np.ndarray, values: np.ndarray, num: int) -> np.ndarray:
    """(num, D) per-frame values, linear between key frames and held beyond the first and last."""
    t = np.arange(num)
    return np.stack([np.interp(t, keys, values[:, d]) for d in range(values.shape[1])], axis=1)


def finger_clearances(
    sdf: MeshDistance, wrist_pos: np.ndarray, wrist_rot: np.ndarray, angles: np.ndarray, side: int, fingers=range(5)
) -> np.ndarray:
    """(T, len(fingers)) each finger's least capsule clearance (m) on T frames of one hand: wrist
    poses (T, 3), (T, 4) in the frame of ``sdf``'s mesh and hinge angles (T, 42)."""
    fingers = list(fingers)
    num = len(angles)
    pos = np.repeat(np.asarray(wrist_pos, dtype=np.float64)[:, None], 2, axis=1)
    quat = np.repeat(np.asarray(wrist_rot, dtype=np.float64)[:, None], 2, axis=1)
    a, b, radius = hands.finger_capsules(pos, quat, hands.angles_to_hand_rot(angles))
    joints = (side * hands.JOINTS_PER_HAND + 3 * np.array(fingers)[:, None] + np.arange(3)).ravel()
    t = np.linspace(0.0, 1.0, SAMPLES_PER_SEGMENT)
    pts = a[:, joints, None] + t[None, None, :, None] * (b - a)[:, joints, None]
    sd, _ = sdf(pts.reshape(-1, 3))
    clear = sd.reshape(num, len(joints), -1).min(axis=2) - radius[joints]
    return clear.reshape(num, len(fingers), 3).min(axis=2)


def open_to_clear(
    sdf: MeshDistance,
    wrist_pos: np.ndarray,
    wrist_rot: np.ndarray,
    angles: np.ndarray,
    side: int,
    gap_m: float,
    open_unclearable: bool = True,
) -> np.ndarray:
    """Hinge angles (T, 42) with every finger of ``side`` that comes nearer the surface than
    ``gap_m`` on a frame opened (all its hinge angles scaled toward zero, straight and in the palm
    plane, the least that clears, by bisection) on that frame: a closure made at one key frame and
    interpolated along the motion goes through the object where the hand has moved relative to it,
    and a thumb set in opposition can start inside a large object (YogaBallHold's ball). A finger
    that does not clear even straight (the palm itself too near) is opened to the straight
    finger's clearance instead (BarbellLift's thumb, wrapped 3.9 mm into the bar, clears 4.35 mm
    straight beside a palm 4.5 mm off it), or, with ``open_unclearable=False``, left as it is (the
    pose a simulation starts in: straightened, UmbrellaWalk's handle finger lets go at once); one
    that is no nearer than straight is left as it is."""
    out = np.array(angles, dtype=np.float64, copy=True)
    clear = finger_clearances(sdf, wrist_pos, wrist_rot, out, side)
    for finger in range(5):
        bad = np.flatnonzero(clear[:, finger] < gap_m - 1e-4)
        if bad.size == 0:
            continue
        dofs = np.flatnonzero(hands.DOF_JOINT // 3 == side * 5 + finger)
        straight = out[bad].copy()
        straight[:, dofs] = 0.0
        at_straight = finger_clearances(sdf, wrist_pos[bad], wrist_rot[bad], straight, side, [finger])[:, 0]
        target = np.minimum(gap_m, at_straight) - 1e-4
        keep = clear[bad, finger] < target
        if not open_unclearable:
            keep &= at_straight >= gap_m - 1e-4
        bad, target = bad[keep], target[keep]
        if bad.size == 0:
            continue
        bent = out[np.ix_(bad, dofs)]
        lo, hi = np.zeros(bad.size), np.ones(bad.size)  # fraction of the flexion taken off: hi clears, lo does not
        for _ in range(OPEN_BISECTION_STEPS):
            mid = 0.5 * (lo + hi)
            trial = out[bad].copy()
            trial[:, dofs] = bent * (1.0 - mid)[:, None]
            ok = finger_clearances(sdf, wrist_pos[bad], wrist_rot[bad], trial, side, [finger])[:, 0] >= target
            hi, lo = np.where(ok, mid, hi), np.where(ok, lo, mid)
        out[np.ix_(bad, dofs)] = bent * (1.0 - hi)[:, None]
    return out


def grasp_reference(
    motion,
    object_mesh: trimesh.Trimesh,
    sides,
    key_frames,
    *,
    squeeze_depth_m: float = 0.006,
    clearance_m: float = 0.0,
    drive=None,
    progress=None,
    wrap_sides=(),
) -> ReferenceGrasp:
    """Close each holding hand's fingers onto the object along a reference motion.

    Args:
        motion: the reference ``HOIMotion`` (body and object poses).
        object_mesh: the object's watertight mesh in its own frame.
        sides: hand indices (0 left, 1 right) labelled in contact with the object.
        key_frames: frames at which to close (the milestones); of them, those where the palm holds
            the object (``CONTACT_GAP_M``) are used, or the middle holding frame when none is.
        squeeze_depth_m: depth of the squeezed PD targets (see :func:`close_hand`).
        clearance_m: how far the shown pose (``hand_rot``) stays off the surface: the closure is
            opened per frame to it (:func:`open_to_clear`: with 0, no finger goes through the
            object on any frame); the squeezed PD targets are the touching closure's.
        drive: the motion whose wrists the body's PD targets follow (the arms as placed, palms on
            the surface, where :mod:`reference_builder.clearance` shows them clear; default
            ``motion``). The fingers are closed, and the holding frames found, at its wrists, so
            that the squeezed targets fit the palm where the PD targets put it: closed at the
            cleared palm moved back along its normal instead, VolleyballHold's root-held grip
            dropped the ball at frame 12 of 90 (``benchmarks/grip.py``).
        progress: optional callable(str) told about each closure.
        wrap_sides: the hands that hold a handle in a power grasp (``close_hand``'s ``wrap``).

    The closure is done in the object's frame (the wrist pose relative to the object) and reused
    for a key frame whose relative pose is within ``REUSE_POSITION_M``/``REUSE_ANGLE_DEG`` of a
    closed one. On holding frames the angles are interpolated linearly between the keys.
    """
    num = motion.num_frames
    relaxed = np.tile(hands.RELAXED_ANGLES_RAD, (num, 1))
    angles, squeeze = relaxed.copy(), relaxed.copy()
    drive_angles = None if drive is None else relaxed.copy()
    sdf = MeshDistance(object_mesh)
    prov = {
        "backend": "finger-closure (reference_builder.finger_grasp)",
        "squeeze_depth_m": squeeze_depth_m,
        "clearance_m": clearance_m,
        "contact_gap_m": CONTACT_GAP_M,
        "blend_frames": BLEND_FRAMES,
        "hands": {},
    }
    key_frames = np.asarray(key_frames, dtype=int)
    for s in sides:
        side = hands.SIDES[s]
        body = hands.WRIST_BODIES[s]
        grid = _palm_face_grid(s)
        shown = _wrist_in_object(motion, body, grid, sdf)
        driven = shown if drive is None else _wrist_in_object(drive, body, grid, sdf)
        rel_pos, rel_rot, w_pos, w_rot, palm_sd = driven  # the closures are made at the drive's wrists
        holding = palm_sd < CONTACT_GAP_M
        name = "left" if s == 0 else "right"
        if not holding.any():
            prov["hands"][name] = {"holding_frames": 0}
            continue
        keys = [int(k) for k in key_frames if 0 <= k < num and holding[k]]
        if not keys:
            idx = np.flatnonzero(holding)
            keys = [int(idx[len(idx) // 2])]
        closed: list[tuple[int, FingerGrasp]] = []
        key_grasps, reused = [], []
        for k in keys:
            match = None
            for k0, g in closed:
                dp = np.linalg.norm(rel_pos[k] - rel_pos[k0])
                da = float(np.degrees(rot.angle_between(rel_rot[k], rel_rot[k0])))
                if dp <= REUSE_POSITION_M and da <= REUSE_ANGLE_DEG:
                    match = g
                    break
            if match is None:
                if progress is not None:
                    progress(f"{side} hand, frame {k}")
                local = LocalMeshDistance(object_mesh, w_pos[k], HAND_REACH_RADIUS_M)
                match = close_hand(
                    object_mesh, w_pos[k], w_rot[k], side, squeeze_depth_m=squeeze_depth_m, distance=local, wrap=s in wrap_sides
                )
                closed.append((k, match))
            else:
                reused.append(k)
            key_grasps.append(match)
        own = slice(s * hands.DOFS_PER_HAND, (s + 1) * hands.DOFS_PER_HAND)
        ka = np.stack([g.angles[own] for g in key_grasps])
        ks = np.stack([g.squeeze_angles[own] for g in key_grasps])
        weight = _blend_weights(holding, BLEND_FRAMES)[:, None]
        angles[:, own] = (1 - weight) * relaxed[:, own] + weight * _interpolate_keys(np.array(keys), ka, num)
        if drive_angles is not None:
            near = driven.palm_sd < HAND_REACH_RADIUS_M / 2
            drive_angles[:, own] = angles[:, own]
            drive_angles[near] = open_to_clear(sdf, driven.pos[near], driven.rot[near], drive_angles[near], s, 0.0, open_unclearable=False)
        near = shown.palm_sd < HAND_REACH_RADIUS_M / 2
        # Shown apart from a drive, the pose is only looked at: an unclearable finger opens too.
        angles[near] = open_to_clear(
            sdf, shown.pos[near], shown.rot[near], angles[near], s, clearance_m, open_unclearable=drive is not None
        )
        squeeze[:, own] = (1 - weight) * relaxed[:, own] + weight * _interpolate_keys(np.array(keys), ks, num)
        idx = np.flatnonzero(holding)
        prov["hands"][name] = {
            "holding_frames": int(holding.sum()),
            "holding_span": [int(idx[0]), int(idx[-1])],
            "key_frames": keys,
            "closures": len(closed),
            "reused_frames": reused,
            "fingers_touching": [int(g.in_contact.sum()) for g in key_grasps],
            "thumb_opposition": [round(g.thumb_opposition, 2) for g in key_grasps],
            "closure": "wrap (proximal first)" if s in wrap_sides else "coupled",
            "min_clearance_mm": [round(1000 * float(g.min_clearance_m.min()), 2) for g in key_grasps],
        }
    drive_hand_rot = None if drive_angles is None else hands.angles_to_hand_rot(drive_angles)
    return ReferenceGrasp(hands.angles_to_hand_rot(angles), hands.angles_to_hand_rot(squeeze), prov, drive_hand_rot)
