import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from zerohoi_env import rotations as rot


def _random(n, seed=0):
    return rot.from_scipy(Rotation.random(n, random_state=seed))


def test_multiply_rotate_and_matrix_agree_with_scipy():
    a, b = _random(50, 1), _random(50, 2)
    v = np.random.default_rng(0).normal(size=(50, 3))
    expected = (rot.to_scipy(a) * rot.to_scipy(b)).as_matrix()
    np.testing.assert_allclose(rot.to_matrix(rot.multiply(a, b)), expected, atol=1e-12)
    np.testing.assert_allclose(rot.rotate(a, v), rot.to_scipy(a).apply(v), atol=1e-12)
    np.testing.assert_allclose(rot.to_matrix(rot.from_matrix(expected)), expected, atol=1e-12)


def test_axis_angle_round_trip_and_small_angles():
    aa = np.random.default_rng(3).normal(size=(40, 3))
    aa /= np.maximum(1.0, np.linalg.norm(aa, axis=1, keepdims=True) / 3.0)
    np.testing.assert_allclose(rot.to_axis_angle(rot.from_axis_angle(aa)), aa, atol=1e-9)
    tiny = np.array([1e-10, 0.0, 0.0])
    np.testing.assert_allclose(rot.from_axis_angle(tiny), [1.0, 5e-11, 0.0, 0.0], atol=1e-15)


def test_slerp_midpoint_and_angle():
    q0 = rot.identity()
    q1 = rot.from_axis_angle(np.array([0.0, 0.0, 1.0]))
    mid = rot.slerp(q0, q1, 0.5)
    np.testing.assert_allclose(rot.to_axis_angle(mid), [0.0, 0.0, 0.5], atol=1e-12)
    np.testing.assert_allclose(rot.angle_between(q0, q1), 1.0, atol=1e-12)
    # the opposite hemisphere is the same rotation: slerp takes the short way
    np.testing.assert_allclose(rot.angle_between(rot.slerp(q0, -q1, 0.5), mid), 0.0, atol=1e-6)


def test_6d_round_trip_and_between_vectors():
    q = _random(20, 4)
    np.testing.assert_allclose(rot.matrix_from_6d(rot.to_6d(q)), rot.to_matrix(q), atol=1e-12)
    a = np.random.default_rng(5).normal(size=(20, 3))
    b = np.random.default_rng(6).normal(size=(20, 3))
    moved = rot.rotate(rot.between_vectors(a, b), a)
    np.testing.assert_allclose(
        moved / np.linalg.norm(moved, axis=1, keepdims=True), b / np.linalg.norm(b, axis=1, keepdims=True), atol=1e-12
    )
    flipped = rot.rotate(rot.between_vectors([1.0, 0, 0], [-1.0, 0, 0]), [1.0, 0, 0])
    np.testing.assert_allclose(flipped, [-1.0, 0, 0], atol=1e-12)


def test_yaw():
    np.testing.assert_allclose(rot.yaw(rot.from_yaw(np.array([0.3, -2.0]))), [0.3, -2.0], atol=1e-12)


def test_twist_about_z_splits_a_turn_about_z_from_a_horizontal_swing():
    # q = swing (about a horizontal axis) * twist (about z); scipy builds both independently.
    rng = np.random.default_rng(4)
    yaw = rng.uniform(-np.pi, np.pi, 20)
    axis = np.stack([np.cos(rng.uniform(0, 2 * np.pi, 20)), np.sin(rng.uniform(0, 2 * np.pi, 20)), np.zeros(20)], axis=1)
    swing = rot.from_scipy(Rotation.from_rotvec(axis * rng.uniform(0.0, 2.5, 20)[:, None]))
    twist = rot.from_scipy(Rotation.from_rotvec(np.outer(yaw, [0.0, 0.0, 1.0])))
    got = rot.twist_about_z(rot.multiply(swing, twist))
    assert rot.angle_between(got, twist).max() < 1e-9
    half_turn = rot.from_axis_angle(np.array([np.pi, 0.0, 0.0]))
    np.testing.assert_array_equal(rot.twist_about_z(half_turn), [1.0, 0.0, 0.0, 0.0])


def test_kabsch_recovers_a_known_batched_rigid_transform():
    rng = np.random.default_rng(0)
    src = rng.normal(size=(6, 3))
    q = _random(4, 3)
    t = rng.normal(size=(4, 3))
    dst = rot.rotate(q[:, None], src[None]) + t[:, None]
    r, t2, s = rot.kabsch(src, dst)
    assert rot.angle_between(q, rot.from_matrix(r)).max() < 1e-9
    np.testing.assert_allclose(t2, t, atol=1e-9)
    np.testing.assert_array_equal(s, np.ones(4))


def test_kabsch_with_scale_recovers_a_similarity_and_without_translation_a_rotation():
    rng = np.random.default_rng(1)
    src = rng.normal(size=(8, 3))
    q = _random(1, 4)[0]
    dst = 2.5 * rot.rotate(q, src) + np.array([0.1, -0.2, 0.3])
    r, t, s = rot.kabsch(src, dst, scale=True)
    assert abs(float(s) - 2.5) < 1e-9
    np.testing.assert_allclose(t, [0.1, -0.2, 0.3], atol=1e-9)
    # Directions only: the best rotation of vectors about the origin, no translation fitted.
    r, t, _ = rot.kabsch(src, rot.rotate(q, src), translate=False)
    np.testing.assert_allclose(r, rot.to_matrix(q), atol=1e-9)
    np.testing.assert_array_equal(t, np.zeros(3))


def test_kabsch_never_returns_a_reflection():
    src = np.random.default_rng(2).normal(size=(10, 3))
    mirrored = src * np.array([1.0, 1.0, -1.0])
    r, _, _ = rot.kabsch(src, mirrored)
    assert abs(np.linalg.det(r) - 1.0) < 1e-9


@pytest.mark.parametrize("angle", [1e-9, 1e-5, 0.5, np.pi - 1e-6, np.pi])
def test_angle_between_is_exact_at_small_and_large_angles(angle):
    # a turn of ``angle`` about an oblique axis, against the identity and with either quaternion sign
    axis = np.array([1.0, 2.0, -2.0]) / 3.0
    q = np.concatenate([[np.cos(angle / 2)], np.sin(angle / 2) * axis])
    for other in (q, -q):
        assert rot.angle_between(other, np.array([1.0, 0.0, 0.0, 0.0])) == pytest.approx(angle, rel=1e-9, abs=1e-15)
