"""The articulated hands: finger FK against trigonometry, angle round trips, the MJCF against FK."""

import mujoco
import numpy as np
import pytest

from zerohoi_env import hands
from zerohoi_env import rotations as rot
from zerohoi_env.sim import hands as sim_hands

WRIST_POS = np.array([[0.3, 0.5, 1.2], [0.3, -0.5, 1.2]])


def _one(name: str, angle: float) -> np.ndarray:
    angles = np.zeros((1, hands.NUM_FINGER_DOFS))
    angles[0, hands.DOF_NAMES.index(name)] = angle
    return angles


def _tips(angles: np.ndarray, wrist_rot: np.ndarray = rot.identity((2,))) -> np.ndarray:
    return hands.finger_forward_kinematics(WRIST_POS, wrist_rot, hands.angles_to_hand_rot(angles)[0])[2]


def test_names_and_counts_follow_mano_order():
    assert hands.FINGER_JOINT_NAMES[:6] == ("L_Index1", "L_Index2", "L_Index3", "L_Middle1", "L_Middle2", "L_Middle3")
    assert hands.FINGER_JOINT_NAMES[15] == "R_Index1" and hands.FINGER_JOINT_NAMES[-1] == "R_Thumb3"
    assert hands.NUM_FINGER_DOFS == 42 and len(hands.FINGER_JOINT_NAMES) == 30


def test_flat_hand_fingers_point_out_along_the_arm():
    tips = _tips(np.zeros((1, 42)))
    left, right = tips[:5] - WRIST_POS[0], tips[5:] - WRIST_POS[1]
    assert np.allclose(right, left * [1.0, -1.0, 1.0])
    assert np.all(left[:4, 1] > 0.13)  # fingers along +y for the left hand
    assert left[4, 0] > 0.05  # thumb forward
    middle_length = 0.045 + 0.028 + 0.018
    assert np.isclose(left[1, 1], hands.HAND_TABLE[3].offset_m[1] + middle_length)


def test_mcp_flexion_of_90_degrees_points_the_finger_at_the_palm_side():
    tips = _tips(_one("L_Index1_flex", np.pi / 2))
    knuckle = WRIST_POS[0] + np.array(hands.HAND_TABLE[0].offset_m)
    finger_length = 0.040 + 0.024 + 0.016
    assert np.allclose(tips[0], knuckle + [0.0, 0.0, -finger_length], atol=1e-12)


def test_pip_flexion_follows_trigonometry_and_is_mirrored_on_the_right():
    theta = np.radians(35.0)
    knuckle = np.array(hands.HAND_TABLE[0].offset_m)
    pip = knuckle + [0.0, 0.040, 0.0]
    distal = 0.024 + 0.016
    expected_left = WRIST_POS[0] + pip + distal * np.array([0.0, np.cos(theta), -np.sin(theta)])
    assert np.allclose(_tips(_one("L_Index2_flex", theta))[0], expected_left, atol=1e-12)
    expected_right = WRIST_POS[1] + (pip + distal * np.array([0.0, np.cos(theta), -np.sin(theta)])) * [1.0, -1.0, 1.0]
    assert np.allclose(_tips(_one("R_Index2_flex", theta))[5], expected_right, atol=1e-12)


def test_positive_abduction_moves_a_finger_toward_the_thumb_on_both_hands():
    for side, k in (("L", 0), ("R", 5)):
        assert _tips(_one(f"{side}_Index1_abd", 0.3))[k, 0] > _tips(np.zeros((1, 42)))[k, 0] + 0.02


def test_wrist_rotation_carries_the_fingers():
    q = rot.normalize(np.array([[0.9, 0.1, -0.3, 0.2], [0.7, 0.0, 0.5, 0.5]]))
    angles = np.tile(hands.RELAXED_ANGLES_RAD, (1, 1))
    local = _tips(angles) - np.repeat(WRIST_POS, 5, axis=0)
    turned = _tips(angles, q) - np.repeat(WRIST_POS, 5, axis=0)
    assert np.allclose(turned, rot.rotate(np.repeat(q, 5, axis=0), local), atol=1e-12)


def test_angles_round_trip_and_projection_of_foreign_rotations():
    rng = np.random.default_rng(0)
    angles = rng.uniform(hands.DOF_LOWER_RAD, hands.DOF_UPPER_RAD, (20, 42))
    assert np.allclose(hands.hand_rot_to_angles(hands.angles_to_hand_rot(angles)), angles, atol=1e-12)
    # A pure twist about a finger's long axis is no hinge of a PIP joint: it projects to zero.
    hand_rot = rot.identity((1, 30))
    hand_rot[0, 1] = rot.from_axis_angle(np.array([0.0, 0.4, 0.0]))
    assert np.allclose(hands.hand_rot_to_angles(hand_rot), 0.0, atol=1e-12)


def test_relaxed_pose_is_within_limits_and_curled():
    assert np.all(hands.RELAXED_ANGLES_RAD >= hands.DOF_LOWER_RAD) and np.all(hands.RELAXED_ANGLES_RAD <= hands.DOF_UPPER_RAD)
    flex = hands.DOF_KIND == "flex"
    assert np.all(hands.RELAXED_ANGLES_RAD[flex] > 0.0)
    assert hands.relaxed_hand_rot(3).shape == (3, 30, 4)


def test_capsules_and_inside_test():
    hand_rot = hands.relaxed_hand_rot(1)
    a, b, radius = hands.finger_capsules(WRIST_POS[None], rot.identity((1, 2)), hand_rot)
    pos, _, tips = hands.finger_forward_kinematics(WRIST_POS[None], rot.identity((1, 2)), hand_rot)
    assert np.allclose(a, pos) and np.allclose(b[0, hands.TIP_JOINTS], tips[0]) and np.allclose(b[0, 0], pos[0, 1])
    mid = 0.5 * (a + b)
    outside = WRIST_POS[0] + [0.0, 0.0, 0.5]
    palm = WRIST_POS[0] + hands.PALM_BOX_CENTER_LEFT_M
    inside = hands.points_in_hands(np.concatenate([mid, [[outside, palm]]], axis=1), WRIST_POS[None], rot.identity((1, 2)), hand_rot)
    assert inside[0, :30].all() and not inside[0, 30] and inside[0, 31]
    assert radius.shape == (30,)


def test_flat_palm_on_a_plane_keeps_fingers_and_the_wrist_end_of_the_forearm_out():
    face = -hands.PALM_FACE_DEPTH_M
    a, b, radius = hands.finger_capsules(np.zeros((2, 3)), rot.identity((2,)), rot.identity((30,)))
    assert np.all(np.minimum(a[:, 2], b[:, 2]) - radius >= face - 1e-9)
    elbow = -hands.REST_OFFSETS[hands.WRIST_BODIES[0]]  # elbow position in the wrist frame
    fa, fb, fr = hands.forearm_capsules("L")[-1]
    assert min(elbow[2] + fa[2], elbow[2] + fb[2]) - fr >= face - 0.0025


@pytest.mark.parametrize("side", ["L", "R"])
def test_mjcf_hand_matches_numpy_fk(side):
    wrist_pos = WRIST_POS[0 if side == "L" else 1]
    wrist_quat = rot.normalize(np.array([0.8, 0.2, -0.1, 0.5]))
    model = mujoco.MjModel.from_xml_string(sim_hands.welded_hand_xml(side, wrist_pos, wrist_quat))
    data = mujoco.MjData(model)
    rng = np.random.default_rng(1)
    angles = rng.uniform(hands.DOF_LOWER_RAD, hands.DOF_UPPER_RAD, (1, 42))
    hand_rot = hands.angles_to_hand_rot(angles)
    hinges = sim_hands.hand_rot_to_finger_hinges(hand_rot)
    s = 0 if side == "L" else 1
    for name, value in zip(sim_hands.finger_hinge_names(side), hinges[0, s * 21 : (s + 1) * 21]):
        data.qpos[model.jnt_qposadr[model.joint(name).id]] = value
    mujoco.mj_forward(model, data)
    pos, glob, tips = hands.finger_forward_kinematics(np.tile(wrist_pos, (2, 1)), np.tile(wrist_quat, (2, 1)), hand_rot[0])
    own = slice(s * 15, (s + 1) * 15)
    sim_pos = np.array([data.xpos[model.body(n).id] for n in sim_hands.finger_body_names(side)])
    sim_quat = np.array([data.xquat[model.body(n).id] for n in sim_hands.finger_body_names(side)])
    sim_tips = np.array([data.site_xpos[model.site(f"{side}_{f}_tip").id] for f in hands.FINGERS])
    assert np.abs(sim_pos - pos[own]).max() < 1e-6
    assert np.abs(sim_tips - tips[s * 5 : (s + 1) * 5]).max() < 1e-6
    assert rot.angle_between(sim_quat, glob[own]).max() < 1e-6
    assert model.nu == 21 and np.allclose(sim_hands.finger_hinges_to_hand_rot(hinges), rot.positive_w(hand_rot))


def test_mjcf_fragment_masses_and_actuators():
    model = mujoco.MjModel.from_xml_string(sim_hands.welded_hand_xml("L", WRIST_POS[0], rot.identity()))
    index1 = model.body("L_Index1").id
    r, length = 0.0100, 0.040
    assert np.isclose(model.body_mass[index1], 1000.0 * (np.pi * r**2 * length + 4 / 3 * np.pi * r**3))
    act = model.actuator("L_Index1_flex").id
    assert np.isclose(model.actuator_gainprm[act, 0], 8.0) and np.isclose(model.actuator_forcerange[act, 1], 4.0)
    assert model.jnt_limited[model.joint("L_Index2_flex").id]
