"""Offscreen rendering of HOITrackEnv on every env version (tests/conftest.py sets MUJOCO_GL=egl
before MuJoCo loads)."""

import importlib.util

import gymnasium as gym
import numpy as np
import pytest

import zerohoi_env.envs  # noqa: F401  (registers the ids)
from zerohoi_env.envs.registration import ENV_VERSIONS, task_env_id
from zerohoi_env.envs.track import HOITrackEnv

versions = pytest.mark.parametrize("version", ENV_VERSIONS, ids=lambda v: f"v{v}")


def zeros(env) -> np.ndarray:
    """The zero action of ``env``'s action space (69 or 111 values)."""
    return np.zeros(env.action_space.shape, np.float32)


@versions
def test_rgb_array_shows_the_humanoid_and_the_green_reference_ghost(version):
    env = HOITrackEnv(task="BoxHold", render_mode="rgb_array", width=160, height=120, version=version)
    assert env.metadata["render_fps"] == 30.0
    env.reset(seed=0)
    for _ in range(15):
        env.step(zeros(env))
    img = env.render()
    env.close()
    assert img.shape == (120, 160, 3) and img.dtype == np.uint8
    r, g, b = (img[..., i].astype(int) for i in range(3))
    ghost = (g > r + 25) & (g > b + 25)
    assert ghost.sum() > 20  # the translucent reference overlays the body


@versions
def test_depth_array_is_metres_to_the_scene(version):
    env = HOITrackEnv(task="BoxHold", render_mode="depth_array", width=160, height=120, version=version)
    env.reset(seed=0)
    depth = env.render()
    env.close()
    assert depth.shape == (120, 160) and depth.dtype == np.float32
    # The tracking camera sits 3.5 m from the pelvis, which is in the image centre.
    assert 2.5 < float(depth[60, 80]) < 4.0


@versions
def test_render_without_mode_warns_and_returns_none(version):
    env = HOITrackEnv(task="BoxHold", version=version)
    env.reset(seed=0)
    with pytest.warns(UserWarning, match="render_mode"):
        assert env.render() is None


@pytest.mark.skipif(importlib.util.find_spec("moviepy") is None, reason="Gymnasium's RecordVideo needs moviepy, which is not installed")
@versions
def test_record_video_writes_a_file(tmp_path, version):
    folder = tmp_path / "videos"
    env = gym.wrappers.RecordVideo(gym.make(task_env_id("BoxHold", version), render_mode="rgb_array", width=96, height=64), str(folder))
    env.reset(seed=0)
    for _ in range(5):
        env.step(zeros(env))
    env.close()
    videos = list(folder.glob("*.mp4"))
    assert videos and videos[0].stat().st_size > 0


@versions
def test_the_ghost_is_drawn_at_the_reference_pose(version):
    """The ghost's pixels (where the image differs from the same view rendered without it) lie on
    the silhouette of the humanoid and object rendered, as segmentation, at the reference pose of
    this frame, and their centroid is that silhouette's. Both views are rendered without shadows,
    so that the ghost's own shadow (which the simulated box hides or not, depending on how well the
    version holds it) does not count as ghost pixels."""
    import mujoco

    env = HOITrackEnv(task="BoxHold", render_mode="rgb_array", width=160, height=120, version=version)
    env.reset(seed=0)
    for _ in range(15):
        env.step(zeros(env))
    model = env.model
    # Move the simulated humanoid and object 0.6 m sideways: the ghost stays at the reference. (The
    # object too: v1's zero action holds the box within centimetres of its reference, where the
    # simulated box would hide the ghost's.)
    env.data.qpos[env.sim.root_qpos[1]] += 0.6
    env.data.qpos[env.sim.object_qpos[1]] += 0.6
    mujoco.mj_forward(model, env.data)
    env.render()  # makes the env's renderer
    env._renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
    with_ghost = env.render().astype(int)
    camera = env._camera
    plain = mujoco.Renderer(model, 120, 160)
    plain.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
    plain.update_scene(env.data, camera)
    without = plain.render().astype(int)
    fixed = mujoco.MjvCamera()  # the tracking camera's view of this frame, held still
    fixed.type = mujoco.mjtCamera.mjCAMERA_FREE
    fixed.lookat[:], fixed.distance, fixed.azimuth, fixed.elevation = camera.lookat, camera.distance, camera.azimuth, camera.elevation
    ghost = np.abs(with_ghost - without).sum(axis=-1) > 30
    ref = mujoco.MjData(model)
    ref.qpos[:] = env.ref.qpos[env._t]
    mujoco.mj_kinematics(model, ref)

    def silhouette(data):
        plain.update_scene(data, fixed)
        seg = plain.render()
        body_of_geom = model.geom_bodyid[np.clip(seg[..., 0], 0, None)]
        return (seg[..., 1] == mujoco.mjtObj.mjOBJ_GEOM) & (body_of_geom > 0)  # every body but the world (floor)

    plain.enable_segmentation_rendering()
    reference, simulated = silhouette(ref), silhouette(env.data)
    plain.close()
    env.close()
    assert ghost.sum() > 100 and reference.sum() > 100
    assert (ghost & reference).sum() / ghost.sum() > 0.8  # the ghost lies on the reference pose (the rest: its reflection in the floor)
    assert (ghost & reference).sum() / reference.sum() > 0.3  # and covers much of it (not where it blends into the body)
    centroid = np.argwhere(ghost).mean(axis=0)
    assert np.linalg.norm(centroid - np.argwhere(reference).mean(axis=0)) < 5.0  # pixels (of 160 x 120)
    # The 0.6 m shift moves the simulated silhouette's centroid 14-20 pixels at this view (v2: 14.1).
    assert np.linalg.norm(centroid - np.argwhere(simulated).mean(axis=0)) > 10.0
