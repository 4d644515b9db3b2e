"""The step reward with every term non-zero, against exponents worked out by hand.

Each term's error has its own size (0.05 m^2, 0.25 rad^2, 1 and 4 (m/s)^2 ...) and the custom
weights are all different, so a weight used for the wrong term (the object's angular-velocity
weight for its linear one, say) changes the number.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from zerohoi_env import rewards as rw
from zerohoi_env.skeleton import BODY_INDEX, NUM_BODIES

CUSTOM = rw.RewardWeights(
    body_pos=-1.5,
    body_rot=-0.7,
    body_vel=-0.05,
    body_angvel=-0.01,
    obj_pos=-20.0,
    obj_rot=-3.0,
    obj_vel=-0.4,
    obj_angvel=-0.03,
    action=-0.02,
    acc=-0.03,
    contact=-2.0,
    contact_threshold_n=1.5,
    w_body=0.5,
    w_obj=0.25,
    w_reg=0.15,
    w_contact=0.1,
)


def quat_z(angle: float) -> np.ndarray:
    return np.array([math.cos(angle / 2), 0.0, 0.0, math.sin(angle / 2)])


def step_terms(w: rw.RewardWeights) -> tuple[float, float, float, float, float]:
    zeros = np.zeros((NUM_BODIES, 3))
    ident = np.tile([1.0, 0.0, 0.0, 0.0], (NUM_BODIES, 1))
    pos = zeros.copy()
    pos[3] = [0.1, 0.0, 0.0]  # 0.01 m^2
    pos[5] = [0.0, 0.2, 0.0]  # 0.04 m^2
    quat = ident.copy()
    quat[7] = -quat_z(0.5)  # 0.25 rad^2 (the sign of a quaternion does not matter)
    vel = zeros.copy()
    vel[0] = [1.0, 0.0, 0.0]  # 1 (m/s)^2
    ang = zeros.copy()
    ang[1] = [0.0, 0.0, 2.0]  # 4 (rad/s)^2
    r_body = rw.body_reward(pos, zeros, quat, ident, vel, zeros, ang, zeros, w)
    # object: 0.01 m^2, 0.04 rad^2, 0.25 (m/s)^2, 4 (rad/s)^2
    r_obj = rw.object_reward(
        [0.1, 0.0, 0.0], [0.0, 0.0, 0.0], quat_z(0.2), quat_z(0.0), [0.0, 0.5, 0.0], [0, 0, 0], [2.0, 0, 0], [0, 0, 0], w
    )
    action = np.zeros(69)
    action[:2] = [3.0, 4.0]  # ||a|| = 5
    prev = zeros.copy()
    prev[2] = [0.0, 0.6, 0.8]  # |dv| = 1
    prev[4] = [-2.0, 0.0, 0.0]  # |dv| = 2
    r_reg = rw.regularisation_reward(action, zeros, prev, w)
    labels = rw.ContactLabels.from_lists(contact=["L_Wrist", "R_Wrist"], separate=["Head"])
    forces = np.zeros((NUM_BODIES, 3))
    forces[BODY_INDEX["L_Hand"]] = [0.0, 3.0, 0.0]  # agrees
    forces[BODY_INDEX["R_Wrist"]] = [1.2, 0.0, 0.0]  # 1.2 N, labelled contact: agrees at 1 N, a mismatch at 1.5 N
    forces[BODY_INDEX["Head"]] = [0.0, 0.0, 5.0]  # separate, touched: mismatch
    r_contact, match = rw.contact_reward(rw.labelled_part_forces(forces, labels), labels, w)
    return r_body, r_obj, r_reg, r_contact, match


def test_every_term_with_the_default_weights():
    r_body, r_obj, r_reg, r_contact, match = step_terms(rw.RewardWeights())
    assert math.log(r_body) == pytest.approx(-1.0 * 0.05 - 0.3 * 0.25 - 0.02 * 1.0 - 0.02 * 4.0, rel=1e-12)  # -0.225
    assert math.log(r_obj) == pytest.approx(-20.0 * 0.01 - 2.0 * 0.04 - 0.2 * 0.25 - 0.02 * 4.0, rel=1e-12)  # -0.41
    assert math.log(r_reg) == pytest.approx(-0.01 * 5.0 - 0.01 * 3.0, rel=1e-12)  # -0.08
    assert math.log(r_contact) == pytest.approx(-3.0, rel=1e-12) and match == pytest.approx(2 / 3)
    product = rw.combine(r_body, r_obj, r_reg, r_contact, "product")
    assert product == pytest.approx(math.exp(-0.225 - 0.41 - 0.08 - 3.0), rel=1e-12)
    total = rw.combine(r_body, r_obj, r_reg, r_contact, "sum")
    assert total == pytest.approx(0.4 * math.exp(-0.225) + 0.3 * math.exp(-0.41) + 0.1 * math.exp(-0.08) + 0.2 * math.exp(-3.0), rel=1e-12)


def test_every_term_with_all_weights_different():
    r_body, r_obj, r_reg, r_contact, match = step_terms(CUSTOM)
    body = -1.5 * 0.05 - 0.7 * 0.25 - 0.05 * 1.0 - 0.01 * 4.0  # -0.34
    obj = -20.0 * 0.01 - 3.0 * 0.04 - 0.4 * 0.25 - 0.03 * 4.0  # -0.54
    reg = -0.02 * 5.0 - 0.03 * 3.0  # -0.19
    assert math.log(r_body) == pytest.approx(body, rel=1e-12)
    assert math.log(r_obj) == pytest.approx(obj, rel=1e-12)
    assert math.log(r_reg) == pytest.approx(reg, rel=1e-12)
    assert math.log(r_contact) == pytest.approx(-2.0 * 2, rel=1e-12) and match == pytest.approx(1 / 3)
    assert rw.combine(r_body, r_obj, r_reg, r_contact, "product", CUSTOM) == pytest.approx(math.exp(body + obj + reg - 4.0), rel=1e-12)
    total = 0.5 * math.exp(body) + 0.25 * math.exp(obj) + 0.15 * math.exp(reg) + 0.1 * math.exp(-4.0)
    assert rw.combine(r_body, r_obj, r_reg, r_contact, "sum", CUSTOM) == pytest.approx(total, rel=1e-12)


def test_contact_threshold_boundary_is_inclusive():
    labels = rw.ContactLabels.from_lists(contact=["Pelvis"], separate=["Head"])
    w = rw.RewardWeights(contact_threshold_n=1.5)
    at = np.array([1.5, 1.5])  # pelvis touches (agrees), head touches (mismatch)
    below = np.nextafter(at, 0.0)  # neither touches: pelvis mismatch, head agrees
    np.testing.assert_array_equal(rw.part_touches(at, w), [True, True])
    np.testing.assert_array_equal(rw.part_touches(below, w), [False, False])
    assert rw.contact_reward(at, labels, w) == (pytest.approx(math.exp(-3.0)), 0.5)
    assert rw.contact_reward(np.array([1.5, 0.0]), labels, w) == (1.0, 1.0)
    assert rw.contact_reward(np.array([below[0], 2.0]), labels, w) == (pytest.approx(math.exp(-6.0)), 0.0)


def test_lambdas_are_in_term_order():
    assert rw.body_lambdas(CUSTOM) == (-1.5, -0.7, -0.05, -0.01)
    assert rw.object_lambdas(CUSTOM) == (-20.0, -3.0, -0.4, -0.03)


def test_geodesic_angle_near_identity_and_half_turn():
    assert rw.geodesic_angle(quat_z(0.0), quat_z(0.0)) == 0.0
    assert rw.geodesic_angle(quat_z(math.pi), quat_z(0.0)) == pytest.approx(math.pi, rel=1e-12)
    # a dot product a hair above 1 (rounding) is clipped, not NaN
    q = np.array([1.0 + 1e-16, 0.0, 0.0, 0.0])
    assert rw.geodesic_angle(q, q) == 0.0
