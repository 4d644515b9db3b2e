"""A procedural standing hold of a box: the suite's smoke task ``BoxHold`` and a test fixture.

The reference builder has the full library of motion primitives; this module only holds the one
pose the foundation needs to ship a task before the builder exists.

Run ``python -m zerohoi_env.procedural`` to rebuild ``zerohoi_env/data/tasks/BoxHold``.
"""

from __future__ import annotations

import numpy as np
import trimesh

from zerohoi_env import rotations as rot
from zerohoi_env.motion import HOIMotion
from zerohoi_env.objects import remesh
from zerohoi_env.skeleton import BODY_INDEX, NUM_BODIES, PARENTS, REST_OFFSETS, forward_kinematics, rest_pose
from zerohoi_env.tasks import TaskBundle, builtin_tasks_dir, make_procedural_bundle

PALM_HALF_THICKNESS_M = 0.015


def _local_from_global(global_rot: np.ndarray) -> np.ndarray:
    local = np.empty_like(global_rot)
    local[0] = global_rot[0]
    for b in range(1, NUM_BODIES):
        local[b] = rot.multiply(rot.conjugate(global_rot[PARENTS[b]]), global_rot[b])
    return local


def hold_pose(upper_arm_drop_deg: float = 60.0, forearm_drop_deg: float = 5.0, inward: float = 0.12) -> np.ndarray:
    """(24, 4) local rotations of a standing pose with both forearms forward, palms facing inwards.

    Each arm's upper-arm and forearm bones are swung from the T-pose onto the requested directions
    (forward, dropped by the given angles, turned ``inward`` towards the midline) and the forearm is
    twisted 90 degrees so that the palms (local -z) face each other, ready to clamp an object.
    """
    global_rot = rot.identity((NUM_BODIES,))
    for side, s in (("L", 1.0), ("R", -1.0)):
        drop_u, drop_f = np.radians(upper_arm_drop_deg), np.radians(forearm_drop_deg)
        upper = np.array([np.cos(drop_u), -s * inward, -np.sin(drop_u)])
        fore = np.array([np.cos(drop_f), -s * inward * 0.5, -np.sin(drop_f)])
        shoulder, elbow = BODY_INDEX[f"{side}_Shoulder"], BODY_INDEX[f"{side}_Elbow"]
        q_upper = rot.between_vectors(REST_OFFSETS[BODY_INDEX[f"{side}_Elbow"]], upper)
        swing = rot.between_vectors(REST_OFFSETS[BODY_INDEX[f"{side}_Wrist"]], fore)
        # Twist about the forearm so the palm normal (-z at rest) turns to face the midline (-s*y).
        palm = rot.rotate(swing, np.array([0.0, 0.0, -1.0]))
        axis = fore / np.linalg.norm(fore)
        want = np.array([0.0, -s, 0.0]) - np.dot([0.0, -s, 0.0], axis) * axis
        angle = np.arctan2(np.dot(np.cross(palm, want), axis), np.dot(palm, want))
        q_fore = rot.multiply(rot.from_axis_angle(axis * angle), swing)
        global_rot[shoulder] = q_upper
        for b in (elbow, BODY_INDEX[f"{side}_Wrist"], BODY_INDEX[f"{side}_Hand"]):
            global_rot[b] = q_fore
    return _local_from_global(global_rot)


def box_hold_reference(num_frames: int = 90, fps: float = 30.0, lift_m: float = 0.0) -> tuple[HOIMotion, trimesh.Trimesh]:
    """A standing hold (optionally raising the box by ``lift_m`` over the clip) and the held box.

    The box spans the gap between the two palms, so the hands touch its sides.
    """
    root, _ = rest_pose(num_frames)
    local = np.broadcast_to(hold_pose(), (num_frames, NUM_BODIES, 4)).copy()
    joints, global_rot = forward_kinematics(root, local)
    from zerohoi_env.body import hand_boxes

    centers, _, _, side = hand_boxes(joints[:1], global_rot[:1])
    palms = centers[0, side == 0].mean(axis=0), centers[0, side == 1].mean(axis=0)
    gap = abs(palms[0][1] - palms[1][1]) - 2.0 * PALM_HALF_THICKNESS_M
    box = trimesh.creation.box(extents=(0.25, gap, 0.25))
    center = 0.5 * (palms[0] + palms[1])
    t = np.linspace(0.0, 1.0, num_frames)
    smooth = 3 * t**2 - 2 * t**3
    object_pos = np.tile(center, (num_frames, 1))
    object_pos[:, 2] += lift_m * smooth
    motion = HOIMotion(
        fps=fps, root_pos=root, local_rot=local, object_pos=object_pos,
        object_rot=rot.identity((num_frames,)), meta={"method": "procedural", "primitive": "stand_and_hold"},
    )
    return motion, box


def box_hold_bundle() -> TaskBundle:
    motion, box = box_hold_reference()
    return make_procedural_bundle(
        name="BoxHold",
        prompt="a person stands and holds a wooden box in front of the chest with both hands",
        reference=motion,
        object_mesh=remesh(box, 0.02),
        object_category="box",
        contact=["L_Wrist", "R_Wrist"],
        separate=["Chest", "Torso", "Pelvis", "Head", "L_Knee", "R_Knee"],
        hand_contact={"left": True, "right": True},
        symmetry={"type": "discrete", "group": "D2"},
        provenance={
            "motion": {"backend": "procedural", "primitive": "stand_and_hold", "frames": motion.num_frames},
            "object": {"backend": "primitive", "shape": "box", "remesh_max_edge_m": 0.02},
            "contacts": {"backend": "manual"},
            "pose6d": {"backend": "ground-truth (procedural placement between the palms)"},
        },
    )


if __name__ == "__main__":
    out = builtin_tasks_dir() / "BoxHold"
    box_hold_bundle().save(out)
    print(f"wrote {out}")
