"""Hands that touch without entering: palms moved clear by arm IK, fingers opened clear per frame,
elbows turned so the arms stay out.

Every depth is checked with trimesh's signed distance (positive inside), independent of the
builder's own MeshDistance."""

import numpy as np
import pytest
import trimesh

from reference_builder import finger_grasp, primitives, templates
from reference_builder.clearance import ARM_CLEARANCE_M, arm_clearance, clear_arms, clear_palms, palm_surface_local, swivel, swivel_profile
from reference_builder.finger_grasp import MeshDistance, close_hand, open_to_clear
from zerohoi_env import hands
from zerohoi_env import rotations as rot
from zerohoi_env.hands import TOUCH_CLEARANCE_M
from zerohoi_env.skeleton import BODY_INDEX
from zerohoi_env.tasks import TaskBundle, list_tasks

ARM_BODIES = [BODY_INDEX[f"{s}_{p}"] for s in "LR" for p in ("Shoulder", "Elbow", "Wrist")]


def _pose(p, q):
    out = np.eye(4)
    out[:3, :3] = rot.to_matrix(q)
    out[:3, 3] = p
    return out


def _palm_depth_m(motion, mesh, side: int, t: int) -> float:
    """The deepest point of one palm box (a 15 x 15 grid per face) in the object, by trimesh."""
    wrists = list(hands.WRIST_BODIES)
    centres, rotations, half = hands.palm_boxes(motion.joints[t, wrists], motion.global_rot[t, wrists])
    points = centres[side] + (palm_surface_local(15) * half[side]) @ rotations[side].T
    posed = mesh.copy().apply_transform(_pose(motion.object_pos[t], motion.object_rot[t]))
    return float(trimesh.proximity.signed_distance(posed, points).max())


@pytest.fixture(scope="module")
def box_hold():
    mesh = templates.make_template("wooden_box", max_edge_m=0.02)
    motion = primitives.generate("stand_hold", "wooden_box", mesh.metadata["frame_offset_m"], mesh.metadata["size_m"], True, True).motion
    return motion.replace(
        root_pos=motion.root_pos[::15],
        local_rot=motion.local_rot[::15],
        object_pos=motion.object_pos[::15],
        object_rot=motion.object_rot[::15],
    ), mesh


def test_pressed_palms_end_at_the_clearance_off_the_box(box_hold):
    motion, mesh = box_hold
    frames = range(motion.num_frames)
    assert min(-_palm_depth_m(motion, mesh, 0, t) for t in frames) < 0.0  # the heuristic presses them in
    cleared, record = clear_palms(motion, mesh, (0, 1))
    for side in (0, 1):
        gaps = np.array([-_palm_depth_m(cleared, mesh, side, t) for t in frames])
        # At least the clearance everywhere (the 15 x 15 check is finer than the stage's 7 x 7 grid),
        # and still touching: no more than 2 mm further out than asked.
        assert gaps.min() >= TOUCH_CLEARANCE_M - 0.0015
        assert gaps.max() <= TOUCH_CLEARANCE_M + 0.002
    assert record["hands"]["left"]["frames_moved"] == motion.num_frames
    # Only the arms moved: every other body's local rotation and the wrists' world rotations are kept.
    others = [
        b for b in range(motion.local_rot.shape[1]) if b not in ARM_BODIES and b not in (BODY_INDEX["L_Thorax"], BODY_INDEX["R_Thorax"])
    ]
    np.testing.assert_allclose(cleared.local_rot[:, others], motion.local_rot[:, others], atol=1e-12)
    wrists = list(hands.WRIST_BODIES)
    np.testing.assert_allclose(np.abs(np.sum(cleared.global_rot[:, wrists] * motion.global_rot[:, wrists], axis=-1)), 1.0, atol=1e-9)
    np.testing.assert_allclose(cleared.object_pos, motion.object_pos)


def test_palms_already_clear_are_left_alone(box_hold):
    motion, mesh = box_hold
    away = motion.replace(object_pos=motion.object_pos + [0.3, 0.0, 0.0])
    cleared, record = clear_palms(away, mesh, (0, 1))
    np.testing.assert_array_equal(cleared.local_rot, away.local_rot)
    assert record["hands"]["right"]["frames_moved"] == 0


def test_fingers_closed_at_one_pose_open_just_enough_where_the_hand_came_closer():
    """A grasp closed onto a cylinder 8 mm under the palm face, then the wrist moved 3 mm toward it
    on two of three frames:
    there the touching fingers go in, and opening them per frame puts every phalanx back at least
    at the clearance (trimesh), while the frame that did not move keeps its closure."""
    wrist_pos, wrist_rot = np.array([0.0, 0.0, 1.0]), rot.identity(())
    cyl = trimesh.creation.cylinder(radius=0.03, height=0.2, sections=32)
    cyl.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [0, 1, 0]))
    cyl.apply_translation(wrist_pos + [-0.02, 0.075, -hands.PALM_FACE_DEPTH_M - 0.038])
    grasp = close_hand(cyl, wrist_pos, wrist_rot, "L", gap_m=TOUCH_CLEARANCE_M)
    assert grasp.in_contact.sum() >= 3
    towards = np.array([0.0, 0.0, -0.003])
    pos = np.stack([wrist_pos, wrist_pos + towards, wrist_pos + towards])
    quat = np.tile(wrist_rot, (3, 1))
    angles = np.tile(grasp.angles, (3, 1))
    sdf = MeshDistance(cyl)
    before = finger_grasp.finger_clearances(sdf, pos, quat, angles, 0)
    assert before[1].min() < TOUCH_CLEARANCE_M - 0.001  # the moved hand's fingers come nearer than the clearance
    opened = open_to_clear(sdf, pos, quat, angles, 0, TOUCH_CLEARANCE_M)
    np.testing.assert_array_equal(opened[0], angles[0])
    for t in (1, 2):
        a, b, radius = hands.finger_capsules(
            np.tile(pos[t], (2, 1)), np.tile(quat[t], (2, 1)), hands.angles_to_hand_rot(opened[t][None])[0]
        )
        s = np.linspace(0, 1, 21)
        pts = a[:15, None] + s[None, :, None] * (b - a)[:15, None]
        depth = trimesh.proximity.signed_distance(cyl, pts.reshape(-1, 3)).reshape(15, -1) + radius[:15, None]
        assert depth.max() <= -TOUCH_CLEARANCE_M + 0.001
        # Opened, not flattened: each opened finger keeps a part of its flexion (it still wraps).
        assert np.all(opened[t] <= np.maximum(angles[t], 0.0) + 1e-12)
    assert np.abs(opened[1] - angles[1]).max() > 0.05


def test_a_finger_that_cannot_clear_straight_opens_to_its_straight_clearance():
    """The palm face 0.5 mm over a wide box, nearer than the clearance: curled fingers go into the box,
    and a straight one cannot reach the clearance either; each finger is opened to the straight
    finger's clearance (measured with trimesh), not left inside."""
    wrist_pos, wrist_rot = np.array([0.0, 0.0, 1.0]), rot.identity(())
    box = trimesh.creation.box(extents=(0.4, 0.4, 0.1))
    box.apply_translation(wrist_pos + [0.0, 0.0, -hands.PALM_FACE_DEPTH_M - 0.0005 - 0.05])
    curled = np.full((1, hands.NUM_FINGER_DOFS), 0.0)
    flex = hands.DOF_KIND == "flex"
    curled[0, flex] = 0.6
    sdf = MeshDistance(box)
    pos, quat = wrist_pos[None], wrist_rot[None]

    def depths(angles):
        a, b, radius = hands.finger_capsules(np.tile(pos[0], (2, 1)), np.tile(quat[0], (2, 1)), hands.angles_to_hand_rot(angles)[0])
        s = np.linspace(0, 1, 21)
        pts = a[:15, None] + s[None, :, None] * (b - a)[:15, None]
        # trimesh: positive inside; per finger (3 capsules), the deepest phalanx surface.
        d = trimesh.proximity.signed_distance(box, pts.reshape(-1, 3)).reshape(15, -1) + radius[:15, None]
        return -d.max(axis=1).reshape(5, 3).max(axis=1)  # (5,) clearance of each finger, m

    straight = depths(np.zeros_like(curled))
    assert straight.max() < TOUCH_CLEARANCE_M - 0.001  # no finger can reach the clearance
    assert depths(curled).min() < 0.0  # curled, they go in
    opened = open_to_clear(sdf, pos, quat, curled, 0, TOUCH_CLEARANCE_M)
    np.testing.assert_allclose(depths(opened), straight, atol=0.0005)


class _TrimeshDistance:
    """Signed distance (positive outside) by trimesh, independent of the builder's MeshDistance."""

    def __init__(self, mesh):
        self.mesh = mesh

    def __call__(self, points):
        return -trimesh.proximity.signed_distance(self.mesh, points), None


def _arm_clearance_m(motion, mesh, side: int) -> np.ndarray:
    """(T,) one arm's least capsule clearance to ``mesh`` (in the object's frame), by trimesh."""
    return arm_clearance(motion.joints, motion.global_rot, motion.object_pos, motion.object_rot, _TrimeshDistance(mesh), side)


@pytest.fixture(scope="module")
def forearm_through_a_block(box_hold):
    """The box hold's pose with a 4 cm block (the object) around a point 1 cm off the right
    forearm's axis, halfway along it, on every frame."""
    motion, _ = box_hold
    elbow, wrist = motion.joints[:, BODY_INDEX["R_Elbow"]], motion.joints[:, BODY_INDEX["R_Wrist"]]
    shoulder = motion.joints[:, BODY_INDEX["R_Shoulder"]]
    # 1 cm off the axis, on the side of the elbow's bend (toward the shoulder-wrist line)
    bend = (shoulder + wrist) / 2 - elbow
    bend /= np.linalg.norm(bend, axis=-1, keepdims=True)
    centre = (elbow + wrist) / 2 + 0.01 * bend
    block = trimesh.creation.box([0.04, 0.04, 0.04])
    return motion.replace(object_pos=centre, object_rot=rot.identity((motion.num_frames,))), block


def test_an_elbow_turns_its_forearm_out_of_the_object_and_the_wrist_stays(forearm_through_a_block):
    motion, block = forearm_through_a_block
    assert _arm_clearance_m(motion, block, 1).max() < -0.02  # the forearm runs through the block
    cleared, record = clear_arms(motion, block, distance=_TrimeshDistance(block))
    assert _arm_clearance_m(cleared, block, 1).min() >= ARM_CLEARANCE_M - 1e-9
    assert record["right"]["frames_turned"] == motion.num_frames
    assert 0 < record["right"]["max_turn_deg"] <= 180
    # The left arm, clear of the block, is untouched; so is every body but the right arm's.
    assert record["left"]["frames_turned"] == 0
    right_arm = [BODY_INDEX[f"R_{p}"] for p in ("Shoulder", "Elbow", "Wrist")]
    others = [b for b in range(motion.local_rot.shape[1]) if b not in right_arm]
    np.testing.assert_array_equal(cleared.local_rot[:, others], motion.local_rot[:, others])
    wrist = BODY_INDEX["R_Wrist"]
    np.testing.assert_allclose(cleared.joints[:, wrist], motion.joints[:, wrist], atol=1e-9)
    np.testing.assert_allclose(np.abs(np.sum(cleared.global_rot[:, wrist] * motion.global_rot[:, wrist], axis=-1)), 1.0, atol=1e-12)
    # The hand below the wrist keeps its world pose too (the hand point is the wrist's child).
    hand = BODY_INDEX["R_Hand"]
    np.testing.assert_allclose(cleared.joints[:, hand], motion.joints[:, hand], atol=1e-9)


def _swivel_angle(before, after) -> np.ndarray:
    """(T,) the right elbow's turn about the shoulder-wrist axis from one pose to the other, rad."""
    s, e, w = (BODY_INDEX[f"R_{p}"] for p in ("Shoulder", "Elbow", "Wrist"))
    j0, j1 = before.joints, after.joints
    axis = (j0[:, w] - j0[:, s]) / np.linalg.norm(j0[:, w] - j0[:, s], axis=-1, keepdims=True)

    def perpendicular(j):
        v = j[:, e] - j[:, s]
        return v - np.sum(v * axis, axis=-1, keepdims=True) * axis

    a, b = perpendicular(j0), perpendicular(j1)
    return np.arctan2(np.sum(np.cross(a, b) * axis, axis=-1), np.sum(a * b, axis=-1))


def test_a_run_of_frames_turns_by_one_angle(forearm_through_a_block):
    # Per-frame turns on the grid made a strumming elbow jitter between neighbouring grid angles:
    # here the block moves along the forearm from frame to frame, so frames alone would need
    # different turns.
    motion, block = forearm_through_a_block
    elbow, wrist = motion.joints[:, BODY_INDEX["R_Elbow"]], motion.joints[:, BODY_INDEX["R_Wrist"]]
    along = np.linspace(-0.25, 0.25, motion.num_frames)[:, None] * (wrist - elbow)
    motion = motion.replace(object_pos=motion.object_pos + along)

    def frame(t):  # the motion held at one of its frames (two frames: a motion's least)
        return motion.replace(**{k: getattr(motion, k)[[t, t]] for k in ("root_pos", "local_rot", "object_pos", "object_rot")})

    alone = [clear_arms(frame(t), block, distance=_TrimeshDistance(block))[1] for t in (0, motion.num_frames - 1)]
    assert alone[0]["right"]["max_turn_deg"] != alone[1]["right"]["max_turn_deg"]
    cleared, record = clear_arms(motion, block, distance=_TrimeshDistance(block))
    angle = _swivel_angle(motion, cleared)
    np.testing.assert_allclose(angle, angle[0], atol=1e-9)
    assert np.degrees(abs(angle[0])) == pytest.approx(record["right"]["max_turn_deg"], abs=0.05)


def test_a_swivel_turns_the_elbow_about_the_shoulder_wrist_axis_by_the_angle(box_hold):
    motion, _ = box_hold
    s, e, w = (BODY_INDEX[f"R_{p}"] for p in ("Shoulder", "Elbow", "Wrist"))
    angle = np.linspace(-2.0, 2.5, motion.num_frames)
    turned = motion.replace(local_rot=swivel(motion.root_pos, motion.local_rot, 1, angle))
    np.testing.assert_allclose(_swivel_angle(motion, turned), angle, atol=1e-6)
    j0, j1 = motion.joints, turned.joints
    np.testing.assert_allclose(np.linalg.norm(j1[:, e] - j1[:, s], axis=-1), np.linalg.norm(j0[:, e] - j0[:, s], axis=-1), atol=1e-9)
    np.testing.assert_allclose(j1[:, w], j0[:, w], atol=1e-9)


def test_a_turn_ramps_in_and_out_around_the_frames_that_need_it():
    need = np.zeros(10)
    need[4], need[5], need[9] = 0.3, 0.6, -0.3
    # Tents of half-width ramp + 1 = 3 frames (factors 1, 2/3, 1/3), the larger magnitude winning:
    # frame 4's 0.1, 0.2, 0.3, 0.2, 0.1 at frames 2-6 lose to frame 5's 0.2, 0.4, 0.6, 0.4, 0.2 at 3-7,
    # and frame 9's -0.1, -0.2, -0.3 at 7-9 lose at 7 (0.2 is larger).
    expected = [0.0, 0.0, 0.1, 0.2, 0.4, 0.6, 0.4, 0.2, -0.2, -0.3]
    np.testing.assert_allclose(swivel_profile(need, ramp_frames=2), expected, atol=1e-12)


@pytest.mark.parametrize("name", sorted(list_tasks()))
def test_no_builtin_arm_goes_into_its_object(name):
    # Touching is allowed (a forearm on the guitar's rim, a few millimetres deep as a pressed palm
    # is), passing through is not: the shipped GuitarPlay's strumming forearm was 8 cm inside.
    bundle = TaskBundle.load(name)
    distance = MeshDistance(bundle.object_mesh)
    for motion in (bundle.reference, bundle.drive_or_reference):
        for side in (0, 1):
            clearance = arm_clearance(motion.joints, motion.global_rot, motion.object_pos, motion.object_rot, distance, side)
            assert clearance.min() > -0.005, (name, side, clearance.min())
