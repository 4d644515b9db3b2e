import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from zerohoi_env import body
from zerohoi_env import rotations as rot
from zerohoi_env.skeleton import L_WRIST, NUM_BODIES, REST_OFFSETS, forward_kinematics, rest_pose


def _random_pose(seed, scale=0.6):
    root, _ = rest_pose(1)
    rng = np.random.default_rng(seed)
    local = rot.from_axis_angle(rng.normal(size=(1, NUM_BODIES, 3)) * scale)
    local[0, 0] = rot.from_scipy(Rotation.random(random_state=seed))
    return forward_kinematics(root, local)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_analytic_hand_inside_test_agrees_with_trimesh_contains(seed):
    joints, global_rot = _random_pose(seed)
    left, right = body.hand_meshes(joints[0], global_rot[0])
    assert left.is_watertight and right.is_watertight
    rng = np.random.default_rng(seed)
    points = np.concatenate([rng.uniform(m.bounds[0] - 0.02, m.bounds[1] + 0.02, size=(2000, 3)) for m in (left, right)])
    analytic = body.points_in_hands(points, joints, global_rot)[0]
    exact = left.contains(points) | right.contains(points)
    assert analytic.sum() > 50
    assert np.mean(analytic == exact) > 0.999


def test_mass_and_height_of_an_average_adult():
    """Mass from every primitive's volume (capsule: cylinder + sphere; box: 8 * half extents),
    summed here one by one, and the rest-pose height from the primitives' top and bottom."""
    volume = 0.0
    for c in body.CAPSULES:
        length = float(np.linalg.norm(np.subtract(c.b, c.a)))
        volume += np.pi * c.radius_m**2 * length + 4.0 / 3.0 * np.pi * c.radius_m**3
    for b in body.BOXES:
        volume += 8.0 * b.half_m[0] * b.half_m[1] * b.half_m[2]
    assert body.total_mass_kg() == pytest.approx(1000.0 * volume, rel=1e-12)
    assert body.total_mass_kg() == pytest.approx(70.786, abs=5e-4)  # the documented ~70 kg adult
    joints, global_rot = forward_kinematics(*rest_pose(1))
    z = joints[0, :, 2]  # the zero pose: every body's axes are the world's
    top = max(
        [z[c.body] + max(c.a[2], c.b[2]) + c.radius_m for c in body.CAPSULES] + [z[b.body] + b.center[2] + b.half_m[2] for b in body.BOXES]
    )
    bottom = min(
        [z[c.body] + min(c.a[2], c.b[2]) - c.radius_m for c in body.CAPSULES] + [z[b.body] + b.center[2] - b.half_m[2] for b in body.BOXES]
    )
    mesh = body.body_mesh(joints[0], global_rot[0])
    assert mesh.bounds[1, 2] == pytest.approx(top, abs=1e-9) and mesh.bounds[0, 2] == pytest.approx(bottom, abs=1e-9)
    assert top - bottom == pytest.approx(1.709, abs=1e-9)
    assert abs(mesh.bounds[0, 2]) < 1e-9  # soles on the floor


def test_capsule_mass_matches_the_formula():
    cap = body.CAPSULES[0]
    length = np.linalg.norm(np.subtract(cap.b, cap.a))
    expected = 1000.0 * (np.pi * cap.radius_m**2 * length + 4.0 / 3.0 * np.pi * cap.radius_m**3)
    others = sum(
        1000.0 * (np.pi * c.radius_m**2 * np.linalg.norm(np.subtract(c.b, c.a)) + 4 / 3 * np.pi * c.radius_m**3)
        for c in body.CAPSULES[1:]
        if c.body == cap.body
    )
    assert body.body_masses_kg()[cap.body] == pytest.approx(expected + others)


def test_joints_only_hands_match_rotation_posed_hands_without_twist():
    # Swing the left arm forward with a pure swing (no twist about the bone): joints alone recover it.
    root, local = rest_pose(1)
    local[0, 16] = rot.between_vectors(REST_OFFSETS[L_WRIST], [1.0, 0.3, -0.4])
    joints, global_rot = forward_kinematics(root, local)
    c_rot, r_rot, _, _ = body.hand_boxes(joints, global_rot)
    c_jnt, r_jnt, _, _ = body.hand_boxes(joints)
    np.testing.assert_allclose(c_jnt, c_rot, atol=1e-9)
    np.testing.assert_allclose(r_jnt, r_rot, atol=1e-9)


def test_palm_points_lie_on_the_palm_side():
    joints, global_rot = forward_kinematics(*rest_pose(1))
    palms = body.palm_points(joints, global_rot)
    assert palms.shape == (1, 2, 32, 3)
    # T-pose: palms face down, so the palm points are the lowest points of each hand volume.
    left, right = body.hand_meshes(joints[0], global_rot[0])
    np.testing.assert_allclose(palms[0, 0, :16, 2], left.bounds[0, 2] + 0.0, atol=1e-3 + 0.004)
    assert np.all(palms[0, 0, :, 1] > 0) and np.all(palms[0, 1, :, 1] < 0)


def test_signed_distance_against_hand_computed_values():
    joints, global_rot = forward_kinematics(*rest_pose(1))
    head = body.CAPSULES[5]
    top = joints[0, 15] + np.array(head.b) + [0.0, 0.0, head.radius_m + 0.1]
    centre = joints[0, 15] + np.array(head.a)
    d = body.body_signed_distance(np.stack([top, centre]), joints[0], global_rot[0])
    assert d[0] == pytest.approx(0.1, abs=1e-9)
    assert d[1] == pytest.approx(-head.radius_m, abs=1e-9)
    foot = body.BOXES[0]  # left foot box: its sole is the floor plane when standing
    below_sole = joints[0, foot.body] + np.array(foot.center) * [1.0, 1.0, 0.0] + [0.0, 0.0, -1.0]
    below_sole[2] = -1.0
    assert body.body_signed_distance(below_sole[None], joints[0], global_rot[0])[0] == pytest.approx(1.0, abs=1e-9)


def test_bad_shapes():
    with pytest.raises(ValueError, match="joints"):
        body.points_in_hands(np.zeros((5, 3)), np.zeros((2, 23, 3)))
    joints, global_rot = forward_kinematics(*rest_pose(2))
    with pytest.raises(ValueError, match="points"):
        body.points_in_hands(np.zeros((3, 5, 3)), joints, global_rot)
