import numpy as np
import pytest
import trimesh

from metrics import penetration as pen
from metrics import sdf
from zerohoi_env import body
from zerohoi_env import rotations as rot
from zerohoi_env.motion import HOIMotion
from zerohoi_env.skeleton import rest_pose

FINE = sdf.SDFGridConfig(spacing_m=0.005, max_nodes_per_axis=128)
HALF = np.array([0.3, 0.05, 0.05])
ROD = trimesh.creation.box(extents=2 * HALF)


def test_exact_signed_distance_of_a_box_matches_the_analytic_box_distance():
    rng = np.random.default_rng(0)
    points = rng.uniform(-0.4, 0.4, size=(3000, 3))
    analytic = body.box_signed_distance(points, np.zeros((1, 3)), np.eye(3)[None], HALF[None])[:, 0]
    np.testing.assert_allclose(sdf.signed_distance(ROD, points), analytic, atol=1e-12)


def test_exact_signed_distance_agrees_with_trimesh_on_a_curved_mesh():
    mesh = trimesh.creation.icosphere(subdivisions=2, radius=0.2)
    points = np.random.default_rng(1).uniform(-0.25, 0.25, size=(300, 3))
    # trimesh's sign convention is the opposite (positive inside)
    np.testing.assert_allclose(sdf.signed_distance(mesh, points), -trimesh.proximity.signed_distance(mesh, points), atol=1e-9)


def test_long_thin_triangles_exact_within_range_and_right_sign_beyond():
    # Fan caps and tall side quads: centroids far from much of their triangle (MeshDistance splits
    # such triangles first; the answers must still be those of the original surface).
    mesh = trimesh.creation.cylinder(radius=0.1, height=0.3, sections=48)
    rng = np.random.default_rng(4)
    points = np.concatenate(
        [rng.uniform(-0.2, 0.2, size=(300, 3)), np.c_[rng.normal(scale=0.01, size=(100, 2)), rng.uniform(0.13, 0.17, size=100)]]
    )
    # Brute force over every triangle for the distance (trimesh's signed_distance is off by a few
    # micrometres here), trimesh's inside test for the sign.
    _, dist, _ = trimesh.proximity.closest_point_naive(mesh, points)
    exact = np.where(mesh.contains(points), -dist, dist)
    ours = sdf.signed_distance(mesh, points, exact_within_m=0.03)
    near = np.abs(exact) <= 0.03
    assert near.sum() > 100 and (~near).sum() > 100
    np.testing.assert_allclose(ours[near], exact[near], atol=1e-9)
    np.testing.assert_array_equal(np.sign(ours[~near]), np.sign(exact[~near]))
    assert np.all(np.abs(ours[~near]) >= np.abs(exact[~near]) - 1e-12)  # an upper bound beyond


def test_grid_sdf_interpolates_the_exact_distance():
    mesh = trimesh.creation.icosphere(subdivisions=2, radius=0.2)
    grid = sdf.GridSDF.build(mesh, sdf.SDFGridConfig(max_nodes_per_axis=40))
    points = np.random.default_rng(2).uniform(-0.19, 0.19, size=(500, 3))
    assert np.abs(grid(points) - sdf.signed_distance(mesh, points)).max() < grid.spacing_m / 2


def rotated_rod_motion(object_rot):
    """Zero pose; the rod, turned 30 degrees about z, passes through the left hand point 25 cm from
    its centre along its long axis and 3 cm below the hand point."""
    root, local = rest_pose(2)
    m = HOIMotion(30.0, root_pos=root, local_rot=local)
    q = rot.from_axis_angle(np.tile([0.0, 0.0, np.radians(30.0)], (2, 1)))
    centre = m.joints[0, 22] - rot.to_matrix(q[0]) @ np.array([0.25, 0.0, 0.03])
    return m.replace(object_pos=np.tile(centre, (2, 1)), object_rot=object_rot(q)), centre, rot.to_matrix(q[0])


def test_penetration_with_a_rotated_object_uses_the_inverse_pose():
    m, centre, r = rotated_rod_motion(lambda q: q)
    points = pen.hand_surface_points(m.joints, m.global_rot)[0]
    analytic = body.box_signed_distance(points, centre[None], r[None], HALF[None])[:, 0]
    expected = np.abs(np.minimum(analytic, 0.0)).mean()
    assert expected > 0.003
    assert pen.penetration_depth(m, ROD, sdf_config=FINE) == pytest.approx(expected, abs=3e-4)
    # Applying R instead of R^T is the same as posing the rod at the inverse rotation: the hand
    # would then read as outside the rod.
    wrong, _, _ = rotated_rod_motion(rot.conjugate)
    assert pen.penetration_depth(wrong, ROD, sdf_config=FINE) == 0.0


def test_penetration_is_zero_away_from_the_object():
    m, centre, _ = rotated_rod_motion(lambda q: q)
    far = m.replace(object_pos=m.object_pos + [0.0, 0.0, -0.5])
    assert pen.penetration_depth(far, ROD, sdf_config=FINE) == 0.0


def test_grid_sdf_is_cached_on_disk(monkeypatch, tmp_path):
    monkeypatch.setenv("ZEROHOI_CACHE", str(tmp_path))
    sdf.clear_memory_caches()  # an earlier test may hold this mesh in memory (any test order)
    mesh = trimesh.creation.box(extents=(0.05, 0.06, 0.07))
    config = sdf.SDFGridConfig(max_nodes_per_axis=16)
    first = sdf.grid_sdf(mesh, config)
    assert len(list((tmp_path / "metrics").glob("sdf_*.npz"))) == 1
    sdf.clear_memory_caches()
    monkeypatch.setattr(sdf.GridSDF, "build", classmethod(lambda *a, **k: pytest.fail("cache was not used")))
    np.testing.assert_array_equal(sdf.grid_sdf(mesh, config).values, first.values)


def test_open_mesh_is_refused():
    mesh = trimesh.creation.box()
    mesh.update_faces(np.arange(len(mesh.faces)) > 0)
    with pytest.raises(ValueError, match="watertight"):
        sdf.signed_distance(mesh, np.zeros((1, 3)))


def test_cache_files_that_are_corrupt_or_lack_an_array_are_rebuilt(tmp_path):
    built = []

    def build():
        built.append(1)
        return {"a": np.arange(3.0), "b": np.float64(2.5)}

    path = tmp_path / "entry.npz"
    path.write_bytes(b"not a zip file")
    first = sdf.load_or_build_npz(path, ("a", "b"), build)
    assert len(built) == 1 and first["b"] == 2.5
    again = sdf.load_or_build_npz(path, ("a", "b"), build)  # the rebuilt file now serves
    assert len(built) == 1
    np.testing.assert_array_equal(again["a"], [0.0, 1.0, 2.0])
    sdf.load_or_build_npz(path, ("a", "c"), build)  # a foreign file without "c"
    assert len(built) == 2
    other = tmp_path / "off.npz"
    sdf.load_or_build_npz(other, ("a",), build, use_disk_cache=False)
    assert len(built) == 3 and not other.exists()


def test_penetration_in_frame_batches_equals_one_batch(monkeypatch):
    # The long-motion batching of penetration must not change a bit of its per-frame values.
    import trimesh

    from metrics import penetration
    from zerohoi_env import rotations as rot
    from zerohoi_env.motion import HOIMotion
    from zerohoi_env.skeleton import rest_pose

    rng = np.random.default_rng(3)
    root, local = rest_pose(50)
    m = HOIMotion(30.0, root_pos=root + rng.normal(scale=0.05, size=(50, 3)), local_rot=local)
    q = rot.from_axis_angle(rng.normal(scale=0.3, size=(50, 3)))
    m = m.replace(object_pos=m.joints[:, 22] + rng.normal(scale=0.03, size=(50, 3)), object_rot=q)
    rod = trimesh.creation.box(extents=[0.6, 0.1, 0.1])
    joints_only = HOIMotion(30.0, joints=m.joints, object_pos=m.object_pos, object_rot=m.object_rot)
    for motion in (m, joints_only):
        monkeypatch.setattr(penetration, "CHUNK_FRAMES", 10**9)
        whole = penetration.penetration_per_frame_m(motion, rod)
        monkeypatch.setattr(penetration, "CHUNK_FRAMES", 7)
        batched = penetration.penetration_per_frame_m(motion, rod)
        assert np.count_nonzero(whole) > 10
        np.testing.assert_array_equal(batched, whole)
