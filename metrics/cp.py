"""Contact percentage (CP), exactly as CHOIS computes it, and a surface-distance variant.

CHOIS's evaluation takes the two hand joints of the 24-joint SMPL skeleton (22 L_Hand, 23 R_Hand)
and calls a frame "in contact" when either is closer than 0.05 m (strictly) to the nearest object
*vertex*; CP is the share of such frames in percent. Because the rule looks at vertices, not the
surface, it depends on the object's vertex density: a hand 1 cm above the middle of a large face
is "not in contact" on a coarse mesh. That is why our templates are remeshed to a bounded edge
length, and why :func:`contact_percentage_surface` (distance to the surface itself, named as such
in ``score``) is offered next to it.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from metrics._pose import object_pose_arrays, to_object_frame
from metrics._validate import finite_array, joints_array, positive
from metrics.sdf import mesh_distance
from zerohoi_env.skeleton import L_HAND, R_HAND

CONTACT_THRESHOLD_M = 0.05


def hand_vertex_distance(joints: np.ndarray, object_vertices: np.ndarray, chunk_frames: int = 64) -> np.ndarray:
    """(T, 2) distance from the left/right hand points to the nearest object vertex, metres.

    Args:
        joints: (T, 24, 3) joints; the hand points are joints 22 and 23.
        object_vertices: (T, V, 3) world object vertices of each frame.
    """
    joints = joints_array(joints)
    verts = finite_array(object_vertices, "object_vertices", (joints.shape[0], None, 3))
    if verts.shape[1] == 0:
        raise ValueError("object_vertices is empty (V = 0)")
    hands = joints[:, [L_HAND, R_HAND]]
    out = np.empty((joints.shape[0], 2))
    for s in range(0, joints.shape[0], chunk_frames):
        diff = hands[s : s + chunk_frames, :, None, :] - verts[s : s + chunk_frames, None, :, :]
        out[s : s + chunk_frames] = np.sqrt((diff**2).sum(axis=-1)).min(axis=-1)
    return out


def hand_vertex_distance_posed(joints: np.ndarray, vertices: np.ndarray, object_pos: np.ndarray, object_rot: np.ndarray) -> np.ndarray:
    """(T, 2) hand-to-nearest-vertex distances from object-local vertices and the object poses.

    The same value as :func:`hand_vertex_distance` on the posed vertices (distances are invariant
    under the rigid pose), computed with one KD-tree of the local vertices instead of T x V work.
    """
    joints = joints_array(joints)
    verts = finite_array(vertices, "vertices", (None, 3))
    if verts.shape[0] == 0:
        raise ValueError("vertices is empty (V = 0)")
    pos, q = object_pose_arrays(object_pos, object_rot, joints.shape[0])
    local = to_object_frame(joints[:, [L_HAND, R_HAND]], pos, q)
    dist, _ = cKDTree(verts).query(local.reshape(-1, 3))
    return dist.reshape(-1, 2)


def hand_surface_signed_distance(
    joints: np.ndarray, object_mesh, object_pos: np.ndarray, object_rot: np.ndarray, exact_within_m: float = 2 * CONTACT_THRESHOLD_M
) -> np.ndarray:
    """(T, 2) signed distance of the hand points to the object surface (negative inside), exact
    within ``exact_within_m`` of the surface (twice the contact threshold, so contact decisions
    are exact), an upper bound with the right sign beyond."""
    joints = joints_array(joints)
    pos, q = object_pose_arrays(object_pos, object_rot, joints.shape[0])
    local = to_object_frame(joints[:, [L_HAND, R_HAND]], pos, q)
    return mesh_distance(object_mesh).signed_distance(local.reshape(-1, 3), exact_within_m).reshape(-1, 2)


def contact_frames(hand_distance: np.ndarray, threshold_m: float = CONTACT_THRESHOLD_M) -> np.ndarray:
    """(T,) bool: either hand closer than ``threshold_m`` (strictly) given (T, 2) distances."""
    return np.any(np.asarray(hand_distance) < threshold_m, axis=1)


def contact_percentage(joints: np.ndarray, object_vertices: np.ndarray, threshold_m: float = CONTACT_THRESHOLD_M) -> float:
    """CP in percent, CHOIS's rule: frames where a hand point (joint 22 or 23) is strictly closer
    than ``threshold_m`` (0.05 m) to the nearest object vertex, over all T frames, times 100.

    Args:
        joints: (T, 24, 3) SMPL-order joints, metres.
        object_vertices: (T, V, 3) world vertices of the object in each frame (e.g.
            ``motion.object_vertices(mesh.vertices)``).
    """
    threshold_m = positive(threshold_m, "threshold_m")
    return float(100.0 * contact_frames(hand_vertex_distance(joints, object_vertices), threshold_m).mean())


def contact_percentage_posed(
    joints: np.ndarray, vertices: np.ndarray, object_pos: np.ndarray, object_rot: np.ndarray, threshold_m: float = CONTACT_THRESHOLD_M
) -> float:
    """:func:`contact_percentage` from object-local vertices (V, 3) and the object poses (T, 3), (T, 4)."""
    threshold_m = positive(threshold_m, "threshold_m")
    return float(100.0 * contact_frames(hand_vertex_distance_posed(joints, vertices, object_pos, object_rot), threshold_m).mean())


def contact_percentage_surface(
    joints: np.ndarray, object_mesh, object_pos: np.ndarray, object_rot: np.ndarray, threshold_m: float = CONTACT_THRESHOLD_M
) -> float:
    """CP's surface-distance variant, in percent: a frame is in contact when either hand point's
    signed distance to the object surface is below ``threshold_m`` (so a hand point inside the
    object counts as contact). Independent of the mesh's vertex density."""
    threshold_m = positive(threshold_m, "threshold_m")
    return float(100.0 * contact_frames(hand_surface_signed_distance(joints, object_mesh, object_pos, object_rot), threshold_m).mean())
