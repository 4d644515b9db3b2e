"""The compiled step kernel against a numpy re-implementation built on ``zerohoi_env.rewards``:
the same observation table, reward terms and tracking errors, on simulated states of random
episodes (contacts, slips and terminations included), on every env version (v0's 69 rigid-hand
hinges, v1's 111 with the fingers and the feedforward residual base)."""

import math

import gymnasium as gym
import numpy as np
import pytest

import zerohoi_env.envs  # noqa: F401  (registers the ids)
from zerohoi_env import rewards as rw
from zerohoi_env.envs import kernel
from zerohoi_env.envs.constants import KEY_BODIES, obs_layout
from zerohoi_env.envs.registration import ENV_VERSIONS, task_env_id
from zerohoi_env.envs.track import HOITrackEnv
from zerohoi_env.sim.contacts import object_forces
from zerohoi_env.sim.feedforward import feedforward_offsets
from zerohoi_env.skeleton import L_HAND, L_WRIST, NUM_BODIES, R_HAND, R_WRIST


def obs_size(env: HOITrackEnv) -> int:
    """The observation length of the env's layout."""
    return sum(size for _, size in obs_layout(env.num_actuated))


def actuated_qpos_dof(env: HOITrackEnv) -> tuple[np.ndarray, np.ndarray]:
    """qpos and dof addresses of the PD hinges the action drives: the body's, then the fingers'."""
    s = env.sim
    return np.concatenate([s.hinge_qpos, s.finger_qpos]).astype(np.int64), np.concatenate([s.hinge_dof, s.finger_dof]).astype(np.int64)


def reference_targets(env: HOITrackEnv) -> np.ndarray:
    """(T, n) PD targets of the actuated hinges: the body's angles in the bundle's drive (the arms
    that put the palms on the object; the reference's own without one), on the branch of the
    reference's, then the fingers' targets (the bundle's squeezed grip)."""
    from zerohoi_env.sim.reference import local_rot_to_hinges

    shown = env.ref.hinge
    drive = local_rot_to_hinges(env.bundle.drive_or_reference.local_rot)
    return np.concatenate([shown + (drive - shown + np.pi) % (2 * np.pi) - np.pi, env.ref.finger_target], axis=1)


def reference_angles(env: HOITrackEnv) -> np.ndarray:
    """(T, n) reference angles of the actuated hinges (the observation's targets): the body's,
    then the reference's own finger pose."""
    return np.concatenate([env.ref.hinge, env.ref.finger], axis=1)


def numpy_base(env: HOITrackEnv) -> np.ndarray:
    """(T, n) the residual base: the reference targets plus, where the env has a feedforward, its
    offsets on the body hinges; zero in absolute mode."""
    base = reference_targets(env)
    if env.action_mode == "absolute":
        return np.zeros_like(base)
    if env.feedforward is not None:
        b = env.bundle
        verts = env.reference.object_vertices(b.object_mesh.vertices)
        hand_contact = (b.hand_contact["left"], b.hand_contact["right"])
        base[:, : env.sim.hinge_qpos.size] += feedforward_offsets(env.sim, env.ref, verts, hand_contact, env.feedforward)
    return base


def numpy_observation(env: HOITrackEnv, pos, vel, angvel) -> np.ndarray:
    """The observation of the class docstring's table, block by block in numpy."""
    d, ref, t = env.data, env.ref, env._t
    last = ref.num_frames - 1
    nxt = min(t + 1, last)
    ids = np.append(env.sim.body_ids, env.sim.object_body)
    mats = d.xmat[ids[[0, NUM_BODIES]]].reshape(2, 3, 3)
    yaw = math.atan2(mats[0, 1, 0], mats[0, 0, 0])
    heading = np.array([[math.cos(yaw), -math.sin(yaw), 0.0], [math.sin(yaw), math.cos(yaw), 0.0], [0.0, 0.0, 1.0]])

    def local(v):
        return (np.atleast_2d(v) @ heading).ravel()

    forces = object_forces(env.sim, d)
    qpos_adr, dof_adr = actuated_qpos_dof(env)
    hinge = d.qpos[qpos_adr]
    ref_pos = np.concatenate([ref.body_pos[nxt], ref.object_pos[nxt][None]])
    ref_mats = np.stack([ref.body_rotmat[nxt, 0], ref.object_rotmat[nxt]])
    parts = [
        [pos[0, 2]],
        (heading.T @ mats[0])[:, :2].ravel(),
        (heading.T @ mats[1])[:, :2].ravel(),
        local(vel[0]),
        local(vel[NUM_BODIES]),
        local(angvel[0]),
        local(angvel[NUM_BODIES]),
        local(pos[KEY_BODIES] - pos[0]),
        local(pos[NUM_BODIES] - pos[0]),
        local(forces[L_WRIST] + forces[L_HAND]),
        local(forces[R_WRIST] + forces[R_HAND]),
        local(ref_pos[:NUM_BODIES] - pos[:NUM_BODIES]),
        local(ref_pos[NUM_BODIES] - pos[NUM_BODIES]),
        hinge,
        d.qvel[dof_adr],
        reference_angles(env)[nxt] - hinge,
        (mats[0].T @ ref_mats[0])[:, :2].ravel(),
        (mats[1].T @ ref_mats[1])[:, :2].ravel(),
        [t / last],
    ]
    return np.concatenate(parts).astype(np.float32)


def numpy_terms(env: HOITrackEnv, action, pos, vel, prev_vel) -> dict[str, float]:
    """The step's reward terms and errors by ``zerohoi_env.rewards``' functions."""
    d, ref, t, w = env.data, env.ref, env._t, env.weights
    ids = np.append(env.sim.body_ids, env.sim.object_body)
    quat, angvel = d.xquat[ids], d.cvel[ids, :3]
    body = slice(0, NUM_BODIES)
    r_contact, label_match = rw.contact_reward(rw.labelled_part_forces(object_forces(env.sim, d), env.labels), env.labels, w)
    return {
        "r_body": rw.body_reward(
            pos[body], ref.body_pos[t], quat[body], ref.body_quat[t], vel[body], ref.body_vel[t], angvel[body], ref.body_angvel[t], w
        ),
        "r_obj": rw.object_reward(
            pos[-1], ref.object_pos[t], quat[-1], ref.object_quat[t], vel[-1], ref.object_vel[t], angvel[-1], ref.object_angvel[t], w
        ),
        "r_reg": rw.regularisation_reward(np.clip(np.asarray(action, dtype=np.float64), -1, 1), vel[body], prev_vel[body], w),
        "r_contact": r_contact,
        "label_match": label_match,
        "mpjpe_m": float(np.linalg.norm(pos[body] - ref.body_pos[t], axis=1).mean()),
        "object_pos_err_m": float(np.linalg.norm(pos[-1] - ref.object_pos[t])),
        "object_rot_err_rad": float(rw.geodesic_angle(quat[-1], ref.object_quat[t])),
    }


@pytest.mark.parametrize("version", ENV_VERSIONS)
@pytest.mark.parametrize("task", ["BoxHold", "MicrophoneSpeak"])
@pytest.mark.parametrize("action_mode", ["residual", "absolute"])
def test_kernel_matches_numpy_on_simulated_episodes(task, action_mode, version):
    env = HOITrackEnv(task=task, action_mode=action_mode, version=version)
    n = env.action_space.shape[0]
    assert obs_size(env) == env.observation_space.shape[0]
    base = numpy_base(env)
    np.testing.assert_allclose(env._base, base, rtol=0, atol=1e-12)
    if version >= 1 and action_mode == "residual":
        assert np.abs(base[:, : env.sim.hinge_qpos.size] - env.ref.hinge).max() > 1e-3, "v1's residual base has the feedforward offsets"
    scale_rad = env.track_config.residual_scale_rad if action_mode == "residual" else env.track_config.absolute_scale_rad
    ids = np.append(env.sim.body_ids, env.sim.object_body)
    rng = np.random.default_rng(3)
    scale = 0.3 if action_mode == "residual" else 0.05
    obs, _ = env.reset(seed=0)
    pos = env.data.xpos[ids].copy()
    vel = np.concatenate([env.ref.body_vel[0], env.ref.object_vel[0][None]])
    np.testing.assert_allclose(obs, numpy_observation(env, pos, vel, env.data.cvel[ids, :3]), rtol=0, atol=2e-6)
    seen_end = 0
    for _ in range(120):
        action = (scale * rng.standard_normal(n)).astype(np.float32)
        t = env._t + 1
        obs, reward, terminated, truncated, info = env.step(action)
        if not info["sim_unstable"]:  # the PD targets this step set (an unstable step leaves the state reset)
            np.testing.assert_allclose(env.data.ctrl, base[t] + scale_rad * np.clip(action.astype(np.float64), -1, 1), rtol=0, atol=1e-12)
        new_pos = env.data.xpos[ids].copy()
        new_vel = (new_pos - pos) * env.ref.fps
        expected = numpy_terms(env, action, new_pos, new_vel, vel)
        for key, value in expected.items():
            assert info[key] == pytest.approx(value, rel=1e-9, abs=1e-12), key
        assert reward == pytest.approx(rw.combine(info["r_body"], info["r_obj"], info["r_reg"], info["r_contact"]), rel=1e-12)
        np.testing.assert_allclose(obs, numpy_observation(env, new_pos, new_vel, env.data.cvel[ids, :3]), rtol=0, atol=2e-6)
        pos, vel = new_pos, new_vel
        if terminated or truncated:
            seen_end += 1
            obs, _ = env.reset()
            pos = env.data.xpos[ids].copy()
            vel = np.concatenate([env.ref.body_vel[0], env.ref.object_vel[0][None]])
    assert seen_end >= 1, "the episodes should include an ending (a reset state) to cover it"


@pytest.mark.parametrize("n", [69, 111])
def test_set_targets_clips_and_returns_the_clipped_norm(n):
    rng = np.random.default_rng(0)
    action = rng.uniform(-3, 3, n).astype(np.float32)
    base = rng.standard_normal(n)
    ctrl = np.empty(n)
    norm = kernel.set_targets(ctrl, action, base, 0.5)
    clipped = np.clip(action.astype(np.float64), -1, 1)
    np.testing.assert_allclose(ctrl, base + 0.5 * clipped, rtol=0, atol=1e-15)
    assert norm == pytest.approx(np.linalg.norm(clipped), rel=1e-12)


@pytest.mark.parametrize("version", ENV_VERSIONS)
def test_non_finite_acceleration_is_reported_unstable_and_changes_nothing(version):
    env = HOITrackEnv(task="BoxHold", version=version)
    env.reset(seed=0)
    d = env.data
    prev = env._prev_pos.copy()
    qacc = d.qacc.copy()
    qacc[3] = np.nan
    obs = np.zeros(obs_size(env), np.float32)
    status, *terms = kernel.post_step(
        obs,
        env._consts,
        env._ref,
        1,
        0.0,
        env._prev_pos,
        env._prev_vel,
        d.xpos,
        d.xquat,
        d.xmat,
        d.cvel,
        d.qpos,
        d.qvel,
        qacc,
        d.sensordata,
        env._qpos_log,
        env._force_log,
        1,
    )
    assert status == kernel.UNSTABLE
    assert not obs.any() and np.array_equal(env._prev_pos, prev) and not env._qpos_log[1].any()


@pytest.mark.parametrize("version", ENV_VERSIONS)
@pytest.mark.parametrize(
    "bad", [lambda n: np.zeros(n - 1), lambda n: np.zeros((n, 1)), lambda n: [0.0] * (n + 1)], ids=["short", "2d", "long"]
)
def test_a_wrongly_shaped_action_is_a_value_error(bad, version):
    env = gym.make(task_env_id("BoxHold", version)).unwrapped
    n = env.action_space.shape[0]
    env.reset(seed=0)
    with pytest.raises(ValueError, match=rf"action: expected shape \({n},\)"):
        env.step(bad(n))


@pytest.mark.parametrize("version", ENV_VERSIONS)
def test_integer_and_list_actions_are_taken_as_floats(version):
    env = HOITrackEnv(task="BoxHold", version=version)
    n = env.action_space.shape[0]
    env.reset(seed=0)
    a = env.step(np.zeros(n, dtype=np.int64))
    env.reset(seed=0)
    b = env.step([0.0] * n)
    np.testing.assert_array_equal(a[0], b[0])
    assert a[1] == b[1]


def test_the_kernel_works_where_numba_finds_no_writable_cache_folder():
    # IPython's locator is the only one allowed and refuses outside IPython: numba then finds no
    # cache folder, as in a read-only install with an unwritable home.
    import os
    import subprocess
    import sys

    code = (
        "import numpy as np; from zerohoi_env.envs import kernel; ctrl = np.empty(2); "
        "print(kernel.set_targets(ctrl, np.array([3.0, -0.5]), np.zeros(2), 2.0), ctrl.tolist(), type(kernel.set_targets._cache).__name__)"
    )
    env = dict(os.environ, NUMBA_CACHE_LOCATOR_CLASSES="IPythonCacheLocator")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True).stdout.split()
    assert float(out[0]) == pytest.approx(math.hypot(1.0, 0.5))
    assert " ".join(out[1:3]) == "[2.0, -1.0]"
    assert out[3] == "NullCache"


@pytest.mark.parametrize("version", ENV_VERSIONS)
def test_a_nan_action_is_a_value_error_and_the_next_good_action_steps_normally(version):
    env = HOITrackEnv(task="BoxHold", version=version)
    n = env.action_space.shape[0]
    env.reset(seed=0)
    bad = np.zeros(n, np.float32)
    bad[[4, 60, n - 1]] = np.nan
    with pytest.raises(ValueError, match=rf"action: NaN at indices \[4, 60, {n - 1}\]"):
        env.step(bad)
    obs, _, terminated, _, info = env.step(np.zeros(n, np.float32))
    reference = HOITrackEnv(task="BoxHold", version=version)
    reference.reset(seed=0)
    np.testing.assert_array_equal(obs, reference.step(np.zeros(n, np.float32))[0])
    assert info["frame"] == 1 and not terminated
