"""The numpy rasteriser against analytic projections, areas, depths and OpenCV."""

import cv2
import numpy as np
import pytest
import trimesh

from reference_builder.raster import Camera, RenderMesh, render


def _quad(z_m: float, half_m: float, color=(255, 0, 0), label: int = 1, x0: float = 0.0) -> RenderMesh:
    """A camera-facing square at depth z (camera = world frame by default)."""
    v = np.array([[-half_m + x0, -half_m, z_m], [half_m + x0, -half_m, z_m], [half_m + x0, half_m, z_m], [-half_m + x0, half_m, z_m]])
    f = np.array([[0, 1, 2], [0, 2, 3]])
    return RenderMesh(v, f, np.tile(np.array(color, np.uint8), (4, 1)), label)


def test_project_matches_pinhole_formula_and_opencv():
    cam = Camera.look_at([3.0, -1.0, 1.5], [0.0, 0.2, 1.0])
    pts = np.random.default_rng(0).normal(size=(20, 3)) * 0.3 + [0.0, 0.2, 1.0]
    uv, z = cam.project(pts)
    pc = pts @ cam.R_cw.T + cam.t_cw
    np.testing.assert_allclose(z, pc[:, 2])
    np.testing.assert_allclose(uv[:, 0], 700.0 * pc[:, 0] / pc[:, 2] + 256.0)
    rvec, _ = cv2.Rodrigues(cam.R_cw)
    uv_cv, _ = cv2.projectPoints(pts, rvec, cam.t_cw, cam.K, None)
    np.testing.assert_allclose(uv, uv_cv[:, 0], atol=1e-6)


def test_look_at_puts_target_at_principal_point_with_z_up_as_image_up():
    cam = Camera.look_at([2.0, 0.0, 1.0], [0.0, 0.0, 1.0])
    uv, z = cam.project(np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 1.5]]))
    np.testing.assert_allclose(uv[0], [256.0, 256.0], atol=1e-9)
    assert z[0] == pytest.approx(2.0)
    assert uv[1, 1] < 256.0  # higher in the world is higher in the image (smaller row)
    np.testing.assert_allclose(cam.position_world, [2.0, 0.0, 1.0], atol=1e-12)


def test_quad_covers_the_hand_computed_pixels_with_exact_depth_and_colour():
    cam = Camera(width=64, height=64, fx=50.0, fy=50.0, cx=32.0, cy=32.0)
    out = render([_quad(2.0, 0.41)], cam)
    # the square spans u in 32 +- 50*0.41/2 = [21.75, 42.25]: 21 pixel centres per side, edges inclusive
    assert out.mask(1).sum() == 21 * 21
    assert out.mask(1)[22:43, 22:43].all()
    np.testing.assert_allclose(out.depth[out.mask(1)], 2.0, rtol=1e-6)
    assert (out.depth[~out.mask(1)] == 0).all()
    # facing the light: near full intensity (flat shading uses the face centre's viewing angle)
    assert out.rgb[32, 32, 0] >= 250 and out.rgb[32, 32, 1] == 0 and out.rgb[32, 32, 2] == 0
    np.testing.assert_array_equal(out.rgb[0, 0], [255, 255, 255])


def test_nearest_surface_wins_whatever_the_mesh_order():
    cam = Camera(width=64, height=64, fx=50.0, fy=50.0, cx=32.0, cy=32.0)
    near, far = _quad(1.5, 0.2, (0, 255, 0), label=2), _quad(2.0, 0.6, (255, 0, 0), label=1)
    for meshes in ([near, far], [far, near]):
        out = render(meshes, cam)
        assert out.label[32, 32] == 2 and out.depth[32, 32] == pytest.approx(1.5)
        assert out.label[32, 20] == 1 and out.depth[32, 20] == pytest.approx(2.0)


def test_tilted_plane_depth_is_perspective_correct():
    # plane z = 2 + 0.5 x (camera frame); along the row v = cy the ray u gives x/z = (u-cx)/fx
    cam = Camera(width=64, height=64, fx=50.0, fy=50.0, cx=32.0, cy=32.0)
    v = np.array([[-1.0, -1.0, 1.5], [1.0, -1.0, 2.5], [1.0, 1.0, 2.5], [-1.0, 1.0, 1.5]])
    out = render([RenderMesh(v, np.array([[0, 1, 2], [0, 2, 3]]))], cam)
    u = np.arange(20, 45)
    a = (u - 32.0) / 50.0
    expected = 2.0 / (1.0 - 0.5 * a)
    np.testing.assert_allclose(out.depth[32, u], expected, rtol=1e-5)


def test_sphere_silhouette_area_and_nearest_depth():
    sphere = trimesh.creation.icosphere(subdivisions=4, radius=0.3)
    cam = Camera.look_at([2.0, 0.0, 1.0], [0.0, 0.0, 1.0]).scaled(256)
    out = render([RenderMesh(sphere.vertices + [0.0, 0.0, 1.0], sphere.faces, label=2)], cam)
    # the silhouette of a sphere seen from distance d is a disc of angular radius asin(r/d)
    r_px = 350.0 * np.tan(np.arcsin(0.3 / 2.0))
    assert out.mask(2).sum() == pytest.approx(np.pi * r_px**2, rel=0.02)
    assert out.depth[out.mask(2)].min() == pytest.approx(1.7, abs=2e-3)


def test_scaled_camera_sees_the_same_view():
    cam = Camera.look_at([2.0, 0.5, 1.2], [0.0, 0.0, 1.0])
    small = cam.scaled(128)
    assert (small.width, small.height) == (128, 128)
    pts = np.array([[0.1, 0.2, 1.1], [-0.2, 0.0, 0.8]])
    np.testing.assert_allclose(small.project(pts)[0], cam.project(pts)[0] / 4.0, atol=1e-9)


def test_points_behind_the_camera_are_not_drawn():
    cam = Camera(width=32, height=32, fx=30.0, fy=30.0, cx=16.0, cy=16.0)
    out = render([_quad(-2.0, 0.5)], cam)
    assert not out.label.any()
    uv, _ = cam.project(np.array([[0.0, 0.0, -1.0]]))
    assert np.isnan(uv).all()


def test_bad_input_names_the_argument():
    cam = Camera(width=32, height=32)
    with pytest.raises(ValueError, match="faces"):
        render([RenderMesh(np.zeros((3, 3)), np.array([[0, 1, 5]]))], cam)
    with pytest.raises(ValueError, match="vertices"):
        render([RenderMesh(np.zeros((3, 2)), np.array([[0, 1, 2]]))], cam)
    with pytest.raises(ValueError, match="R_cw"):
        Camera(R_cw=np.ones((3, 3)))
    with pytest.raises(ValueError, match="width"):
        Camera(width=0)


def test_back_face_culling_of_a_closed_mesh_changes_nothing_visible():
    sphere = trimesh.creation.icosphere(subdivisions=3, radius=0.3)
    cam = Camera.look_at([2.0, 0.3, 1.2], [0.0, 0.0, 1.0]).scaled(96)
    two = render([RenderMesh(sphere.vertices + [0.0, 0.0, 1.0], sphere.faces)], cam)
    one = render([RenderMesh(sphere.vertices + [0.0, 0.0, 1.0], sphere.faces, two_sided=False)], cam)
    assert two.label.sum() > 500
    np.testing.assert_array_equal(one.label, two.label)
    np.testing.assert_array_equal(one.depth, two.depth)
    # wound inward, the near half is culled and the far half shows: the centre pixel sees the
    # sphere's far point, at the centre's distance plus the radius
    inward = RenderMesh(sphere.vertices + [0.0, 0.0, 1.0], sphere.faces[:, ::-1], two_sided=False)
    centre_dist = np.linalg.norm([2.0, 0.3, 0.2])
    assert render([inward], cam).depth[48, 48] == pytest.approx(centre_dist + 0.3, abs=0.01)
    assert two.depth[48, 48] == pytest.approx(centre_dist - 0.3, abs=0.01)
    assert RenderMesh.from_trimesh(sphere).two_sided is False


def _textured_triangle(z_near: float, z_far: float, image: np.ndarray) -> RenderMesh:
    """One big triangle, tilted in depth (left edge at ``z_near``, right at ``z_far``), whose UVs
    are its world (x, y) mapped affinely: u = x + 0.5, v = 0.5 - y (image-down is world +y)."""
    v = np.array([[-0.5, -0.5, z_near], [1.5, -0.5, z_far], [-0.5, 1.5, z_near]])
    uv = np.stack([v[:, 0] + 0.5, 0.5 - v[:, 1]], axis=1)
    return RenderMesh(v, np.array([[0, 1, 2]]), label=1, texture=image, face_uv=uv[None])


def test_texture_colour_at_a_known_point_is_the_hand_computed_texel():
    from reference_builder.raster import face_shading

    # a 2 x 2 checker: top-left red, top-right green, bottom-left blue, bottom-right white
    image = np.array([[[255, 0, 0], [0, 255, 0]], [[0, 0, 255], [255, 255, 255]]], np.uint8)
    mesh = _textured_triangle(1.75, 1.75, image)
    cam = Camera(width=512, height=512, fx=700.0, fy=700.0, cx=256.0, cy=256.0)
    out = render([mesh], cam)
    shade = face_shading(mesh.vertices, mesh.faces)[0]
    # world (x, y) = (-0.25, -0.25) at depth 1.75 lands on pixel (156, 156): uv (0.25, 0.75), the
    # centre of the top-left texel; (0.25, 0.25) lands on (356, 356): uv (0.75, 0.25), bottom-right
    for (row, col), texel in (((156, 156), (255, 0, 0)), ((356, 356), (255, 255, 255)), ((156, 356), (0, 255, 0))):
        np.testing.assert_array_equal(out.rgb[row, col], np.floor(np.array(texel) * shade + 0.5).astype(np.uint8))
    assert out.depth[156, 156] == pytest.approx(1.75)


def test_texture_is_interpolated_perspective_correctly():
    from reference_builder.raster import face_shading, sample_texture

    # a smooth ramp (u in red, v in green) on a triangle whose depth doubles across the image
    u, w = np.meshgrid(np.linspace(0, 255, 64), np.linspace(255, 0, 64))
    image = np.stack([u, w, np.full_like(u, 128)], axis=-1).astype(np.uint8)
    mesh = _textured_triangle(1.5, 3.0, image)
    cam = Camera(width=128, height=128, fx=100.0, fy=100.0, cx=64.0, cy=64.0)
    out = render([mesh], cam)
    rows, cols = np.nonzero(out.label == 1)
    # each pixel's ray meets the triangle's plane at the point whose UV is known exactly
    n = np.cross(mesh.vertices[1] - mesh.vertices[0], mesh.vertices[2] - mesh.vertices[0])
    ray = np.stack([(cols - 64.0) / 100.0, (rows - 64.0) / 100.0, np.ones(len(rows))], axis=1)
    hit = ray * ((mesh.vertices[0] @ n) / (ray @ n))[:, None]
    uv = np.stack([hit[:, 0] + 0.5, 0.5 - hit[:, 1]], axis=1)
    interior = np.all((uv > 0.02) & (uv < 0.98), axis=1)
    want = sample_texture(image, uv[interior]) * face_shading(mesh.vertices, mesh.faces)[0]
    got = out.rgb[rows[interior], cols[interior]].astype(float)
    assert interior.sum() > 1000
    assert np.abs(got - want).max() <= 1.0  # screen-linear (affine) UVs would be off by tens of levels


def test_untextured_mesh_falls_back_to_vertex_colours_and_trimesh_texture_is_picked_up():
    from zerohoi_env import objects

    cam = Camera(width=64, height=64, fx=50.0, fy=50.0, cx=32.0, cy=32.0)
    plain = render([_quad(2.0, 0.5, color=(10, 200, 30))], cam)
    assert tuple(plain.rgb[32, 32]) != (255, 255, 255) and plain.rgb[32, 32, 1] > plain.rgb[32, 32, 0]
    box = trimesh.creation.box(extents=(0.4, 0.4, 0.4))
    box.visual = trimesh.visual.ColorVisuals(box, vertex_colors=np.tile([0, 0, 255, 255], (8, 1)))
    box.metadata[objects.TEXTURE_KEY] = objects.FaceTexture(np.full((4, 4, 3), (255, 0, 0), np.uint8), np.full((12, 3, 2), 0.5))
    pose = np.eye(4)
    pose[2, 3] = 2.0
    textured = render([RenderMesh.from_trimesh(box, transform=pose)], cam)
    assert textured.rgb[32, 32, 0] > 0 and textured.rgb[32, 32, 2] == 0  # the texture wins over the vertex colours
    del box.metadata[objects.TEXTURE_KEY]
    assert render([RenderMesh.from_trimesh(box, transform=pose)], cam).rgb[32, 32, 0] == 0


def test_texture_without_uvs_is_refused():
    with pytest.raises(ValueError, match="texture and face_uv"):
        render([RenderMesh(np.eye(3) + [0, 0, 2], np.array([[0, 1, 2]]), texture=np.zeros((2, 2, 3), np.uint8))], Camera())


def test_minified_texture_is_area_averaged_not_aliased():
    from reference_builder.raster import face_shading

    # one-texel black and white checks, seen at about 10 texels per pixel: mid-grey, not speckle
    image = np.where((np.add.outer(np.arange(256), np.arange(256)) % 2 == 0)[..., None], 255, 0).astype(np.uint8).repeat(3, axis=2)
    mesh = _textured_triangle(4.0, 4.0, image)
    cam = Camera(width=128, height=128, fx=100.0, fy=100.0, cx=64.0, cy=64.0)
    out = render([mesh], cam)
    grey = 127.5 * face_shading(mesh.vertices, mesh.faces)[0]
    inside = out.rgb[out.label == 1].astype(float)
    assert len(inside) > 500
    assert np.abs(inside - grey).max() <= 3.0


def test_mipmap_levels_halve_and_keep_the_mean_for_odd_sizes():
    from reference_builder.raster import mipmap

    image = np.random.default_rng(0).integers(0, 256, (5, 7, 3)).astype(np.uint8)
    levels = mipmap(image).levels
    assert [lvl.shape[:2] for lvl in levels] == [(5, 7), (3, 4), (2, 2), (1, 1)]
    np.testing.assert_allclose(levels[-1][0, 0], image.reshape(-1, 3).mean(0), atol=1.5)
    np.testing.assert_array_equal(levels[0], image)
