"""Hand-object interpenetration volume (IV), the ObMan / ContactOpt voxel rule on our hand volumes.

ContactOpt (Grady et al., 2021) reports ObMan's intersection volume: the object mesh is voxelised
at a 0.5 cm pitch with trimesh (``mesh.voxelized(pitch).points``: the centres of the *surface*
voxels, not filled), the centres inside the closed MANO hand mesh are counted, and the count times
pitch^3 is the volume. :func:`intersection_volume_cm3` is that rule literally, for one frame and
any closed hand mesh. The MANO hand is a licensed model, so our IV uses the hand volumes of
:mod:`zerohoi_env.body` (a palm box and a finger box per hand): comparable in kind with published
IV numbers, not digit for digit, hence its definition name ``IV@zerohoi-hand-v1``.

Because only surface voxels count, IV measures the object's surface shell (one voxel thick)
inside the hand: a hand pushed 3 cm into a solid box scores about the same as one pushed 0.5 cm.
That is the field's number; the ``filled=True`` variant counts the solid object and approaches
the true overlap volume, and :func:`intersection_volume_exact_cm3` (a manifold3d boolean) is the
exact cross-check used in the tests.

For a sequence, the voxels are computed once per object in its own frame (cached in memory and on
disk by content hash) and each frame's hand boxes are mapped into that frame; a KD-tree of the
voxel centres proposes the candidates near each box, and the analytic box test decides. A voxel
inside both the palm and the finger box of a hand, or inside both hands, counts once.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence

import numpy as np
from scipy.spatial import cKDTree

from metrics._validate import positive
from metrics.cp import object_pose_arrays
from metrics.sdf import atomic_save_npz, cache_dir, check_mesh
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


_VOXELS: dict[tuple, np.ndarray] = {}


def object_voxels(object_mesh, pitch_m: float = IV_PITCH_M, filled: bool = False, use_disk_cache: bool = True) -> np.ndarray:
    """(N, 3) voxel centres of the object in its own frame: surface voxels, or solid with ``filled``.

    trimesh places voxel centres on multiples of the pitch. Cached in memory and on disk by the
    mesh's content hash.
    """
    pitch_m = positive(pitch_m, "pitch_m")
    mesh = check_mesh(object_mesh)
    key = (objects.mesh_hash(mesh), float(pitch_m), bool(filled), VOXEL_CACHE_VERSION)
    if key in _VOXELS:
        return _VOXELS[key]
    path = cache_dir() / f"voxels_v{VOXEL_CACHE_VERSION}_{key[0]}_{pitch_m:g}_{'solid' if filled else 'surface'}.npz"
    points = None
    if use_disk_cache and path.exists():
        try:
            with np.load(path, allow_pickle=False) as data:
                points = data["points"]
        except (OSError, ValueError, KeyError):
            points = None  # a corrupt cache file is rebuilt below
    if points is None:
        grid = mesh.voxelized(pitch_m)
        points = np.asarray((grid.fill() if filled else grid).points, dtype=np.float64)
        if use_disk_cache:
            atomic_save_npz(path, points=points)
    _VOXELS[key] = points
    return points


def voxels_in_hands_per_frame(voxels_local: np.ndarray, joints: np.ndarray, global_rot: np.ndarray | None,
                              object_pos: np.ndarray, object_rot: np.ndarray) -> np.ndarray:
    """(T,) number of object-frame voxel centres inside either hand volume in each frame."""
    num_frames = joints.shape[0]
    if len(voxels_local) == 0:
        return np.zeros(num_frames, dtype=np.int64)
    centers, rotations, half, _ = body.hand_boxes(joints, global_rot)  # (T, 4, 3), (T, 4, 3, 3), (4, 3)
    r_obj = rot.to_matrix(object_rot)  # (T, 3, 3)
    c_local = np.einsum("tji,tkj->tki", r_obj, centers - object_pos[:, None])
    r_local = np.einsum("tji,tkjl->tkil", r_obj, rotations)  # box axes in the object frame
    num_boxes = half.shape[0]
    radius = np.tile(np.linalg.norm(half, axis=1), num_frames)
    lists = cKDTree(voxels_local).query_ball_point(c_local.reshape(-1, 3), r=radius)
    lengths = np.fromiter(map(len, lists), dtype=np.int64, count=len(lists))
    cand = np.fromiter(itertools.chain.from_iterable(lists), dtype=np.int64, count=int(lengths.sum()))
    query = np.repeat(np.arange(len(lists)), lengths)
    frame, box = np.divmod(query, num_boxes)
    in_box = np.einsum("nji,nj->ni", r_local.reshape(-1, 3, 3)[query], voxels_local[cand] - c_local.reshape(-1, 3)[query])
    inside = np.all(np.abs(in_box) <= half[box], axis=1)
    keys = np.unique(frame[inside] * len(voxels_local) + cand[inside])
    return np.bincount(keys // len(voxels_local), minlength=num_frames)


def _motion_pose(motion, object_pos, object_rot):
    if object_pos is None:
        if not motion.has_object:
            raise ValueError("motion has no object pose (object_pos/object_rot); IV needs one")
        object_pos, object_rot = motion.object_pos, motion.object_rot
    return object_pose_arrays(object_pos, object_rot, motion.num_frames)


def iv_per_frame_cm3(motion, object_mesh, pitch_m: float = IV_PITCH_M, filled: bool = False,
                     object_pos=None, object_rot=None) -> np.ndarray:
    """(T,) IV of each frame in cm^3 (see module docstring). Hands are posed from the motion's
    rotations, or from its elbow, wrist and hand joints for a joints-only motion. The object
    pose defaults to the motion's."""
    pos, q = _motion_pose(motion, object_pos, object_rot)
    voxels = object_voxels(object_mesh, pitch_m, filled)
    counts = voxels_in_hands_per_frame(voxels, motion.joints, motion.global_rot, pos, q)
    return counts * pitch_m**3 * _M3_TO_CM3


def interpenetration_volume(motion, object_mesh, pitch_m: float = IV_PITCH_M) -> float:
    """IV of a sequence: the mean over frames of :func:`iv_per_frame_cm3`, cm^3 (surface voxels)."""
    return float(iv_per_frame_cm3(motion, object_mesh, pitch_m).mean())


def interpenetration_volume_max(motion, object_mesh, pitch_m: float = IV_PITCH_M) -> float:
    """The largest per-frame IV of a sequence, cm^3."""
    return float(iv_per_frame_cm3(motion, object_mesh, pitch_m).max())
