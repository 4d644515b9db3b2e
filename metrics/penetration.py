"""Hand-object penetration depth, in the style of CHOIS's penetration score.

For each frame, points on the surface of both hand volumes (:mod:`zerohoi_env.body`'s palm and
finger boxes, a 4 x 4 grid of cell centres on every face of each box) are mapped into the object's
frame with the *inverse* pose, ``p_local = R^T (p - t)``, and looked up in the object's grid SDF
(:func:`metrics.sdf.grid_sdf`, computed once per object and cached on disk by content hash, as
CHOIS precomputes its object SDFs). The depth is the mean over all hand points and frames of
``|min(sd, 0)|``, in metres: points outside the object contribute zero.

Where this differs from CHOIS's ``compute_collision``: CHOIS takes the mean only over vertices
deeper than 4 cm and only over frames that have such vertices (a "penetration loss"), on the SMPL-X
body; ours averages over every hand point, so it grows smoothly from zero. The frame change is the
same: the CHOIS code we read maps vertices with ``obj_rot_mat.transpose(1, 2)``, i.e. R^T, as we do
(its object scale is baked into our meshes). The test suite checks the direction with a rotated
object, because R in place of R^T gives plausible-looking, wrong numbers whenever the object turns.
"""

from __future__ import annotations

import numpy as np

from metrics._pose import object_pose_arrays, to_object_frame
from metrics.sdf import SDFGridConfig, grid_sdf
from zerohoi_env import body

_GRID = (np.arange(4) + 0.5) / 4 * 2.0 - 1.0  # cell centres of a 4 x 4 grid on [-1, 1]
CHUNK_FRAMES = 256
"""Frames whose hand points are mapped and looked up together: 384 points a frame would make
arrays of T x 384 x 3 on a long motion; a batch this size keeps memory bounded and in cache."""


_UNIT_SURFACE = body.unit_cube_surface(_GRID)  # (96, 3), 16 points per face


def hand_surface_points(joints: np.ndarray, global_rot: np.ndarray | None = None) -> np.ndarray:
    """(T, P, 3) world points on the surfaces of the four hand boxes (left palm, left fingers,
    right palm, right fingers; 96 points each)."""
    centers, rotations, half, _ = body.hand_boxes(joints, global_rot)
    local = _UNIT_SURFACE[None] * half[:, None, :]  # (4, 96, 3) box-frame points
    world = centers[:, :, None] + np.einsum("tkij,kpj->tkpi", rotations, local)
    return world.reshape(world.shape[0], -1, 3)


def penetration_per_frame_m(
    motion, object_mesh, object_pos=None, object_rot=None, sdf_config: SDFGridConfig = SDFGridConfig()
) -> np.ndarray:
    """(T,) mean over hand surface points of ``|min(sd, 0)|`` in each frame, metres."""
    if object_pos is None:
        if not motion.has_object:
            raise ValueError("motion has no object pose (object_pos/object_rot); penetration needs one")
        object_pos, object_rot = motion.object_pos, motion.object_rot
    pos, q = object_pose_arrays(object_pos, object_rot, motion.num_frames)
    sdf = grid_sdf(object_mesh, sdf_config)
    joints, global_rot = motion.joints, motion.global_rot
    depth = np.empty(motion.num_frames)
    for start in range(0, motion.num_frames, CHUNK_FRAMES):
        frames = slice(start, start + CHUNK_FRAMES)
        points = hand_surface_points(joints[frames], None if global_rot is None else global_rot[frames])
        depth[frames] = np.abs(np.minimum(sdf(to_object_frame(points, pos[frames], q[frames])), 0.0)).mean(axis=1)
    return depth


def penetration_depth(motion, object_mesh, object_pos=None, object_rot=None, sdf_config: SDFGridConfig = SDFGridConfig()) -> float:
    """Mean hand-object penetration depth of a sequence, metres (see module docstring)."""
    return float(penetration_per_frame_m(motion, object_mesh, object_pos, object_rot, sdf_config).mean())
