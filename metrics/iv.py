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
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from metrics._pose import object_pose_arrays
from metrics._validate import positive
from metrics.sdf import LRUCache, cache_dir, check_mesh, load_or_build_npz
from zerohoi_env import body, objects
from zerohoi_env import rotations as rot

IV_PITCH_M = 0.005
VOXEL_CACHE_VERSION = 1
_M3_TO_CM3 = 1e6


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


def _motion_pose(motion, object_pos, object_rot):
    if object_pos is None:
        if not motion.has_object:
            raise ValueError("motion has no object pose (object_pos/object_rot); IV needs one")
        object_pos, object_rot = motion.object_pos, motion.object_rot
    return object_pose_arrays(object_pos, object_rot, motion.num_frames)


def iv_per_frame_cm3(
    motion, object_mesh, pitch_m: float = IV_PITCH_M, filled: bool = False, object_pos=None, object_rot=None
) -> np.ndarray:
    """(T,) IV of each frame in cm^3 (see module docstring). Hands are posed from the motion's
    rotations, or from its elbow, wrist and hand joints for a joints-only motion. The object
    pose defaults to the motion's."""
    pos, q = _motion_pose(motion, object_pos, object_rot)
    voxels = object_voxels(object_mesh, pitch_m, filled)
    counts = voxels_in_hands_per_frame(voxels, motion.joints, motion.global_rot, pos, q, pitch_m)
    return counts * pitch_m**3 * _M3_TO_CM3


def interpenetration_volume(motion, object_mesh, pitch_m: float = IV_PITCH_M, *, filled: bool = False) -> float:
    """IV of a sequence: the mean over frames of :func:`iv_per_frame_cm3`, cm^3 (surface voxels,
    the field's rule; ``filled=True`` for the solid variant)."""
    return float(iv_per_frame_cm3(motion, object_mesh, pitch_m, filled).mean())


def interpenetration_volume_max(motion, object_mesh, pitch_m: float = IV_PITCH_M, *, filled: bool = False) -> float:
    """The largest per-frame IV of a sequence, cm^3."""
    return float(iv_per_frame_cm3(motion, object_mesh, pitch_m, filled).max())
