"""Hand-object interpenetration volume (IV), the ObMan / ContactOpt voxel rule on our hand volumes.

ContactOpt (Grady et al., 2021) reports ObMan's intersection volume: the object mesh is voxelised
at a 0.5 cm pitch with trimesh (``mesh.voxelized(pitch).points``: the centres of the *surface*
voxels, not filled), the centres inside the closed MANO hand mesh are counted, and the count times
pitch^3 is the volume. :func:`intersection_volume_cm3` is that rule literally, for one frame and
any closed hand mesh. The MANO hand is a licensed model, so our IV uses our own hand volumes
(below): comparable in kind with published IV numbers, not digit for digit, hence the definition
names ``IV@zerohoi-hand-v2`` (articulated hands) and ``IV@zerohoi-hand-v1`` (rigid boxes).

Because only surface voxels count, IV measures the object's surface shell (one voxel thick)
inside the hand: a hand pushed 2 cm into a solid box scores the same as one pushed 0.5 cm (the
tests' case: 72 cm^3 for true overlaps of 41 and 254 cm^3).
That is the field's number; the ``filled=True`` variant counts the solid object and approaches
the true overlap volume, and :func:`intersection_volume_exact_cm3` (a manifold3d boolean) is the
exact cross-check used in the tests.

For a sequence, the voxels are computed once per object in its own frame (cached in memory and on
disk by content hash) and each frame's hand volumes are mapped into that frame; the voxels of the
lattice cells (v1) or blocks (v2) that each volume's bounding box meets are the candidates, and
the analytic inside test decides. A voxel inside several volumes of a hand, or inside both hands,
counts once.

Two hand models (``hand_model``), each its own definition:

* ``"v2"`` (``IV@zerohoi-hand-v2``, the default and the ``IV`` of :func:`metrics.score`): the
  articulated hands of :mod:`zerohoi_env.hands`, each a palm box on the wrist and 15 finger
  capsules posed by the motion's ``hand_rot`` (the relaxed hand where it has none), with the inside
  test of :func:`zerohoi_env.hands.points_in_hands`. The candidates of each primitive are the
  voxels of the lattice blocks (``BLOCK_CELLS`` cells a side) its bounding box meets, tested in a
  loop compiled with numba on first use (:func:`voxels_in_articulated_hands_per_frame`).
* ``"v1"`` (``IV@zerohoi-hand-v1``): the rigid hand boxes of :mod:`zerohoi_env.body` (a palm box and
  a finger box per hand), :func:`voxels_in_hands_per_frame`; kept so that old results can be
  recomputed and compared.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from metrics._pose import object_pose_arrays
from metrics._validate import positive
from metrics.sdf import LRUCache, cache_dir, check_mesh, load_or_build_npz
from zerohoi_env import body, hands, objects
from zerohoi_env import rotations as rot
from zerohoi_env.skeleton import L_WRIST, R_WRIST

IV_PITCH_M = 0.005
VOXEL_CACHE_VERSION = 1
_M3_TO_CM3 = 1e6
HAND_MODELS = ("v1", "v2")
"""``hand_model`` values: v1 the rigid hand boxes (``IV@zerohoi-hand-v1``), v2 the articulated hands
(``IV@zerohoi-hand-v2``)."""
DEFAULT_HAND_MODEL = "v2"
BLOCK_CELLS = 2
"""Edge of the v2 candidate blocks in lattice cells (1 cm at the 0.5 cm pitch; 1 to 4 measured, 2 and 3 fastest)."""
CHUNK_FRAMES = 1024
"""Frames whose v2 hand primitives are posed together (bounds the memory)."""


def _hand_list(hand_mesh) -> list:
    meshes = list(hand_mesh) if isinstance(hand_mesh, Sequence) else [hand_mesh]
    if not meshes:
        raise ValueError("hand_mesh: give a closed trimesh or a sequence of them")
    return [check_mesh(m, "hand_mesh") for m in meshes]


def intersection_volume_cm3(hand_mesh, object_mesh, pitch_m: float = IV_PITCH_M) -> float:
    """IV of one frame, the ObMan rule: object surface voxel centres inside the hand, times pitch^3.

    Args:
        hand_mesh: a closed ``trimesh.Trimesh`` (or a sequence of them, e.g. both hands; a voxel
            inside several counts once), in the same world frame as ``object_mesh``.
        object_mesh: closed ``trimesh.Trimesh`` of the posed object.
        pitch_m: voxel edge length (0.005 m, as ObMan / ContactOpt).

    Returns:
        The volume in cm^3. trimesh's ray-based ``contains`` makes this slow for large hand
        meshes; it is the reference rule, :func:`interpenetration_volume` the fast path.
    """
    pitch_m = positive(pitch_m, "pitch_m")
    hands = _hand_list(hand_mesh)
    points = check_mesh(object_mesh).voxelized(pitch_m).points
    inside = np.zeros(len(points), dtype=bool)
    for hand in hands:
        inside |= hand.contains(points)
    return float(inside.sum() * pitch_m**3 * _M3_TO_CM3)


def intersection_volume_exact_cm3(hand_mesh, object_mesh) -> float:
    """Exact volume of (union of hand meshes) ∩ object, cm^3, by a manifold3d boolean."""
    import trimesh

    hands = _hand_list(hand_mesh)
    obj = check_mesh(object_mesh)
    hand = hands[0] if len(hands) == 1 else trimesh.boolean.union(hands, engine="manifold")
    overlap = trimesh.boolean.intersection([hand, obj], engine="manifold")
    if overlap is None or overlap.is_empty or len(overlap.faces) == 0:
        return 0.0
    return float(abs(overlap.volume) * _M3_TO_CM3)


_VOXELS = LRUCache(maxsize=32)


def object_voxels(object_mesh, pitch_m: float = IV_PITCH_M, filled: bool = False, use_disk_cache: bool = True) -> np.ndarray:
    """(N, 3) voxel centres of the object in its own frame: surface voxels, or solid with ``filled``.

    trimesh places voxel centres on multiples of the pitch. Cached in memory and on disk by the
    mesh's content hash.
    """
    pitch_m = positive(pitch_m, "pitch_m")
    mesh = check_mesh(object_mesh)
    key = (objects.mesh_hash(mesh), float(pitch_m), bool(filled), VOXEL_CACHE_VERSION)
    if key in _VOXELS:
        return _VOXELS.get(key)
    path = cache_dir() / f"voxels_v{VOXEL_CACHE_VERSION}_{key[0]}_{pitch_m:g}_{'solid' if filled else 'surface'}.npz"

    def build() -> dict[str, np.ndarray]:
        grid = mesh.voxelized(pitch_m)
        return {"points": np.asarray((grid.fill() if filled else grid).points, dtype=np.float64)}

    points = load_or_build_npz(path, ("points",), build, use_disk_cache)["points"]
    _VOXELS.put(key, points)
    return points


def voxel_lattice(voxels_local: np.ndarray, pitch_m: float) -> tuple[np.ndarray, np.ndarray]:
    """A dense index of voxel centres that lie on a lattice of spacing ``pitch_m``.

    Returns ``(origin (3,), grid)``: ``grid[i, j, k]`` is the row of ``voxels_local`` at
    ``origin + pitch_m * (i, j, k)``, or -1 where the object has no voxel. Memory is 4 bytes per
    cell of the object's bounding lattice (8 MB for a 0.5 m cube at 0.5 cm).
    """
    origin = voxels_local.min(axis=0)
    idx = np.round((voxels_local - origin) / pitch_m).astype(np.int64)
    if np.abs(origin + idx * pitch_m - voxels_local).max() > 1e-6 * pitch_m + 1e-12:
        raise ValueError("voxels_local: voxel centres are not on a lattice of the given pitch")
    grid = np.full(tuple(idx.max(axis=0) + 1), -1, dtype=np.int32)
    grid[tuple(idx.T)] = np.arange(len(voxels_local), dtype=np.int32)
    return origin, grid


def voxels_in_hands_per_frame(
    voxels_local: np.ndarray,
    joints: np.ndarray,
    global_rot: np.ndarray | None,
    object_pos: np.ndarray,
    object_rot: np.ndarray,
    pitch_m: float = IV_PITCH_M,
) -> np.ndarray:
    """(T,) number of object-frame voxel centres inside either hand volume in each frame.

    Each hand box is mapped into the object frame; the lattice cells of its bounding box there
    are the candidates (a slice of :func:`voxel_lattice`'s grid), and the analytic box test of
    :mod:`zerohoi_env.body` (inside when ``|R^T (p - c)| <= half`` on every axis) decides.
    """
    num_frames, num_voxels = joints.shape[0], len(voxels_local)
    if num_voxels == 0:
        return np.zeros(num_frames, dtype=np.int64)
    origin, grid = voxel_lattice(voxels_local, pitch_m)
    centers, rotations, half, _ = body.hand_boxes(joints, global_rot)  # (T, 4, 3), (T, 4, 3, 3), (4, 3)
    r_obj = rot.to_matrix(object_rot)
    c_local = np.einsum("tji,tkj->tki", r_obj, centers - object_pos[:, None])
    r_local = np.einsum("tji,tkjl->tkil", r_obj, rotations)  # box axes in the object frame
    extent = np.einsum("tkij,kj->tki", np.abs(r_local), half)  # half extents of each box's AABB
    lo = np.maximum(np.ceil((c_local - extent - origin) / pitch_m - 1e-9).astype(np.int64), 0)
    hi = np.minimum(np.floor((c_local + extent - origin) / pitch_m + 1e-9).astype(np.int64) + 1, grid.shape)
    counts = np.zeros(num_frames, dtype=np.int64)
    mark = np.zeros(num_voxels, dtype=bool)  # a voxel inside two boxes of a frame counts once
    meets = np.all(hi > lo, axis=-1)  # (T, 4): the box's bounding box overlaps the lattice
    for t in np.flatnonzero(meets.any(axis=1)):
        for k in np.flatnonzero(meets[t]):
            (a0, a1, a2), (b0, b1, b2) = lo[t, k], hi[t, k]
            ids = grid[a0:b0, a1:b1, a2:b2].ravel()
            ids = ids[ids >= 0]
            local = (voxels_local[ids] - c_local[t, k]) @ r_local[t, k]
            mark[ids[np.all(np.abs(local) <= half[k], axis=1)]] = True
        hit = np.flatnonzero(mark)
        counts[t] = hit.size
        mark[hit] = False
    return counts


def voxel_blocks(voxels_local: np.ndarray, pitch_m: float, block_cells: int = BLOCK_CELLS) -> dict[str, np.ndarray]:
    """The voxels grouped by lattice block: blocks of ``block_cells`` lattice cells a side.

    Returns ``origin`` (3,), ``shape`` (3,) (cells of the lattice), ``block_shape`` (3,), ``order``
    (N,) (voxel rows sorted by flat block index), ``points`` (the voxels in that order), ``start``
    and ``count`` (one per block: where its voxels begin in ``order`` and how many).
    """
    origin = voxels_local.min(axis=0)
    idx = np.round((voxels_local - origin) / pitch_m).astype(np.int64)
    if np.abs(origin + idx * pitch_m - voxels_local).max() > 1e-6 * pitch_m + 1e-12:
        raise ValueError("voxels_local: voxel centres are not on a lattice of the given pitch")
    shape = idx.max(axis=0) + 1
    block_shape = (shape - 1) // block_cells + 1
    flat = np.ravel_multi_index(tuple((idx // block_cells).T), tuple(block_shape))
    order = np.argsort(flat, kind="stable")
    count = np.bincount(flat, minlength=int(np.prod(block_shape)))
    return {
        "origin": origin,
        "shape": shape,
        "block_shape": block_shape,
        "order": order,
        "points": np.ascontiguousarray(voxels_local[order]),
        "start": np.cumsum(count) - count,
        "count": count,
    }


def _count_inside(pair_frame, lo, hi, is_box, a, ab, radius, c, rotation, half, blocks, block_cells, stamp, counts):
    """For each (frame, primitive) pair: test the voxels of the blocks its lattice range [lo, hi)
    meets and count those inside, once per frame (``stamp[v]`` holds the last frame that counted
    voxel v). The inside tests are :func:`zerohoi_env.hands.points_in_hands`' arithmetic."""
    block_shape, order, points, start, count = blocks
    for p in range(pair_frame.shape[0]):
        t = pair_frame[p]
        for bx in range(lo[p, 0] // block_cells, (hi[p, 0] - 1) // block_cells + 1):
            for by in range(lo[p, 1] // block_cells, (hi[p, 1] - 1) // block_cells + 1):
                for bz in range(lo[p, 2] // block_cells, (hi[p, 2] - 1) // block_cells + 1):
                    blk = (bx * block_shape[1] + by) * block_shape[2] + bz
                    for i in range(start[blk], start[blk] + count[blk]):
                        v = order[i]
                        if stamp[v] == t:
                            continue
                        inside = True
                        if is_box[p]:
                            for ax in range(3):
                                local = 0.0
                                for j in range(3):
                                    local += (points[i, j] - c[p, j]) * rotation[p, j, ax]
                                if abs(local) > half[p, ax]:
                                    inside = False
                                    break
                        else:
                            d0, d1, d2 = points[i, 0] - a[p, 0], points[i, 1] - a[p, 1], points[i, 2] - a[p, 2]
                            u = (d0 * ab[p, 0] + d1 * ab[p, 1] + d2 * ab[p, 2]) / (ab[p, 0] ** 2 + ab[p, 1] ** 2 + ab[p, 2] ** 2)
                            u = min(max(u, 0.0), 1.0)
                            e0, e1, e2 = d0 - u * ab[p, 0], d1 - u * ab[p, 1], d2 - u * ab[p, 2]
                            inside = math.sqrt(e0 * e0 + e1 * e1 + e2 * e2) <= radius[p]
                        if inside:
                            stamp[v] = t
                            counts[t] += 1


_COMPILED: dict = {}


def _count_inside_compiled():
    """:func:`_count_inside` compiled with numba on first use (cached on disk where numba finds a
    writable folder), so that importing :mod:`metrics` does not import numba."""
    if "kernel" not in _COMPILED:
        from numba import njit

        try:
            _COMPILED["kernel"] = njit(cache=True)(_count_inside)
        except RuntimeError:  # no writable cache folder
            _COMPILED["kernel"] = njit(_count_inside)
    return _COMPILED["kernel"]


def voxels_in_articulated_hands_per_frame(
    voxels_local: np.ndarray,
    wrist_pos: np.ndarray,
    wrist_rot: np.ndarray,
    hand_rot: np.ndarray,
    object_pos: np.ndarray,
    object_rot: np.ndarray,
    pitch_m: float = IV_PITCH_M,
    block_cells: int = BLOCK_CELLS,
) -> np.ndarray:
    """(T,) number of object-frame voxel centres inside either articulated hand in each frame (v2).

    Args:
        voxels_local: (N, 3) voxel centres in the object frame, on a lattice of ``pitch_m``.
        wrist_pos, wrist_rot: (T, 2, 3) and (T, 2, 4) world poses of ``L_Wrist`` and ``R_Wrist``.
        hand_rot: (T, 30, 4) local finger rotations (:mod:`zerohoi_env.hands`).
        object_pos, object_rot: (T, 3) and (T, 4) object pose.

    Each hand's palm box and 15 finger capsules (:func:`zerohoi_env.hands.palm_boxes`,
    :func:`~zerohoi_env.hands.finger_capsules`) are mapped into the object frame; the voxels of
    the lattice blocks that each primitive's bounding box meets are its candidates, and the
    inside test of :func:`zerohoi_env.hands.points_in_hands` (distance to the capsule's segment
    <= radius; ``|R^T (p - c)| <= half`` for the box) decides, in a compiled loop. A voxel inside
    several primitives of a frame counts once.
    """
    wrist_pos, wrist_rot, hand_rot, _ = hands._wrist_arrays(wrist_pos, wrist_rot, hand_rot)
    num_frames, num_voxels = wrist_pos.shape[0], len(voxels_local)
    counts = np.zeros(num_frames, dtype=np.int64)
    if num_voxels == 0 or num_frames == 0:
        return counts
    blocks = voxel_blocks(voxels_local, pitch_m, block_cells)
    origin, shape = blocks["origin"], blocks["shape"]
    packed = tuple(blocks[k] for k in ("block_shape", "order", "points", "start", "count"))
    kernel = _count_inside_compiled()
    stamp = np.full(num_voxels, -1, dtype=np.int64)
    num_caps = hands.NUM_FINGER_JOINTS
    is_box = np.arange(num_caps + 2) >= num_caps
    for s in range(0, num_frames, CHUNK_FRAMES):
        e = min(s + CHUNK_FRAMES, num_frames)
        a, b, radius = hands.finger_capsules(wrist_pos[s:e], wrist_rot[s:e], hand_rot[s:e])
        centers, rotations, half = hands.palm_boxes(wrist_pos[s:e], wrist_rot[s:e])
        r_obj, pos = rot.to_matrix(object_rot[s:e]), object_pos[s:e, None]
        a_l = np.einsum("tji,tkj->tki", r_obj, a - pos)
        b_l = np.einsum("tji,tkj->tki", r_obj, b - pos)
        c_l = np.einsum("tji,tkj->tki", r_obj, centers - pos)
        r_l = np.einsum("tji,tkjl->tkil", r_obj, rotations)  # box axes in the object frame
        extent = np.einsum("tkij,kj->tki", np.abs(r_l), half)
        box_lo = np.concatenate([np.minimum(a_l, b_l) - radius[:, None], c_l - extent], axis=1)  # (t, 32, 3)
        box_hi = np.concatenate([np.maximum(a_l, b_l) + radius[:, None], c_l + extent], axis=1)
        lo = np.maximum(np.ceil((box_lo - origin) / pitch_m - 1e-9).astype(np.int64), 0)
        hi = np.minimum(np.floor((box_hi - origin) / pitch_m + 1e-9).astype(np.int64) + 1, shape)
        frame, prim = np.nonzero(np.all(hi > lo, axis=-1))
        if frame.size == 0:
            continue
        # One row per primitive, capsules then boxes, padded with the other kind's fields.
        n = e - s
        pa = np.concatenate([a_l, c_l], axis=1)  # a capsule's start, a box's centre
        pab = np.concatenate([b_l - a_l, np.zeros((n, 2, 3))], axis=1)
        prad = np.concatenate([radius, np.zeros(2)])
        prot = np.concatenate([np.zeros((n, num_caps, 3, 3)), r_l], axis=1)
        phalf = np.concatenate([np.zeros((num_caps, 3)), half])
        kernel(
            frame + s,
            lo[frame, prim],
            hi[frame, prim],
            is_box[prim],
            pa[frame, prim],
            pab[frame, prim],
            prad[prim],
            pa[frame, prim],
            prot[frame, prim],
            phalf[prim],
            packed,
            block_cells,
            stamp,
            counts,
        )
    return counts


def wrist_poses(motion) -> tuple[np.ndarray, np.ndarray]:
    """(T, 2, 3) and (T, 2, 4) world poses of ``L_Wrist`` and ``R_Wrist``: the motion's rotations,
    or for a joints-only motion the palm orientation v1 uses (:func:`zerohoi_env.body.hand_rotations_from_joints`)."""
    joints = motion.joints
    wrists = [L_WRIST, R_WRIST]
    q = motion.global_rot[:, wrists] if motion.global_rot is not None else body.hand_rotations_from_joints(joints)[:, [0, 2]]
    return joints[:, wrists], q


def _check_hand_model(hand_model: str) -> str:
    if hand_model not in HAND_MODELS:
        raise ValueError(f"hand_model: expected one of {', '.join(HAND_MODELS)}, got {hand_model!r}")
    return hand_model


def _motion_pose(motion, object_pos, object_rot):
    if object_pos is None:
        if not motion.has_object:
            raise ValueError("motion has no object pose (object_pos/object_rot); IV needs one")
        object_pos, object_rot = motion.object_pos, motion.object_rot
    return object_pose_arrays(object_pos, object_rot, motion.num_frames)


def iv_per_frame_cm3(
    motion,
    object_mesh,
    pitch_m: float = IV_PITCH_M,
    filled: bool = False,
    object_pos=None,
    object_rot=None,
    hand_model: str = DEFAULT_HAND_MODEL,
) -> np.ndarray:
    """(T,) IV of each frame in cm^3 (see module docstring). Hands are posed from the motion's
    rotations, or from its elbow, wrist and hand joints for a joints-only motion; with
    ``hand_model="v2"`` the fingers from its ``hand_rot`` (the relaxed hand where it has none).
    The object pose defaults to the motion's."""
    _check_hand_model(hand_model)
    pos, q = _motion_pose(motion, object_pos, object_rot)
    voxels = object_voxels(object_mesh, pitch_m, filled)
    if hand_model == "v1":
        counts = voxels_in_hands_per_frame(voxels, motion.joints, motion.global_rot, pos, q, pitch_m)
    else:
        wrist_pos, wrist_rot = wrist_poses(motion)
        counts = voxels_in_articulated_hands_per_frame(voxels, wrist_pos, wrist_rot, motion.hand_rot_or_relaxed, pos, q, pitch_m)
    return counts * pitch_m**3 * _M3_TO_CM3


def interpenetration_volume(
    motion, object_mesh, pitch_m: float = IV_PITCH_M, *, filled: bool = False, hand_model: str = DEFAULT_HAND_MODEL
) -> float:
    """IV of a sequence: the mean over frames of :func:`iv_per_frame_cm3`, cm^3 (surface voxels,
    the field's rule; ``filled=True`` for the solid variant; ``hand_model="v1"`` for the rigid
    hand boxes of ``IV@zerohoi-hand-v1``)."""
    return float(iv_per_frame_cm3(motion, object_mesh, pitch_m, filled, hand_model=hand_model).mean())


def interpenetration_volume_max(
    motion, object_mesh, pitch_m: float = IV_PITCH_M, *, filled: bool = False, hand_model: str = DEFAULT_HAND_MODEL
) -> float:
    """The largest per-frame IV of a sequence, cm^3."""
    return float(iv_per_frame_cm3(motion, object_mesh, pitch_m, filled, hand_model=hand_model).max())
