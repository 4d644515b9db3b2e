"""The ray prior's two-level signed distance against the analytic one of a sphere (|p| - r)."""

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from reference_builder.pose6d.estimator import _surface_samples
from reference_builder.pose6d.ray_prior import EXACT_M, RayPrior


def test_signed_distance_is_exact_near_the_surface_and_signed_everywhere():
    pts, normals = _surface_samples(trimesh.creation.icosphere(subdivisions=4, radius=0.1), 60000)
    prior = RayPrior(cKDTree(pts), pts, normals, None, (False, False))
    rng = np.random.default_rng(1)
    direction = rng.normal(size=(400, 3))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    radius = rng.uniform(0.0, 0.6, size=400)  # from the centre out to 0.5 m off the surface
    local = direction * radius[:, None]
    truth = radius - 0.1
    sd = prior.signed_distance(local, np.full(400, EXACT_M))
    near = np.abs(truth) < EXACT_M
    # the 60k samples of a 0.1 m sphere are about 1.5 mm apart
    assert np.abs(sd[near] - truth[near]).max() < 0.003
    assert np.all(np.sign(sd[~near]) == np.sign(truth[~near]))
    # far away the coarse samples overestimate the distance by at most their spacing
    assert np.all(np.abs(sd[~near]) >= np.abs(truth[~near]) - 1e-9)
    assert np.all(np.abs(sd[~near]) <= np.abs(truth[~near]) + prior.coarse_spacing)


def test_a_contact_band_between_the_coarse_grid_points_is_found():
    # A 0.1 m sphere 2.5 m down the optical axis, the hand 1 cm in front of its near pole
    # (z = 2.39). Sliding by f moves the pole to 2.4 f: the 5 mm penetration and 2 cm gap
    # tolerances leave the pole in [2.385, 2.41], f in [0.9938, 1.0042], a band of 1 %
    # in log f against the coarse grid's 2.9 % (log 2 over 24 steps); the start (s = 0.9) puts
    # its nearest grid points at f = 0.987 and 1.015, both outside.
    from reference_builder.pose6d.geometry import CamPose

    pts, normals = _surface_samples(trimesh.creation.icosphere(subdivisions=4, radius=0.1), 60000)
    palm = np.array([[0.0, 0.0, 2.39]])
    prior = RayPrior(
        cKDTree(pts), pts, normals, np.stack([palm, palm + 1.0]), (True, False), gap_tolerance_m=0.02, penetration_tolerance_m=0.005
    )
    start = CamPose(np.eye(3), np.array([0.0, 0.0, 2.5 * 0.9]), 0.9)
    grid = np.exp(np.linspace(np.log(0.7 / 0.9), np.log(1.4 / 0.9), prior.steps)) * 0.9
    assert not np.any((grid > 0.9938) & (grid < 1.0042))
    pose = prior.along_ray(start)
    near_pole = pose.t[2] - 0.1 * pose.s
    assert 2.385 - 1e-3 <= near_pole <= 2.41 + 1e-3
    assert prior.factor(pose) == 1.0
