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
