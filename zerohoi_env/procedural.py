"""A procedural standing hold of a box: the suite's smoke task ``BoxHold`` and a test fixture.

The reference builder has the full library of motion primitives; this module only holds the one
pose the foundation needs to ship a task before the builder exists.

``zerohoi suite BoxHold`` rebuilds ``zerohoi_env/data/tasks/BoxHold``.
"""

from __future__ import annotations

import numpy as np
import trimesh

from zerohoi_env import rotations as rot
from zerohoi_env.motion import HOIMotion
from zerohoi_env.objects import remesh
from zerohoi_env.skeleton import BODY_INDEX, NUM_BODIES, REST_OFFSETS, forward_kinematics, local_from_global, rest_pose
from zerohoi_env.tasks import TaskBundle, make_bundle

CLEARANCE_M = 0.001
BOX_DEPTH_M = 0.20
BOX_HEIGHT_M = 0.20


def hold_pose(upper_arm_drop_deg: float = 60.0, forearm_drop_deg: float = 5.0, inward: float = 0.12) -> np.ndarray:
    """(24, 4) local rotations of a standing pose with both forearms forward, palms up.

    Each arm's upper arm is swung from the T-pose onto the requested direction (forward, dropped by
    the given angle, turned ``inward`` towards the midline); the forearm points straight forward and
    is twisted so that the palm (local -z) faces up, ready to carry an object on both hands.
    """
    global_rot = rot.identity((NUM_BODIES,))
    for side, s in (("L", 1.0), ("R", -1.0)):
        drop_u, drop_f = np.radians(upper_arm_drop_deg), np.radians(forearm_drop_deg)
        upper = np.array([np.cos(drop_u), -s * inward, -np.sin(drop_u)])
        fore = np.array([np.cos(drop_f), 0.0, -np.sin(drop_f)])
        q_upper = rot.between_vectors(REST_OFFSETS[BODY_INDEX[f"{side}_Elbow"]], upper)
        swing = rot.between_vectors(REST_OFFSETS[BODY_INDEX[f"{side}_Wrist"]], fore)
        # Twist about the forearm so the palm normal (-z at rest) turns to face up.
        palm = rot.rotate(swing, np.array([0.0, 0.0, -1.0]))
        axis = fore / np.linalg.norm(fore)
        up = np.array([0.0, 0.0, 1.0])
        want = up - np.dot(up, axis) * axis
        angle = np.arctan2(np.dot(np.cross(palm, want), axis), np.dot(palm, want))
        q_fore = rot.multiply(rot.from_axis_angle(axis * angle), swing)
        global_rot[BODY_INDEX[f"{side}_Shoulder"]] = q_upper
        for b in ("Elbow", "Wrist", "Hand"):
            global_rot[BODY_INDEX[f"{side}_{b}"]] = q_fore
    return local_from_global(global_rot)


def box_hold_reference(num_frames: int = 90, fps: float = 30.0, lift_m: float = 0.0) -> tuple[HOIMotion, trimesh.Trimesh]:
    """A standing hold of a box carried on both upturned palms (optionally raised by ``lift_m``
    over the clip), and the box.

    The fingers are straight (``hand_rot`` the identity: the flat hand of the T-pose). The box
    spans both hands and rests ``CLEARANCE_M`` above the highest point of either hand in both
    bodies, the rigid hand blocks (v0) and the articulated hands' palm boxes and straight fingers
    (v1, v2): the reference touches without interpenetrating, and under gravity the simulated box
    settles onto the palms, so PD tracking alone can carry it. (Placed on the rigid blocks alone,
    with the default relaxed fingers, the articulated hands were 4 mm and their curled fingers
    3.9 cm inside it: IV 78.75 cm^3.) Its back face stays clear of both bodies' forearms, which are
    thicker than the palms.
    """
    from zerohoi_env import hands
    from zerohoi_env.body import hand_boxes, posed_capsules

    root, _ = rest_pose(num_frames)
    local = np.broadcast_to(hold_pose(), (num_frames, NUM_BODIES, 4)).copy()
    hand_rot = rot.identity((num_frames, hands.NUM_FINGER_JOINTS))
    joints, global_rot = forward_kinematics(root, local)
    wrists = list(hands.WRIST_BODIES)
    signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=float)

    def corners(centers, rotations, half):
        return (centers[:, None] + np.einsum("kij,kcj->kci", rotations, signs * half[:, None])).reshape(-1, 3)

    blocks, block_rot, block_half, _ = hand_boxes(joints[:1], global_rot[:1])
    palms, palm_rot, palm_half = hands.palm_boxes(joints[:1, wrists], global_rot[:1, wrists])
    fa, fb, fr = hands.finger_capsules(joints[0, wrists], global_rot[0, wrists], hand_rot[0])
    top = max(
        corners(blocks[0], block_rot[0], block_half)[:, 2].max(),
        corners(palms[0], palm_rot[0], palm_half)[:, 2].max(),
        (np.maximum(fa[:, 2], fb[:, 2]) + fr).max(),
    )
    a, b, radius, body_of = posed_capsules(joints[:1], global_rot[:1])
    forearms = np.isin(body_of, [BODY_INDEX["L_Elbow"], BODY_INDEX["R_Elbow"]])
    back = (np.maximum(a[0, forearms, 0], b[0, forearms, 0]) + radius[forearms]).max()
    for side, elbow in zip(hands.SIDES, (BODY_INDEX["L_Elbow"], BODY_INDEX["R_Elbow"])):
        for p0, p1, r in hands.forearm_capsules(side):
            ends = joints[0, elbow] + rot.rotate(global_rot[0, elbow], np.stack([p0, p1]))
            back = max(back, ends[:, 0].max() + r)
    width = np.ptp(corners(blocks[0], block_rot[0], block_half)[:, 1]) + 0.1
    center = np.array([back + CLEARANCE_M + 0.5 * BOX_DEPTH_M, 0.0, top + CLEARANCE_M + 0.5 * BOX_HEIGHT_M])
    box = trimesh.creation.box(extents=(BOX_DEPTH_M, width, BOX_HEIGHT_M))
    t = np.linspace(0.0, 1.0, num_frames)
    object_pos = np.tile(center, (num_frames, 1))
    object_pos[:, 2] += lift_m * (3 * t**2 - 2 * t**3)
    motion = HOIMotion(
        fps=fps,
        root_pos=root,
        local_rot=local,
        object_pos=object_pos,
        object_rot=rot.identity((num_frames,)),
        hand_rot=hand_rot,
        meta={"method": "procedural", "primitive": "stand_and_hold"},
    )
    return motion, box


def box_hold_bundle() -> TaskBundle:
    motion, box = box_hold_reference()
    return make_bundle(
        name="BoxHold",
        prompt="a person stands and carries a wooden box on both hands in front of the body",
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
