"""A UV-textured object is drawn with its texture in the MuJoCo model (and its physics is untouched)."""

import mujoco
import numpy as np
import trimesh

from zerohoi_env.objects import TEXTURE_KEY, FaceTexture
from zerohoi_env.sim.model import SimConfig, build_task_model

RED, BLUE = (220, 30, 30), (30, 30, 220)


def _box(textured: bool) -> trimesh.Trimesh:
    """A 0.3 m box 1 m in front of the humanoid (+x): its +x face's UVs in the image's top half
    (red), every other face's in the bottom half (blue), v counted up from the bottom row."""
    box = trimesh.creation.box([0.3, 0.3, 0.3])
    if textured:
        image = np.zeros((8, 8, 3), np.uint8)
        image[:4], image[4:] = RED, BLUE  # row 0 is the top
        facing = box.face_normals[:, 0] > 0.9
        face_uv = np.where(facing[:, None, None], [0.5, 0.75], [0.5, 0.25]) * np.ones((len(box.faces), 3, 2))
        box.metadata[TEXTURE_KEY] = FaceTexture(image, face_uv)
    return box


def _pixel_facing_the_box(sim) -> np.ndarray:
    data = mujoco.MjData(sim.model)
    mujoco.mj_forward(sim.model, data)
    camera = mujoco.MjvCamera()
    camera.type = mujoco.mjtCamera.mjCAMERA_FREE
    camera.lookat[:] = [1.0, 0.0, 1.0]
    camera.distance, camera.azimuth, camera.elevation = 1.0, 180.0, 0.0  # from +x, looking along -x at the +x face
    with mujoco.Renderer(sim.model, 64, 64) as renderer:
        renderer.update_scene(data, camera)
        return renderer.render()[32, 32].astype(int)


def test_the_textured_face_is_drawn_in_its_texture_colour():
    pos = np.array([1.0, 0.0, 1.0])
    plain = build_task_model([_box(False)], _box(False), pos, SimConfig())
    textured = build_task_model([_box(False)], _box(True), pos, SimConfig())
    assert "object_texture.png" in textured.assets and not plain.assets
    r, g, b = _pixel_facing_the_box(textured)
    assert r > 2 * b and r > 2 * g  # red: the top half of the image, where the +x face's UVs are
    pr, pg, pb = _pixel_facing_the_box(plain)
    assert pr > pb and abs(pr - r) + abs(pg - g) > 20  # the plain box's brown is another colour
    # The texture is appearance only: the same mass, inertia and collision geometry.
    np.testing.assert_allclose(textured.model.body_mass, plain.model.body_mass)
    np.testing.assert_allclose(textured.model.body_inertia, plain.model.body_inertia)
    assert textured.model.ngeom == plain.model.ngeom
