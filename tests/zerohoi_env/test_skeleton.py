import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from zerohoi_env import rotations as rot
from zerohoi_env.skeleton import (
    BODY_NAMES,
    L_ELBOW,
    L_HAND,
    L_WRIST,
    NUM_BODIES,
    PARENTS,
    REST_OFFSETS,
    STANDING_ROOT_HEIGHT_M,
    body_index,
    forward_kinematics,
    local_from_global,
    rest_pose,
)


def test_rest_pose_is_cumulative_sum_of_offsets():
    root, local = rest_pose(1)
    joints, global_rot = forward_kinematics(root, local)
    for b in range(NUM_BODIES):
        expected = root[0].copy()
        j = b
        while j > 0:
            expected += REST_OFFSETS[j]
            j = PARENTS[j]
        np.testing.assert_allclose(joints[0, b], expected, atol=1e-12)
    np.testing.assert_allclose(global_rot, rot.identity((1, NUM_BODIES)))


def test_rest_pose_stands_on_the_floor():
    joints, _ = forward_kinematics(*rest_pose(1))
    # ankles 8 cm above the floor, toe joints a few cm: the feet stand on z = 0.
    np.testing.assert_allclose(joints[0, [7, 8], 2], 0.08, atol=1e-9)
    assert 0.02 < joints[0, 10, 2] < 0.04
    assert 0.9 < STANDING_ROOT_HEIGHT_M < 1.0


def test_elbow_bend_90_degrees_moves_wrist_and_hand_as_computed_by_hand():
    root, local = rest_pose(1)
    # Bend the left elbow 90 degrees about world z: the forearm (along +y at rest) turns to -x.
    local[0, L_ELBOW] = rot.from_axis_angle(np.array([0.0, 0.0, np.pi / 2]))
    joints, _ = forward_kinematics(root, local)
    rest, _ = forward_kinematics(*rest_pose(1))
    elbow = rest[0, L_ELBOW]
    wx, wy, wz = REST_OFFSETS[L_WRIST]
    hx, hy, hz = REST_OFFSETS[L_HAND]
    # Rz(90): (x, y, z) -> (-y, x, z)
    np.testing.assert_allclose(joints[0, L_WRIST], elbow + [-wy, wx, wz], atol=1e-12)
    np.testing.assert_allclose(joints[0, L_HAND], elbow + [-wy - hy, wx + hx, wz + hz], atol=1e-12)
    np.testing.assert_allclose(joints[0, : L_ELBOW + 1], rest[0, : L_ELBOW + 1], atol=1e-12)


def test_fk_matches_scipy_composition_on_random_poses():
    rng = np.random.default_rng(0)
    num_frames = 16
    local = rot.from_scipy(Rotation.random(num_frames * NUM_BODIES, random_state=1)).reshape(num_frames, NUM_BODIES, 4)
    root = rng.normal(size=(num_frames, 3))
    joints, global_rot = forward_kinematics(root, local)
    for t in range(num_frames):
        g = [None] * NUM_BODIES
        p = [None] * NUM_BODIES
        for b in range(NUM_BODIES):
            r_local = rot.to_scipy(local[t, b])[0]
            if b == 0:
                g[b], p[b] = r_local, root[t]
            else:
                g[b] = g[PARENTS[b]] * r_local
                p[b] = p[PARENTS[b]] + g[PARENTS[b]].apply(REST_OFFSETS[b])
            np.testing.assert_allclose(joints[t, b], p[b], atol=1e-9)
            np.testing.assert_allclose(rot.to_matrix(global_rot[t, b]), g[b].as_matrix(), atol=1e-9)


def test_unbatched_input_gives_unbatched_output():
    root, local = rest_pose(1)
    joints, global_rot = forward_kinematics(root[0], local[0])
    assert joints.shape == (24, 3) and global_rot.shape == (24, 4)


def test_bad_shapes_are_named():
    with pytest.raises(ValueError, match="local_rot"):
        forward_kinematics(np.zeros((2, 3)), np.zeros((2, 23, 4)))
    with pytest.raises(KeyError, match="unknown body 'Elbow'"):
        body_index("Elbow")


def test_names_follow_smpl_order():
    assert len(BODY_NAMES) == 24
    assert BODY_NAMES[0] == "Pelvis" and BODY_NAMES[22] == "L_Hand" and BODY_NAMES[23] == "R_Hand"
    assert all(PARENTS[b] < b for b in range(1, NUM_BODIES))


def test_local_from_global_inverts_forward_kinematics():
    rng = np.random.default_rng(5)
    local = rot.normalize(rng.normal(size=(3, NUM_BODIES, 4)))
    _, global_rot = forward_kinematics(np.zeros((3, 3)), local)
    back = local_from_global(global_rot)
    np.testing.assert_allclose(rot.to_matrix(back), rot.to_matrix(local), atol=1e-12)
