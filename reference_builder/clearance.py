"""Palms that touch without entering, and arms that stay out: move each wrist, or turn each elbow,
out of the object by arm IK.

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

:func:`clear_arms` keeps the arms themselves out: where an upper arm or forearm capsule (the
simulated body's: ``body.CAPSULES`` for the upper arm, ``hands.forearm_capsules`` for the
forearm) enters the object, the elbow turns about the shoulder-to-wrist axis (the arm's swivel,
the one freedom a two-bone arm has with its wrist pose fixed). Each run of such frames (runs
closer than two ramps count as one) turns by one angle, the smallest on a :data:`SWIVEL_STEP_DEG`
grid, either way, that clears the arm on all of them, or else the one that comes closest if that
gains at least the clearance itself; the turn ramps in and out over :data:`SWIVEL_RAMP_FRAMES`
frames on either side, so the elbow moves smoothly. The wrists, hands and every other joint keep
their pose. (A strumming arm whose elbow hung behind the guitar put its forearm 8 cm into the
body of the guitar on every frame, and the simulation threw the guitar out of the hands with
4 kN at the first step.)
"""

from __future__ import annotations

import numpy as np
import trimesh

from reference_builder.finger_grasp import MeshDistance
from reference_builder.ik import LEFT_ARM, RIGHT_ARM, twist_to_parent, two_bone_ik
from zerohoi_env import body, hands
from zerohoi_env import rotations as rot
from zerohoi_env.hands import TOUCH_CLEARANCE_M
from zerohoi_env.skeleton import forward_kinematics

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


def clear_palms(motion, object_mesh: trimesh.Trimesh, sides, clearance_m: float = TOUCH_CLEARANCE_M, distance: MeshDistance | None = None):
    """``motion`` with the palms of ``sides`` (0 left, 1 right) at least ``clearance_m`` off the
    object on every frame (see the module docstring), and a provenance record; ``distance``: the
    object's signed distance when already built."""
    distance = distance if distance is not None else MeshDistance(object_mesh)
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


ARM_CLEARANCE_M = 0.002
"""How far an arm capsule stays off the object after :func:`clear_arms` (where a swivel allows)."""
SWIVEL_STEP_DEG = 5.0
SWIVEL_RAMP_FRAMES = 8
"""Frames over which an elbow's turn ramps in before, and out after, the frames that need it."""
_ARM_SAMPLES = 12


def arm_capsules_local(side: int) -> list[tuple[int, np.ndarray, np.ndarray, float]]:
    """The simulated body's arm capsules of one side (0 left, 1 right): (skeleton body, end a, end b
    in that body's frame, radius m), the upper arm's then the forearm's."""
    shoulder, elbow = (LEFT_ARM, RIGHT_ARM)[side][:2]
    upper = [(c.body, np.asarray(c.a, float), np.asarray(c.b, float), c.radius_m) for c in body.CAPSULES if c.body == shoulder]
    fore = [(elbow, a, b, r) for a, b, r in hands.forearm_capsules("LR"[side])]
    return upper + fore


def arm_clearance(joints: np.ndarray, global_rot: np.ndarray, object_pos, object_rot, distance: MeshDistance, side: int) -> np.ndarray:
    """(T,) the least clearance (m, negative inside) of one side's arm capsules to the object, from
    posed joints (T, 24, 3), global rotations (T, 24, 4) and object poses (T, 3), (T, 4)."""
    t = np.linspace(0.0, 1.0, _ARM_SAMPLES)
    inv = rot.conjugate(object_rot)
    out = np.full(len(joints), np.inf)
    for b, a, e, radius in arm_capsules_local(side):
        pts = a + t[:, None] * (e - a)
        world = joints[:, b, None] + rot.rotate(global_rot[:, b, None], np.broadcast_to(pts, (len(joints),) + pts.shape))
        sd, _ = distance(rot.rotate(inv[:, None], world - object_pos[:, None]).reshape(-1, 3))
        out = np.minimum(out, sd.reshape(len(joints), -1).min(axis=1) - radius)
    return out


def swivel(root_pos: np.ndarray, local_rot: np.ndarray, side: int, angle_rad: np.ndarray) -> np.ndarray:
    """Local rotations with one arm's elbow turned by ``angle_rad`` (T,) about the shoulder-to-wrist
    axis (right-handed about the direction to the wrist); the wrist keeps its position and global
    rotation (its roll goes to the forearm, as :func:`~reference_builder.ik.twist_to_parent` does)."""
    chain = (LEFT_ARM, RIGHT_ARM)[side]
    joints, grot = forward_kinematics(root_pos, local_rot)
    shoulder, elbow, wrist = (joints[:, j] for j in chain)
    axis = wrist - shoulder
    axis /= np.linalg.norm(axis, axis=-1, keepdims=True)
    pole = rot.rotate(rot.from_axis_angle(axis * np.asarray(angle_rad, float)[:, None]), elbow - shoulder)
    return twist_to_parent(two_bone_ik(root_pos, local_rot, chain, wrist, pole, end_rot=grot[:, chain[2]]), chain[2])


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    edges = np.flatnonzero(np.diff(np.r_[0, mask.astype(int), 0]))
    return [(int(s), int(e)) for s, e in zip(edges[::2], edges[1::2])]


def swivel_profile(need_rad: np.ndarray, ramp_frames: int = SWIVEL_RAMP_FRAMES) -> np.ndarray:
    """(T,) a smooth turn from the per-frame turns a run needs (T,; 0 where none is needed): the
    least profile at least as large in magnitude as each frame's need whose slope is at most
    ``1 / ramp_frames`` of that need per frame (a tent of ``ramp_frames`` frames around each)."""
    need = np.asarray(need_rad, float)
    frames = np.arange(len(need))
    out = np.zeros(len(need))
    for k in np.flatnonzero(need):
        tent = need[k] * np.clip(1.0 - np.abs(frames - k) / (ramp_frames + 1), 0.0, 1.0)
        out = np.where(np.abs(tent) > np.abs(out), tent, out)
    return out


def _run_turn(motion, local, frames, side: int, distance, clearance_m: float, least_before_m: float) -> float:
    """One turn (rad) for a run of frames: the smallest on the grid, either way, whose least
    clearance over the run reaches ``clearance_m``; else the one whose least clearance is largest,
    if that gains at least ``clearance_m`` over the unturned arm's; else 0. One turn for the whole
    run, since per-frame turns on a 5-degree grid make the elbow jitter between grid angles."""
    best_angle, best_least = 0.0, least_before_m + clearance_m
    for angle in np.radians(np.arange(SWIVEL_STEP_DEG, 180.0 + 1e-9, SWIVEL_STEP_DEG)):
        for turn in (angle, -angle):
            turned = swivel(motion.root_pos[frames], local[frames], side, np.full(len(frames), turn))
            j, g = forward_kinematics(motion.root_pos[frames], turned)
            least = float(arm_clearance(j, g, motion.object_pos[frames], motion.object_rot[frames], distance, side).min())
            if least >= clearance_m:
                return turn
            if least > best_least:
                best_angle, best_least = turn, least
    return best_angle


def clear_arms(
    motion, object_mesh: trimesh.Trimesh, sides=(0, 1), clearance_m: float = ARM_CLEARANCE_M, distance: MeshDistance | None = None
):
    """``motion`` with the elbows of ``sides`` turned so their arms stay ``clearance_m`` off the
    object where a swivel allows (see the module docstring), and a provenance record; ``distance``:
    the object's signed distance when already built."""
    distance = distance if distance is not None else MeshDistance(object_mesh)
    local = np.array(motion.local_rot, dtype=np.float64, copy=True)
    record = {"backend": "elbow swivel (reference_builder.clearance)", "clearance_m": clearance_m}
    for side in sides:
        before = arm_clearance(motion.joints, motion.global_rot, motion.object_pos, motion.object_rot, distance, side)
        need = np.zeros(motion.num_frames)
        # Runs closer than two ramps are one run: each run turns its own way, and two neighbouring
        # runs turning opposite ways would swing the elbow across between them.
        short = before < clearance_m
        near = np.convolve(short.astype(float), np.ones(2 * SWIVEL_RAMP_FRAMES + 1), mode="same") > 0
        for start, stop in _runs(near):
            inside = start + np.flatnonzero(short[start:stop])
            frames = np.arange(inside[0], inside[-1] + 1)
            need[frames] = _run_turn(motion, local, frames, side, distance, clearance_m, float(before[frames].min()))
        profile = swivel_profile(need)
        turned = np.flatnonzero(profile)
        after = before
        if len(turned):
            local[turned] = swivel(motion.root_pos[turned], local[turned], side, profile[turned])
            motion = motion.replace(local_rot=local.copy())
            after = arm_clearance(motion.joints, motion.global_rot, motion.object_pos, motion.object_rot, distance, side)
        record[("left", "right")[side]] = {
            "min_clearance_before_mm": round(1000 * float(before.min()), 2),
            "min_clearance_after_mm": round(1000 * float(after.min()), 2),
            "frames_turned": int(len(turned)),
            "max_turn_deg": round(float(np.degrees(np.abs(profile).max())), 1),
        }
    return motion, record
