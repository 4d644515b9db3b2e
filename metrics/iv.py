"""Hand-object interpenetration volume (IV), the ObMan / ContactOpt voxel rule on our hand volumes.

ContactOpt (Grady et al., 2021) reports ObMan's intersection volume: the object mesh is voxelised
at a 0.5 cm pitch with trimesh (``mesh.voxelized(pitch).points``: the centres of the *surface*
voxels, not filled), the centres inside the closed MANO hand mesh are counted, and the count times
pitch^3 is the volume. :func:`intersection_volume_cm3` is that rule literally, for one frame and
any closed hand mesh. The MANO hand is a licensed model, so our IV uses the hand volumes of
:mod:`zerohoi_env.body` (a palm box and a finger box per hand): comparable in kind with published
IV numbers, not digit for digit, hence its definition name ``IV@zerohoi-hand-v1``.

Because only surface voxels count, IV measures the object's surface shell (one voxel thick)
inside the hand: a hand pushed 2 cm into a solid box scores the same as one pushed 0.5 cm (the
tests' case: 72 cm^3 for true overlaps of 41 and 254 cm^3).
That is the field's number; the ``filled=True`` variant counts the solid object and approaches
the true overlap volume, and :func:`intersection_volume_exact_cm3` (a manifold3d boolean) is the
exact cross-check used in the tests.

For a sequence, the voxels are computed once per object in its own frame (cached in memory and on
disk by content hash) and each frame's hand boxes are mapped into that frame; the voxel-lattice
cells of each box's bounding box are the candidates, and the analytic box test decides. A voxel
inside both the palm and the finger box of a hand, or inside both hands, counts once.

Two hand models (``hand_model``), each its own definition:

* ``"v2"`` (``IV@zerohoi-hand-v2``, the default and the ``IV`` of :func:`metrics.score`): the
  articulated hands of :mod:`zerohoi_env.hands`, each a palm box on the wrist and 15 finger
  capsules posed by the motion's ``hand_rot`` (the relaxed hand where it has none), with the inside
  test of :func:`zerohoi_env.hands.points_in_hands`. The candidates of each primitive are the
  voxels of the lattice blocks (``BLOCK_CELLS`` cells a side) its bounding box meets, gathered for
  many frames at once (:func:`voxels_in_articulated_hands_per_frame`).
* ``"v1"`` (``IV@zerohoi-hand-v1``): the rigid hand boxes of :mod:`zerohoi_env.body` (a palm box and
  a finger box per hand), :func:`voxels_in_hands_per_frame`; kept so that old results can be
  recomputed and compared.
"""

from __future__ import annotations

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
"""Edge of the v2 candidate blocks in lattice cells (1 cm at the 0.5 cm pitch; 1 to 8 measured, 2 and 3 fastest)."""
CHUNK_FRAMES = 256
"""Frames whose v2 candidates are gathered and tested together (at most; bounds the memory)."""
_MARK_CELLS = 1 << 23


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


def _ragged_arange(counts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For counts (P,): the owner row of every item and the item's position within its row."""
    owner = np.repeat(np.arange(len(counts)), counts)
    return owner, np.arange(len(owner)) - np.repeat(np.cumsum(counts) - counts, counts)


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


def _candidates(blocks: dict[str, np.ndarray], lo: np.ndarray, hi: np.ndarray, block_cells: int) -> tuple[np.ndarray, np.ndarray]:
    """The voxels of the blocks that lattice ranges [lo, hi) (P, 3) meet: (range row, position in
    ``blocks["order"]``) of each, grouped by range row."""
    blo = lo // block_cells
    dims = (hi - 1) // block_cells + 1 - blo
    pair, off = _ragged_arange(np.prod(dims, axis=1))
    d1, d2 = dims[pair, 1], dims[pair, 2]
    off, k = np.divmod(off, d2)
    i, j = np.divmod(off, d1)
    bs = blocks["block_shape"]
    b = blo[pair]
    flat = ((b[:, 0] + i) * bs[1] + b[:, 1] + j) * bs[2] + b[:, 2] + k
    count = blocks["count"][flat]
    keep = count > 0
    pair, flat, count = pair[keep], flat[keep], count[keep]
    owner, off = _ragged_arange(count)
    return pair[owner], blocks["start"][flat][owner] + off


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
    <= radius; ``|R^T (p - c)| <= half`` for the box) decides. A voxel inside several primitives
    of a frame counts once.
    """
    wrist_pos, wrist_rot, hand_rot, _ = hands._wrist_arrays(wrist_pos, wrist_rot, hand_rot)
    num_frames, num_voxels = wrist_pos.shape[0], len(voxels_local)
    counts = np.zeros(num_frames, dtype=np.int64)
    if num_voxels == 0 or num_frames == 0:
        return counts
    blocks = voxel_blocks(voxels_local, pitch_m, block_cells)
    origin, shape, points = blocks["origin"], blocks["shape"], blocks["points"]
    num_caps = hands.NUM_FINGER_JOINTS
    chunk = int(np.clip(_MARK_CELLS // num_voxels, 1, CHUNK_FRAMES))
    mark = np.zeros((chunk, num_voxels), dtype=bool)  # a voxel inside several primitives of a frame counts once
    for s in range(0, num_frames, chunk):
        e = min(s + chunk, num_frames)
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
        meets = np.all(hi > lo, axis=-1)
        hit_frames, hit_rows = [], []
        # capsules: distance from the segment a-b <= radius
        frame, prim = np.nonzero(meets[:, :num_caps])
        if frame.size:
            pair, row = _candidates(blocks, lo[frame, prim], hi[frame, prim], block_cells)
            ca = a_l[frame, prim]
            ab = b_l[frame, prim] - ca
            ab2 = np.einsum("ij,ij->i", ab, ab)[pair]
            ap = points[row] - ca[pair]
            dot = np.einsum("ij,ij->i", ap, ab[pair])
            u = np.clip(dot / ab2, 0.0, 1.0)  # the closest point of the segment, a + u (b - a)
            dist2 = np.einsum("ij,ij->i", ap, ap) - 2.0 * u * dot + u * u * ab2
            inside = dist2 <= (radius[prim] ** 2)[pair]
            hit_frames.append(frame[pair[inside]])
            hit_rows.append(row[inside])
        # palm boxes: |R^T (p - c)| <= half on every axis
        frame, prim = np.nonzero(meets[:, num_caps:])
        if frame.size:
            pair, row = _candidates(blocks, lo[frame, prim + num_caps], hi[frame, prim + num_caps], block_cells)
            local = np.einsum("nj,nji->ni", points[row] - c_l[frame, prim][pair], r_l[frame, prim][pair])
            inside = np.all(np.abs(local) <= half[prim][pair], axis=1)
            hit_frames.append(frame[pair[inside]])
            hit_rows.append(row[inside])
        if hit_frames:
            ft, rows = np.concatenate(hit_frames), np.concatenate(hit_rows)
            mark[ft, rows] = True
            counts[s:e] = np.count_nonzero(mark[: e - s], axis=1)
            mark[ft, rows] = False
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
