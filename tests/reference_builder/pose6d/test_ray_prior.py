"""The no-depth ray prior: size and distance from the template's size and the touching hand,
on a sphere whose answer follows by hand."""

import numpy as np
import pytest
import trimesh
from scipy.spatial import cKDTree

from reference_builder.pose6d.estimator import _surface_samples
from reference_builder.pose6d.geometry import CamPose
from reference_builder.pose6d.ray_prior import RayPrior


@pytest.fixture(scope="module")
def sphere():
    """A 0.1 m sphere's surface samples and normals (the template frame)."""
    pts, normals = _surface_samples(trimesh.creation.icosphere(subdivisions=4, radius=0.1), 60000)
    return cKDTree(pts), pts, normals


def _prior(sphere, palm, contact=(True, False)):
    tree, pts, normals = sphere
    palms = np.stack([palm, palm + 0.5])  # the right hand is far away (and not in contact)
    return RayPrior(tree, pts, normals, palms, contact)


def test_a_touching_hand_pins_size_and_distance(sphere):
    # The object is the sphere at 1.1 x its size (radius 0.11 m) 3.3 m down the optical axis; the
    # hand touches its rim at (0.11, 0, 3.3). The hypothesis has the same image: (R, t/f, s/f)
    # with f = 1.65, i.e. t = (0, 0, 2), s = 1.1 / 1.65. Only f = 1.65 puts the rim on the hand.
    prior = _prior(sphere, np.array([[0.11, 0.0, 3.3]]))
    start = CamPose(np.eye(3), np.array([0.0, 0.0, 2.0]), 1.1 / 1.65)
    pose = prior.along_ray(start)
    assert np.allclose(pose.t, [0.0, 0.0, 3.3], atol=0.01)
    assert pose.s == pytest.approx(1.1, rel=0.01)
    assert pose.t[2] / pose.s == pytest.approx(start.t[2] / start.s)  # still the same image
    assert prior.factor(pose) > 0.99
    # 3 cm short of touching: exp(-0.5 (3/3)^2)
    assert prior.factor(CamPose(np.eye(3), np.array([0.0, 0.0, 3.3]), 0.8)) == pytest.approx(np.exp(-0.5), abs=0.05)


def test_a_hand_inside_the_object_counts_as_penetration(sphere):
    prior = _prior(sphere, np.array([[0.0, 0.0, 3.3], [0.2, 0.0, 3.3]]))
    err = prior.contact_errors(CamPose(np.eye(3), np.array([0.0, 0.0, 3.3]), 1.0), np.ones(1))
    gap, pen = err[0, 0]
    assert gap == pytest.approx(0.0, abs=1e-9)  # one palm point is inside: no gap
    assert pen == pytest.approx(0.1, abs=0.003)  # the centre is 0.1 m deep


def test_without_contact_the_template_size_decides_the_distance(sphere):
    prior = _prior(sphere, np.array([[0.11, 0.0, 3.3]]), contact=(False, False))
    pose = prior.along_ray(CamPose(np.eye(3), np.array([0.1, 0.0, 2.0]), 0.8))
    assert pose.s == pytest.approx(1.0, rel=0.01)
    assert np.allclose(pose.t, [0.125, 0.0, 2.5], rtol=0.01)
    assert prior.factor(pose) == 1.0


def test_a_gap_within_the_tolerance_costs_nothing(sphere):
    tree, pts, normals = sphere
    palm = np.array([[0.115, 0.0, 3.0]])  # 1.5 cm off the rim of the 0.1 m sphere at 3 m
    prior = RayPrior(tree, pts, normals, np.stack([palm, palm + 0.5]), (True, False), gap_tolerance_m=0.02)
    pose = CamPose(np.eye(3), np.array([0.0, 0.0, 3.0]), 1.0)
    assert prior.factor(pose) == 1.0
    assert prior.along_ray(pose).s == pytest.approx(1.0, rel=0.01)  # the size prior decides


def test_contact_cases_touch_a_hand_without_entering_it():
    from reference_builder import templates
    from reference_builder.pose6d.synthetic import CONTACT_M, make_case
    from zerohoi_env import body
    from zerohoi_env import rotations as rot

    tpl = templates.make_template("camera")
    case = make_case(tpl, "camera", "exact", np.random.default_rng(0), contact=True)
    assert any(case.hand_contact)
    world = np.asarray(tpl.vertices) @ rot.to_matrix(case.gt_rot).T + case.gt_pos
    palms = body.palm_points(case.joints, case.global_rot)[0]
    near = cKDTree(world)
    for side in (0, 1):
        assert (near.query(palms[side])[0].min() < CONTACT_M) == case.hand_contact[side]
    assert body.body_signed_distance(world, case.joints, case.global_rot).min() > 0.0
    # the image shows the object where the ground truth puts it: its pixels inside the box of
    # the projected ground-truth vertices
    uv, _ = case.observation.camera.project(world)
    ys, xs = np.nonzero(case.observation.object_mask)
    inside = (xs >= uv[:, 0].min() - 1) & (xs <= uv[:, 0].max() + 1) & (ys >= uv[:, 1].min() - 1) & (ys <= uv[:, 1].max() + 1)
    assert len(xs) > 300 and inside.mean() > 0.99


def test_a_stretched_template_measures_gaps_on_the_stretched_surface(sphere):
    # the 0.1 m sphere stretched by (2, 0.5, 1) is the ellipsoid of semi-axes (0.2, 0.05, 0.1) m;
    # a hand on an axis outside it is nearest to that axis's vertex: 3 cm (x) and 1 cm (y) off
    tree, pts, normals = sphere
    axes = np.array([2.0, 0.5, 1.0])
    pose = CamPose(np.eye(3), np.array([0.0, 0.0, 1.15]), 1.0, axes=axes)
    for palm, gap_m in (([0.23, 0.0, 1.15], 0.03), ([0.0, 0.06, 1.15], 0.01)):
        palm = np.array([palm])
        prior = RayPrior(tree, pts, normals, np.stack([palm, palm + 0.5]), (True, False), size_sigma=10.0)
        gap, pen = prior.contact_errors(pose, np.ones(1))[0, 0]
        assert gap == pytest.approx(gap_m, abs=0.002)
        assert pen == 0.0
    # the same image 1.15 x nearer and smaller: with a weak size prior the slide along the ray
    # makes it touch the hand on the x vertex's ray again, keeping the stretch
    palm = np.array([[0.23, 0.0, 1.15]])
    prior = RayPrior(tree, pts, normals, np.stack([palm, palm + 0.5]), (True, False), size_sigma=10.0)
    placed = prior.along_ray(CamPose(np.eye(3), np.array([0.0, 0.0, 1.0]), 1.0, axes=axes))
    assert np.array_equal(placed.axes, axes)
    assert placed.s == pytest.approx(1.15, rel=0.01)
    assert np.allclose(placed.t, [0.0, 0.0, 1.15], atol=0.01)
