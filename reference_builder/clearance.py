"""Palms that touch without entering: move each wrist out of the object by arm IK.

The grasp heuristic puts a palm face *on* the surface (two-handed holds a little inside it), and a
reconstructed or interpolated arm carries a palm a few millimetres into the object between the
milestones. IV (``metrics.iv``, ObMan's rule) counts the object's surface voxels inside the hand:
their centres lie up to half a voxel diagonal (4.3 mm at the 5 mm pitch) on either side of the
surface, so a palm lying exactly on a face already encloses about half of the shell under it
(about 18 cm^3 for a full palm) and one 3 mm inside all of it. A reference that touches without
entering keeps its palms :data:`~zerohoi_env.hands.TOUCH_CLEARANCE_M` off the surface, which is contact for CP (hand
joints within 5 cm) and for the fingers' closure, and leaves the squeeze that holds the object to
the simulation's grip (:mod:`zerohoi_env.sim.grip`, a force, not a depth).

:func:`clear_palms` samples each palm box's surface (:func:`zerohoi_env.hands.palm_boxes`), finds
its deepest point by the exact signed distance of :class:`~reference_builder.finger_grasp.MeshDistance`
and, where it is nearer than the clearance, moves the wrist out along that point's surface normal
by the shortfall with the analytic two-bone arm IK (wrist orientation and elbow side kept), a few
times over, since the deepest point moves with the palm. Only the arms move: the body, the object
and every other joint keep their reference.
"""

from __future__ import annotations

import numpy as np
import trimesh

from reference_builder.finger_grasp import MeshDistance
from reference_builder.ik import LEFT_ARM, RIGHT_ARM, twist_to_parent, two_bone_ik
from zerohoi_env import body, hands
from zerohoi_env import rotations as rot
from zerohoi_env.hands import TOUCH_CLEARANCE_M

GRID = 7
"""Samples per edge of each face of the palm box (a 1.2-1.4 cm spacing over the palm face: at 2 cm a 3 cm bar slips between the samples)."""
ITERATIONS = 4
TOLERANCE_M = 0.0005
"""The pass stops once every palm is within this of its clearance."""


def palm_surface_local(grid: int = GRID) -> np.ndarray:
    """(6 * grid^2, 3) points on the surface of the unit cube [-1, 1]^3 (scaled by a box's half
    extents and posed by its rotation, points on the box), ``grid`` per edge of each face."""
    return body.unit_cube_surface(np.linspace(-1.0, 1.0, grid))


def palm_depths(motion, distance: MeshDistance, side: int, frames: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per frame of ``frames``: the palm box's least signed distance to the object (m, negative
    inside) and the world outward normal (3,) at its deepest point."""
    joints, grot = motion.joints[frames], motion.global_rot[frames]
    wrists = list(hands.WRIST_BODIES)
    centres, rotations, half = hands.palm_boxes(joints[:, wrists], grot[:, wrists])
    unit = palm_surface_local()
    world = centres[:, side, None] + np.einsum("tij,nj->tni", rotations[:, side], unit * half[side])
    inv = rot.conjugate(motion.object_rot[frames])
    local = rot.rotate(inv[:, None], world - motion.object_pos[frames, None])
    sd, closest = distance(local.reshape(-1, 3))
    sd, closest = sd.reshape(len(frames), -1), closest.reshape(len(frames), -1, 3)
    worst = np.argmin(sd, axis=1)
    rows = np.arange(len(frames))
    depth = sd[rows, worst]
    gap = local[rows, worst] - closest[rows, worst]
    # Outside, the normal points from the surface to the point; inside, from the point to it.
    normal = gap * np.sign(depth)[:, None]
    normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-12)
    return depth, rot.rotate(motion.object_rot[frames], normal)


def clear_palms(motion, object_mesh: trimesh.Trimesh, sides, clearance_m: float = TOUCH_CLEARANCE_M):
    """``motion`` with the palms of ``sides`` (0 left, 1 right) at least ``clearance_m`` off the
    object on every frame (see the module docstring), and a provenance record."""
    distance = MeshDistance(object_mesh)
    local = np.array(motion.local_rot, dtype=np.float64, copy=True)
    record = {"backend": "palm clearance (reference_builder.clearance)", "clearance_m": clearance_m, "hands": {}}
    for side in sides:
        chain = (LEFT_ARM, RIGHT_ARM)[side]
        frames = np.arange(motion.num_frames)
        depth_now = np.empty(motion.num_frames)
        moved = np.zeros(motion.num_frames)
        before = None
        for _ in range(ITERATIONS + 1):
            depth, normal = palm_depths(motion, distance, side, frames)
            depth_now[frames] = depth
            if before is None:
                before = depth
            short = clearance_m - depth
            need = short > TOLERANCE_M
            if not need.any() or _ == ITERATIONS:
                break
            # The clear frames stay clear (only the arms of the others move): only these are re-measured.
            frames = frames[need]
            joints = motion.joints[frames]
            target = joints[:, chain[2]] + short[need, None] * normal[need]
            pole = joints[:, chain[1]] - joints[:, chain[0]]
            local[frames] = twist_to_parent(two_bone_ik(motion.root_pos[frames], local[frames], chain, target, pole), chain[2])
            moved[frames] += short[need]
            motion = motion.replace(local_rot=local.copy())
        record["hands"][("left", "right")[side]] = {
            "min_depth_before_mm": round(1000 * float(before.min()), 2),
            "min_depth_after_mm": round(1000 * float(depth_now.min()), 2),
            "frames_moved": int((moved > 0).sum()),
            "max_move_mm": round(1000 * float(moved.max()), 2),
        }
    return motion, record
