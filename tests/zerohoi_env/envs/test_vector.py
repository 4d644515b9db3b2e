"""Vector envs step exactly like single envs on the same seeds (gymnasium.make_vec, SyncVectorEnv),
on every env version."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import zerohoi_env.envs  # noqa: F401  (registers the ids)
from zerohoi_env.envs.registration import ENV_VERSIONS, task_env_id

STEPS = 25
KW = {"init_noise": 0.05}  # seeded noise on the initial state: the seed matters


@pytest.fixture(params=ENV_VERSIONS, ids=lambda v: f"v{v}")
def env_id(request) -> str:
    return task_env_id("BoxHold", request.param)


def actions(env_id: str, num_envs: int, steps: int = STEPS) -> np.ndarray:
    env = gym.make(env_id)
    (n,) = env.action_space.shape
    env.close()
    rng = np.random.default_rng(11)
    return rng.uniform(-0.3, 0.3, size=(steps, num_envs, n)).astype(np.float32)


def single_rollouts(env_id, seeds, acts):
    out = []
    for i, seed in enumerate(seeds):
        env = gym.make(env_id, **KW)
        obs, _ = env.reset(seed=seed)
        rows = [(obs, 0.0, False, False)]
        for a in acts[:, i]:
            obs, reward, terminated, truncated, _ = env.step(a)
            rows.append((obs, reward, terminated, truncated))
            if terminated or truncated:
                break
        env.close()
        out.append(rows)
    return out


def check_equal(env_id, envs, seeds, acts):
    assert envs.single_action_space.shape == acts.shape[2:]
    singles = single_rollouts(env_id, seeds, acts)
    obs, _ = envs.reset(seed=list(seeds))
    for i in range(len(seeds)):
        np.testing.assert_array_equal(obs[i], singles[i][0][0])
    done = np.zeros(len(seeds), dtype=bool)
    for t, a in enumerate(acts, start=1):
        obs, reward, terminated, truncated, _ = envs.step(a)
        for i in range(len(seeds)):
            if done[i]:
                continue  # autoreset: the single env stopped here
            s_obs, s_reward, s_term, s_trunc = singles[i][t]
            np.testing.assert_array_equal(obs[i], s_obs)
            assert reward[i] == s_reward and terminated[i] == s_term and truncated[i] == s_trunc
            done[i] = s_term or s_trunc
    envs.close()


def test_make_vec_sync_equals_single_envs_on_the_same_seeds(env_id):
    seeds = (3, 4)
    check_equal(env_id, gym.make_vec(env_id, num_envs=2, vectorization_mode="sync", **KW), seeds, actions(env_id, 2))


def test_sync_vector_env_equals_single_envs_and_seeds_differ(env_id):
    seeds = (5, 6)
    envs = gym.vector.SyncVectorEnv([lambda: gym.make(env_id, **KW), lambda: gym.make(env_id, **KW)])
    check_equal(env_id, envs, seeds, actions(env_id, 2))
    # the two seeds give two different initial states (init noise), so the check above is not vacuous
    a, b = single_rollouts(env_id, seeds, actions(env_id, 2, steps=0))
    assert not np.array_equal(a[0][0], b[0][0])


def test_make_vec_with_one_seed_seeds_envs_in_sequence(env_id):
    mode = "sync"
    envs = gym.make_vec(env_id, num_envs=2, vectorization_mode=mode, **KW)
    obs, _ = envs.reset(seed=7)  # gymnasium: env i gets seed 7 + i
    singles = single_rollouts(env_id, (7, 8), actions(env_id, 2, steps=0))
    np.testing.assert_array_equal(obs[0], singles[0][0][0])
    np.testing.assert_array_equal(obs[1], singles[1][0][0])
    envs.close()
