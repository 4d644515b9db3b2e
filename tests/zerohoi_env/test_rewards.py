"""Reward terms against values worked out by hand on tiny inputs."""

import math

import numpy as np
import pytest

from zerohoi_env import rewards as rw
from zerohoi_env.skeleton import BODY_INDEX, LABEL_PARTS, NUM_BODIES


def _quat_z(angle):
    return np.array([math.cos(angle / 2), 0.0, 0.0, math.sin(angle / 2)])


def test_geodesic_angle_is_the_rotation_between_and_ignores_sign():
    assert rw.geodesic_angle(_quat_z(0.3), _quat_z(-0.2)) == pytest.approx(0.5)
    assert rw.geodesic_angle(-_quat_z(0.3), _quat_z(0.3)) == pytest.approx(0.0, abs=1e-7)


def test_body_reward_hand_computed():
    zeros = np.zeros((NUM_BODIES, 3))
    quat = np.tile([1.0, 0.0, 0.0, 0.0], (NUM_BODIES, 1))
    pos = zeros.copy()
    pos[3] = [0.1, 0.0, 0.0]  # 0.01 m^2
    pos[5] = [0.0, 0.2, 0.0]  # 0.04 m^2
    quat_sim = quat.copy()
    quat_sim[7] = _quat_z(0.5)  # 0.25 rad^2
    vel = zeros.copy()
    vel[0] = [1.0, 0.0, 0.0]  # 1 (m/s)^2
    ang = zeros.copy()
    ang[1] = [0.0, 0.0, 2.0]  # 4 (rad/s)^2
    expected = math.exp(-1.0 * 0.05 - 0.3 * 0.25 - 0.02 * 1.0 - 0.02 * 4.0)
    assert rw.body_reward(pos, zeros, quat_sim, quat, vel, zeros, ang, zeros) == pytest.approx(expected, rel=1e-12)
    assert rw.body_reward(zeros, zeros, quat, quat, zeros, zeros, zeros, zeros) == 1.0


def test_object_reward_uses_object_weights():
    w = rw.RewardWeights()
    r = rw.object_reward([0.0, 0.0, 0.1], [0.0, 0.0, 0.0], _quat_z(0.2), _quat_z(0.0), [0.5, 0, 0], [0, 0, 0], [0, 0, 0], [0, 0, 0], w)
    assert r == pytest.approx(math.exp(w.obj_pos * 0.01 + w.obj_rot * 0.04 + w.obj_vel * 0.25), rel=1e-9)


def test_regularisation_reward_hand_computed():
    action = np.zeros(69)
    action[:2] = [3.0, 4.0]  # norm 5
    vel = np.zeros((NUM_BODIES, 3))
    prev = np.zeros((NUM_BODIES, 3))
    vel[2] = [0.0, 0.6, 0.8]  # |dv| = 1
    vel[4] = [2.0, 0.0, 0.0]  # |dv| = 2
    assert rw.regularisation_reward(action, vel, prev) == pytest.approx(math.exp(-0.01 * 5 - 0.01 * 3), rel=1e-12)


def test_contact_reward_counts_only_labelled_parts():
    labels = rw.ContactLabels.from_lists(contact=["L_Wrist", "R_Wrist"], separate=["Head"])
    forces = np.zeros((NUM_BODIES, 3))
    forces[BODY_INDEX["L_Hand"]] = [0.0, 3.0, 0.0]  # left hand grips: agrees with "contact"
    forces[BODY_INDEX["L_Knee"]] = [0.0, 0.0, 50.0]  # an unlabelled part: ignored
    parts = rw.labelled_part_forces(forces, labels)
    np.testing.assert_allclose(parts, [3.0, 0.0, 0.0])
    # R_Wrist has no force but is labelled contact: one mismatch; Head separate and free: fine.
    r, match = rw.contact_reward(parts, labels)
    assert r == pytest.approx(math.exp(-3.0))
    assert match == pytest.approx(2 / 3)
    forces[BODY_INDEX["R_Wrist"]] = [2.0, 0.0, 0.0]
    forces[BODY_INDEX["Head"]] = [0.0, 0.0, -5.0]  # the object touches the head: "separate" violated
    r, match = rw.contact_reward(rw.labelled_part_forces(forces, labels), labels)
    assert r == pytest.approx(math.exp(-3.0)) and match == pytest.approx(2 / 3)


def test_contact_threshold_is_strict_below():
    labels = rw.ContactLabels.from_lists(contact=["Pelvis"], separate=[])
    w = rw.RewardWeights(contact_threshold_n=1.0)
    assert rw.contact_reward(np.array([0.999]), labels, w) == (pytest.approx(math.exp(-3.0)), 0.0)
    assert rw.contact_reward(np.array([1.0]), labels, w) == (1.0, 1.0)


def test_wrist_label_covers_wrist_and_hand_bodies():
    mat = rw.part_matrix()
    row = mat[LABEL_PARTS.index("R_Wrist")]
    assert set(np.flatnonzero(row)) == {BODY_INDEX["R_Wrist"], BODY_INDEX["R_Hand"]}
    assert mat.shape == (17, NUM_BODIES)


def test_no_labels_gives_neutral_contact_reward():
    labels = rw.ContactLabels.from_lists([], [])
    assert rw.contact_reward(np.zeros(0), labels) == (1.0, 1.0)


def test_unknown_part_is_a_value_error():
    with pytest.raises(ValueError, match="L_Finger"):
        rw.ContactLabels.from_lists(["L_Finger"], [])


def test_combine_product_and_sum():
    w = rw.RewardWeights()
    assert rw.combine(0.5, 0.4, 0.9, 0.2, "product") == pytest.approx(0.5 * 0.4 * 0.9 * 0.2)
    assert rw.combine(0.5, 0.4, 0.9, 0.2, "sum", w) == pytest.approx(0.4 * 0.5 + 0.3 * 0.4 + 0.1 * 0.9 + 0.2 * 0.2)
    with pytest.raises(ValueError, match="reward_mode"):
        rw.combine(1, 1, 1, 1, "max")


def test_squared_errors_rows():
    pos = np.array([[1.0, 2.0, 2.0]])
    err = rw.squared_errors(
        pos, np.zeros((1, 3)), _quat_z(1.0)[None], _quat_z(0.0)[None], np.zeros((1, 3)), np.ones((1, 3)), np.zeros((1, 3)), np.zeros((1, 3))
    )
    np.testing.assert_allclose(err[:, 0], [9.0, 1.0, 3.0, 0.0], atol=1e-12)
