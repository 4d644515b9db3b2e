"""Rotation sets, the paper's loss terms and frame conversions against hand-computed values."""

import numpy as np
import pytest
import torch

from reference_builder.pose6d import losses
from reference_builder.pose6d.geometry import CamPose, Crop, from_world, to_world
from reference_builder.pose6d.views import view_rotations
from reference_builder.raster import Camera
from zerohoi_env import body, skeleton


@pytest.mark.parametrize("name,count", [("cube24", 24), ("ico60", 60)])
def test_rotation_groups_are_distinct_proper_and_closed(name, count):
    Rs = view_rotations(name)
    assert Rs.shape == (count, 3, 3)
    np.testing.assert_allclose(np.einsum("nij,nkj->nik", Rs, Rs), np.broadcast_to(np.eye(3), Rs.shape), atol=1e-9)
    np.testing.assert_allclose(np.linalg.det(Rs), 1.0, atol=1e-9)
    flat = Rs.reshape(count, 9)
    gaps = np.linalg.norm(flat[:, None] - flat[None], axis=-1) + np.eye(count) * 10
    assert gaps.min() > 0.1  # all distinct
    for a in Rs:
        for b in Rs:
            assert np.min(np.linalg.norm(flat - (a @ b).reshape(9), axis=1)) < 1e-8  # closed


def test_tilted_cube_set_holds_the_cube_group():
    Rs = view_rotations("cube24_tilt")
    cube = view_rotations("cube24")
    assert Rs.shape == (120, 3, 3)
    for c in cube:
        assert np.min(np.linalg.norm(Rs - c, axis=(1, 2))) < 1e-9
    with pytest.raises(ValueError, match="view set"):
        view_rotations("dodeca")


def test_relative_depth_normalisation_by_hand():
    d = torch.tensor([1.0, 2.0, 3.0, 4.0, 10.0])
    # median 3; |d - 3| = 2, 1, 0, 1, 7 with mean 2.2
    expected = torch.tensor([-2.0, -1.0, 0.0, 1.0, 7.0]) / 2.2
    torch.testing.assert_close(losses.normalize_relative_depth(d), expected)
    # invariant to scale and shift: an affine copy of the depth has zero loss
    assert float(losses.relative_depth_loss(d, 3.0 * d + 5.0)) == pytest.approx(0.0, abs=1e-6)


def test_silhouette_loss_by_hand():
    obj_obs = torch.tensor([[1.0, 0.0], [0.0, 0.0]])
    human = torch.tensor([[0.0, 1.0], [0.0, 0.0]])
    union = torch.tensor([[1.0, 1.0], [0.0, 0.0]])
    pred = torch.tensor([[0.5, 1.0], [0.0, 1.0]])
    # union term: predicted union = [[.5, 1], [0, 1]], |diff| mean = (0.5 + 1) / 4
    # object term: |obj - pred| mean = (0.5 + 1 + 1) / 4, weighted by 0.5
    value = losses.silhouette_loss(union, human, obj_obs, pred, lambda_obj=0.5)
    assert float(value) == pytest.approx(1.5 / 4 + 0.5 * 2.5 / 4)


def test_contact_loss_by_hand():
    surface = torch.zeros(1, 3)
    palm = torch.tensor(
        [
            [[0.05, 0.0, 0.0], [0.2, 0.0, 0.0]],  # left: one point within 10 cm
            [[0.0, 0.03, 0.0], [0.0, 0.0, 0.04]],
        ]
    )  # right: both within
    assert float(losses.contact_loss(palm, surface, (True, False))) == pytest.approx(0.05)
    assert float(losses.contact_loss(palm, surface, (True, True))) == pytest.approx((0.05 + 0.03 + 0.04) / 3)
    assert float(losses.contact_loss(palm, surface, (False, False))) == 0.0
    far = torch.full((2, 2, 3), 1.0)
    assert float(losses.contact_loss(far, surface, (True, True))) == 0.0


def test_body_sdf_matches_the_core_and_penetration_is_the_mean_depth_inside():
    root, local = skeleton.rest_pose(1)
    joints, grot = skeleton.forward_kinematics(root, local)
    rng = np.random.default_rng(0)
    pts = rng.uniform([-0.4, -0.9, 0.0], [0.4, 0.9, 1.8], size=(300, 3))
    expected = body.body_signed_distance(pts, joints[0], grot[0])
    sdf = losses.BodySDF(joints[0], grot[0])
    got = sdf(torch.as_tensor(pts)).numpy()
    np.testing.assert_allclose(got, expected, atol=1e-9)
    assert (expected < 0).any() and (expected > 0).any()
    pen = float(losses.penetration_loss(torch.as_tensor(pts), sdf))
    assert pen == pytest.approx(np.mean(np.maximum(-expected, 0.0)))
    # a point on the pelvis joint lies inside: pushed out with a positive loss and gradient away
    p = torch.tensor(joints[0, :1], requires_grad=True)
    loss = losses.penetration_loss(p, sdf)
    loss.backward()
    assert float(loss.detach()) > 0.02 and float(p.grad.norm()) > 0


def test_world_camera_pose_round_trip_and_crop_camera():
    cam = Camera.look_at([2.5, 1.0, 1.4], [0.0, 0.0, 1.0])
    pos, q = np.array([0.3, -0.1, 1.2]), np.array([0.9, 0.1, -0.3, 0.2]) / np.linalg.norm([0.9, 0.1, -0.3, 0.2])
    pose = from_world(pos, q, 1.1, cam)
    p2, q2, s2 = to_world(pose, cam)
    np.testing.assert_allclose(p2, pos, atol=1e-12)
    assert abs(abs(np.dot(q2, q)) - 1.0) < 1e-12 and s2 == pytest.approx(1.1)
    v = np.array([[0.05, 0.02, -0.03]])
    world = 1.1 * v @ __import__("zerohoi_env.rotations", fromlist=["to_matrix"]).to_matrix(q).T + pos
    np.testing.assert_allclose(pose.transform(v), cam.to_camera(world), atol=1e-12)
    crop = Crop(x0=100.0, y0=150.0, side=200.0, size=80)
    uv_full, _ = cam.project(world)
    uv_crop, _ = crop.camera(cam).project(world)
    np.testing.assert_allclose(uv_crop, (uv_full - [100.0, 150.0]) * 0.4, atol=1e-9)
    assert isinstance(CamPose(np.eye(3), np.zeros(3)).s, float)


def test_symmetry_aware_rotation_error_by_hand():
    from reference_builder.pose6d.synthetic import rotation_error_deg
    from zerohoi_env import rotations as rot

    ident = np.array([1.0, 0.0, 0.0, 0.0])
    half_z = rot.from_axis_angle(np.array([0.0, 0.0, np.pi]))
    quarter_z = rot.from_axis_angle(np.array([0.0, 0.0, np.pi / 2]))
    d2 = {"type": "discrete", "rotations": [list(ident), list(half_z)]}
    assert rotation_error_deg(half_z, ident, d2) == pytest.approx(0.0, abs=1e-6)
    assert rotation_error_deg(quarter_z, ident, d2) == pytest.approx(90.0)
    assert rotation_error_deg(half_z, ident, {"type": "none"}) == pytest.approx(180.0)
    axial = {"type": "axial", "axis": [0.0, 0.0, 1.0], "rotations": [list(ident)]}
    spin_tilt = rot.multiply(rot.from_axis_angle(np.array([np.deg2rad(30.0), 0.0, 0.0])), quarter_z)
    assert rotation_error_deg(spin_tilt, ident, axial) == pytest.approx(30.0)
    assert rotation_error_deg(half_z, ident, {"type": "spherical"}) == 0.0


def test_a_human_object_union_mask_is_read_as_the_human_alone():
    from reference_builder.pose6d.config import ObjectObservation
    from reference_builder.pose6d.geometry import crop_observation

    cam = Camera(width=40, height=40, fx=40.0, fy=40.0, cx=20.0, cy=20.0)
    obj = np.zeros((40, 40), bool)
    obj[10:20, 10:20] = True
    human = np.zeros((40, 40), bool)
    human[15:35, 15:35] = True
    rgb = np.zeros((40, 40, 3), np.uint8)
    crop = Crop(0.0, 0.0, 40.0, 40)
    apart = crop_observation(ObjectObservation(rgb, human & ~obj, obj, None, cam), crop, None, False)
    union = crop_observation(ObjectObservation(rgb, human | obj, obj, None, cam), crop, None, False)
    np.testing.assert_array_equal(apart.human, union.human)
    assert apart.human[12, 12] == 0 and apart.human[30, 30] == 1


def test_benchmark_symmetry_adds_the_geometric_half_turns():
    import trimesh

    from reference_builder.pose6d.synthetic import with_geometric_symmetry

    box = trimesh.creation.box(extents=(0.4, 0.3, 0.2))
    sym = with_geometric_symmetry({"type": "none"}, box)
    assert sym["type"] == "discrete" and len(sym["rotations"]) == 4  # a cuboid's D2 group
