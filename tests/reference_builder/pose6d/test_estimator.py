"""The feature path's template render: a UV texture drawn at full resolution."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from reference_builder import templates
from reference_builder.pose6d.config import Pose6DConfig
from reference_builder.pose6d.estimator import _FeaturePath, _Template
from reference_builder.pose6d.features import SiftBackend
from reference_builder.pose6d.geometry import CamPose, Crop, CropObs
from reference_builder.raster import Camera, sample_texture
from tests.reference_builder import texture_helpers as th
from zerohoi_env import objects

SIZE = 160


@pytest.fixture(scope="module")
def renders(tmp_path_factory):
    """Feature-path renders of the textured cube, of the same cube with its texture replaced by a
    white one (the shading alone), and of it without its texture (its baked vertex colours)."""
    mesh = templates.load_user_template(str(th.write_textured_cube(tmp_path_factory.mktemp("cube"))), category="box")
    tex = objects.mesh_texture(mesh)
    white = mesh.copy()
    white.metadata[objects.TEXTURE_KEY] = objects.FaceTexture(np.full_like(tex.image, 255), tex.face_uv)
    plain = mesh.copy()
    del plain.metadata[objects.TEXTURE_KEY]
    cam = Camera(width=SIZE, height=SIZE, fx=220.0, fy=220.0, cx=SIZE / 2, cy=SIZE / 2)
    blank = np.zeros((SIZE, SIZE))
    co = CropObs(Crop(0.0, 0.0, SIZE, SIZE), cam, blank, blank, None, np.zeros((SIZE, SIZE, 3), np.uint8), np.full((SIZE, SIZE), np.inf))
    # the top (+z) towards the camera, tilted 35 degrees so that the -y side shows too
    pose = CamPose(Rotation.from_euler("x", 180 - 35, degrees=True).as_matrix(), np.array([0.0, 0.0, 0.9]))
    cfg = Pose6DConfig()
    out = {
        name: _FeaturePath(_Template(m, cfg), co, SiftBackend(), cfg, True)._render(pose)
        for name, m in (("tex", mesh), ("white", white), ("plain", plain))
    }
    return out, cam, pose


def _on_face(cam: Camera, pose: CamPose, rows: np.ndarray, cols: np.ndarray, normal) -> tuple[np.ndarray, np.ndarray]:
    """Where each pixel's ray meets the plane of the cube's side with outward ``normal`` (template
    frame), and whether it meets it 1 cm or more inside the side's edges."""
    ray = np.stack([(cols - cam.cx) / cam.fx, (rows - cam.cy) / cam.fy, np.ones(len(rows))], axis=1)
    n = pose.R @ np.asarray(normal, float)  # in the camera frame
    hit = ray * (((pose.t + th.HALF_M * n) @ n) / (ray @ n))[:, None]
    local = (hit - pose.t) @ pose.R  # back to the template frame
    inside = np.all(np.abs(local) < th.HALF_M - 0.01, axis=1, where=np.asarray(normal) == 0)
    return local, inside


def test_feature_render_draws_the_texture_at_full_resolution(renders):
    out, cam, pose = renders
    rows, cols = np.nonzero(out["tex"].label > 0)
    local, top = _on_face(cam, pose, rows, cols, (0, 0, 1))
    assert top.sum() > 3000
    shade = out["white"].rgb[rows[top], cols[top]].astype(float) / 255.0
    want = sample_texture(th.atlas(), th.top_uv(local[top, 0], local[top, 1])) * shade
    got = out["tex"].rgb[rows[top], cols[top]].astype(float)
    assert np.abs(got - want).max() <= 2.0  # the checker's own texels, not a per-vertex blur


def test_textured_render_differs_from_the_vertex_coloured_one_where_the_texture_has_detail(renders):
    out, cam, pose = renders
    tex, plain = out["tex"], out["plain"]
    # same silhouette and depth: only the colour source changes
    np.testing.assert_array_equal(tex.label, plain.label)
    np.testing.assert_array_equal(tex.depth, plain.depth)
    rows, cols = np.nonzero(tex.label > 0)
    diff = np.abs(tex.rgb[rows, cols].astype(int) - plain.rgb[rows, cols].astype(int)).max(axis=1)
    # on the checker, vertex colours (1 cm apart) blur the squares' edges; the texture keeps them
    _, top = _on_face(cam, pose, rows, cols, (0, 0, 1))
    assert np.mean(diff[top] > 20) > 0.1  # a quarter of the top's pixels here
    # on the flat-coloured -y side both agree
    _, side = _on_face(cam, pose, rows, cols, (0, -1, 0))
    assert side.sum() > 500
    assert diff[side].max() <= 1
