"""HOITrackEnv: Gymnasium/SB3 conformance, PD playback, termination, contact rules, determinism,
rollouts and the golden rollout. The generic rules run on every env version (v0: rigid hands, 69
actions, 344 observations; v1: articulated hands and the feedforward residual base, 111 and 470);
the golden rollout is v0's."""

import functools
import math
import os
from pathlib import Path

import gymnasium as gym
import mujoco
import numpy as np
import pytest
import trimesh

import zerohoi_env.envs  # noqa: F401  (registers the ids)
from zerohoi_env import rotations as rot
from zerohoi_env.envs.constants import TERMINATIONS, obs_layout, obs_slices
from zerohoi_env.envs.registration import ENV_VERSIONS, TRACK_ID, VERSION, task_env_id, track_id
from zerohoi_env.envs.track import HOITrackEnv, TrackConfig
from zerohoi_env.motion import HOIMotion
from zerohoi_env.skeleton import BODY_INDEX, NUM_BODIES, forward_kinematics, rest_pose
from zerohoi_env.tasks import TaskBundle, TaskFormatError, list_tasks, make_bundle

GOLDEN = Path(__file__).parent / "golden" / "boxhold_30_steps.npz"
SIZES = {0: (69, 344), 1: (111, 470), 2: (111, 470), 3: (111, 470), 4: (111, 470), 5: (111, 470)}
"""(action, observation) sizes of each env version."""
INFO_FLOATS = ("r_body", "r_obj", "r_reg", "r_contact", "mpjpe_m", "object_pos_err_m", "object_rot_err_rad", "label_match")


def _bundle(name, root_pos, local_rot, object_pos, object_extents, contact, separate, frames=30):
    """A procedural bundle holding one pose for ``frames`` frames with a static box."""
    motion = HOIMotion(
        fps=30.0,
        root_pos=np.tile(root_pos, (frames, 1)),
        local_rot=np.tile(local_rot, (frames, 1, 1)),
        object_pos=np.tile(object_pos, (frames, 1)),
        object_rot=rot.identity((frames,)),
    )
    box = trimesh.creation.box(extents=object_extents)
    return make_bundle(name, "test", motion, box, "box", contact, separate, {"left": True, "right": False})


def _hand_on_box_bundle(contact, separate):
    """Standing, left arm hanging 20 degrees out with its fingertips 4 mm inside the top of a
    heavy box that stands on the floor: the hand presses on the object, the feet on the floor."""
    root, local = rest_pose(1)
    local = local[0].copy()
    local[BODY_INDEX["L_Shoulder"]] = rot.from_axis_angle(np.array([-math.radians(70.0), 0.0, 0.0]))
    joints, global_rot = forward_kinematics(root[0], local)
    from zerohoi_env.body import hand_boxes

    centers, rotations, half, side = hand_boxes(joints, global_rot)
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    pts = np.concatenate([centers[0, k][:, None] + (rotations[0, k] * half[k]) @ corners.T for k in (0, 1)], axis=1).T
    tip = pts[np.argmin(pts[:, 2])]
    height = tip[2] + 0.004
    return _bundle("HandOnBox", root[0], local, [tip[0], tip[1], height / 2], (0.2, 0.2, height), contact, separate)


def _lying_bundle():
    """The reference itself lies face down on the floor (pelvis joint 0.08 m up, its capsule
    touching the floor); a box far away."""
    local = rot.identity((NUM_BODIES,))
    local[0] = rot.from_axis_angle(np.array([0.0, math.pi / 2, 0.0]))
    return _bundle("Lying", np.array([0.0, 0.0, 0.08]), local, [2.0, 0.0, 0.1], (0.2, 0.2, 0.2), [], ["Pelvis"])


def zeros(env) -> np.ndarray:
    """The zero action of ``env``'s action space."""
    return np.zeros(env.action_space.shape, np.float32)


def slices(env) -> dict[str, slice]:
    """The observation slices of ``env``'s body (69 or 111 actuated hinges)."""
    return obs_slices(obs_layout(env.unwrapped.num_actuated))


@pytest.fixture(scope="module", params=ENV_VERSIONS, ids=lambda v: f"v{v}")
def box_env(request):
    env = gym.make(task_env_id("BoxHold", request.param))
    yield env
    env.close()


def test_ids_are_registered_for_every_task_and_version():
    registry = gym.envs.registration.registry
    assert ENV_VERSIONS == (0, 1, 2, 3, 4, 5) and VERSION == 5 and TRACK_ID == track_id(VERSION) == "ZeroHOI/Track-v5"
    for version in ENV_VERSIONS:
        assert registry[track_id(version)].kwargs["version"] == version
        for name, path in list_tasks().items():
            spec = registry[task_env_id(name, version)]
            assert spec.kwargs["task"] == str(path) and spec.kwargs["version"] == version
            assert spec.max_episode_steps == TaskBundle.load(path).reference.num_frames - 1
    assert task_env_id("BoxHold") == "ZeroHOI/BoxHold-v5" and task_env_id("BoxHold", 0) == "ZeroHOI/BoxHold-v0"


@pytest.mark.parametrize("version", ENV_VERSIONS)
def test_each_versions_ids_make_its_action_and_observation_sizes(version):
    n_action, n_obs = SIZES[version]
    for env in (gym.make(f"ZeroHOI/BoxHold-v{version}"), gym.make(f"ZeroHOI/Track-v{version}", task="BoxHold")):
        u = env.unwrapped
        assert u.version == version and u.sim_config.fingers == (version >= 1) and (u.feedforward is not None) == (version >= 1)
        assert env.action_space.shape == (n_action,) and env.observation_space.shape == (n_obs,)
        assert u.num_actuated == n_action and u.obs_layout == obs_layout(n_action) and sum(n for _, n in u.obs_layout) == n_obs
        obs, _ = env.reset(seed=0)
        assert obs.shape == (n_obs,)
        env.close()
    assert HOITrackEnv("BoxHold").version == VERSION  # the class default is the latest version


def test_an_unknown_version_is_a_value_error_naming_the_known_ones():
    from zerohoi_env.envs import make_env

    with pytest.raises(ValueError, match=r"version: expected one of \(0, 1, 2, 3, 4, 5\), got 6"):
        HOITrackEnv("BoxHold", version=6)
    with pytest.raises(ValueError, match=r"version: expected one of \(0, 1, 2, 3, 4, 5\), got 6"):
        make_env("BoxHold", version=6)


def _final_object_error(version: int) -> float:
    env = HOITrackEnv("BoxHold", version=version)
    env.reset(seed=0)
    while True:
        *_, terminated, truncated, info = env.step(zeros(env))
        assert not terminated, info["termination"]
        if truncated:
            return info["object_pos_err_m"]


def test_each_versions_zero_action_holds_the_box_closer_to_its_reference():
    # Measured when v2 was made: 10.8 cm (v0), 4.8 cm (v1) and 3.0 cm (v2) at the last step.
    v0, v1, v2 = (_final_object_error(v) for v in (0, 1, 2))
    assert v2 < v1 < v0 and v2 < 0.05, (v0, v1, v2)


def test_v2s_zero_action_stands_under_the_heavy_ball_that_v1s_drops():
    """YogaBallHold (an 8.7 kg ball held in front): v1's residual base leaves the legs without the
    ground reaction and the body topples forward (body deviation at step 38); v2's stands."""
    ends = {}
    for version in (1, 2):
        env = HOITrackEnv("YogaBallHold", version=version)
        env.reset(seed=0)
        while True:
            *_, terminated, truncated, info = env.step(zeros(env))
            if terminated or truncated:
                ends[version] = (info["termination"], info["object_pos_err_m"])
                break
    assert ends[1][0] == "body_deviation"
    assert ends[2][0] == "" and ends[2][1] < 0.10, ends


def _zero_action_episode(task: str, version: int) -> tuple[dict, float]:
    env = HOITrackEnv(task, version=version)
    env.reset(seed=0)
    errors = []
    while True:
        *_, terminated, truncated, info = env.step(zeros(env))
        errors.append(info["mpjpe_m"])
        if terminated or truncated:
            return info, float(np.mean(errors))


def test_v4s_zero_action_keeps_the_guitar_that_v3s_drops():
    """GuitarPlay: the guitar's weight (1.7 kg) turns its neck in the hands at the hand table's
    finger gains (v3: dropped, ending more than 10 cm off its reference); v4 stiffens both hands'
    fingers 3.06x for its 0.46 N m per hand, and the zero action keeps it (1.5 cm at the end)."""
    end = {v: _zero_action_episode("GuitarPlay", v)[0]["object_pos_err_m"] for v in (3, 4)}
    assert end[3] > 0.10 and end[4] < 0.03, end


def test_v3s_zero_action_glides_the_mop_and_sits_where_v2s_drags_and_slides_back():
    """MopFloor: v2's mop head, dragged at friction 1.0, ends 6.5 cm off its reference; v3's,
    gliding at 0.2, 3.2 cm. ChairSit: v2's seated legs are given the torques that hold a standing
    body up and push it back across the seat; v3's seat carries its share, and the body tracks
    closer (the metrics' MPJPE 49.1 -> 43.2 mm)."""
    mop = {v: _zero_action_episode("MopFloor", v)[0]["object_pos_err_m"] for v in (2, 3)}
    assert mop[2] > 0.05 and mop[3] < 0.04, mop
    chair = {v: _zero_action_episode("ChairSit", v)[1] for v in (2, 3)}
    assert chair[3] < chair[2] - 0.003, chair


def test_importing_the_package_registers_the_ids_without_loading_the_simulator():
    import subprocess
    import sys

    code = (
        "import sys, gymnasium as gym, zerohoi_env, zerohoi_env.skeleton, zerohoi_env.motion, zerohoi_env.body, zerohoi_env.tasks\n"
        "gym.register_envs(zerohoi_env)\n"
        "assert all(f'ZeroHOI/{n}-v{v}' in gym.registry for n in ('BoxHold', 'Track') for v in (0, 1, 2, 3, 4, 5))\n"
        "assert 'mujoco' not in sys.modules and 'zerohoi_env.envs.track' not in sys.modules, 'registration loaded the env'\n"
        "assert 'trimesh' not in sys.modules or 'zerohoi_env.tasks' in sys.modules\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_make_env_takes_a_loaded_bundle_as_it_is():
    from zerohoi_env.envs import make_env

    bundle = TaskBundle.load("BoxHold")
    for version, env in ((VERSION, make_env(bundle)), (0, make_env(bundle, version=0))):
        try:
            assert env.unwrapped.bundle is bundle and env.unwrapped.version == version
            assert env.spec.id == track_id(version)
        finally:
            env.close()


# The latest version on every built-in task, v0 (whose physics the v1 runs cover apart from the hands) on two.
CHECK_ENV_CASES = [(name, VERSION) for name in sorted(list_tasks())] + [("BoxHold", 0), ("MicrophoneSpeak", 0), ("BoxHold", 1)]


@pytest.mark.parametrize(("name", "version"), CHECK_ENV_CASES)
def test_check_env_on_every_builtin_task(name, version):
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = gym.make(task_env_id(name, version))
    with pytest.warns(UserWarning):  # only the unbounded-observation-space notices
        check_env(env.unwrapped, skip_render_check=True)
    sb3_check_env(env.unwrapped, warn=False)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (SIZES[version][1],) and obs.dtype == np.float32
    assert env.action_space.shape == (SIZES[version][0],)
    for _ in range(3):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        assert np.isfinite(obs).all() and np.isfinite(reward)
    env.close()


@pytest.mark.parametrize("version", ENV_VERSIONS)
def test_track_id_takes_a_task_name_or_path_and_the_documented_options(version):
    path = list_tasks()["BoxHold"]
    env = gym.make(track_id(version), task=str(path), action_mode="absolute", init_noise=0.01, random_start=True, reward_mode="sum")
    obs, info = env.reset(seed=1)
    assert 0 <= info["frame"] < env.unwrapped.reference.num_frames - 1
    assert obs[slices(env)["progress"]][0] == pytest.approx(info["frame"] / (env.unwrapped.reference.num_frames - 1))
    assert env.unwrapped.bundle.name == "BoxHold"
    with pytest.raises(ValueError, match="action_mode"):
        HOITrackEnv(task="BoxHold", action_mode="delta")
    with pytest.raises(ValueError, match="reward_mode"):
        HOITrackEnv(task="BoxHold", reward_mode="max")
    with pytest.raises(TaskFormatError, match="NoSuchTask"):
        HOITrackEnv(task="NoSuchTask")


def test_pd_playback_of_the_standing_hold_stays_standing(box_env):
    obs, _ = box_env.reset(seed=0)
    ref = box_env.unwrapped.reference
    steps = 0
    while True:
        obs, reward, terminated, truncated, info = box_env.step(zeros(box_env))
        steps += 1
        assert not terminated, info["termination"]
        assert abs(obs[slices(box_env)["root_height"]][0] - ref.root_pos[info["frame"], 2]) < 0.05
        assert info["mpjpe_m"] < 0.1
        assert set(INFO_FLOATS) <= set(info) and all(isinstance(info[k], float) for k in INFO_FLOATS)
        assert info["sim_unstable"] is False and info["termination"] == ""
        if truncated:
            break
    assert steps == ref.num_frames - 1


@pytest.mark.parametrize("version", ENV_VERSIONS)
def test_observation_targets_are_zero_when_the_state_is_the_reference(version):
    env = HOITrackEnv(task="BoxHold", version=version)
    obs, _ = env.reset(seed=0)
    sl = obs_slices(env.obs_layout)
    assert sl == slices(env) and sl["target_joint_angles"].stop - sl["target_joint_angles"].start == env.num_actuated
    # BoxHold stands still, so the next frame's reference equals the initial state.
    for key in ("target_body_pos", "target_joint_angles", "target_object_pos"):
        np.testing.assert_allclose(obs[sl[key]], 0.0, atol=1e-5)
    np.testing.assert_allclose(obs[sl["target_root_rot6d"]], [1, 0, 0, 1, 0, 0], atol=1e-6)
    assert obs[sl["root_height"]][0] == pytest.approx(env.reference.root_pos[0, 2], abs=1e-6)


@pytest.mark.parametrize("version", ENV_VERSIONS)
def test_hand_on_object_counts_and_foot_on_floor_does_not(version):
    feet = ["L_Ankle", "R_Ankle", "L_Toe", "R_Toe"]
    env = HOITrackEnv(task=_hand_on_box_bundle(contact=["L_Wrist"], separate=feet), version=version)
    env.reset(seed=0)
    for _ in range(20):
        _, _, terminated, _, info = env.step(zeros(env))
        assert not terminated
    forces = env.rollout_motion().contact_forces[-1]
    hand = forces[BODY_INDEX["L_Wrist"]] + forces[BODY_INDEX["L_Hand"]]
    assert hand[2] > 1.0  # the box holds the pressing hand up
    assert np.abs(forces[[BODY_INDEX[f] for f in feet]]).max() == 0.0
    assert info["r_contact"] == 1.0 and info["label_match"] == 1.0
    # The same scene labelled "the left ankle touches the object": the floor contact is not it.
    env2 = HOITrackEnv(task=_hand_on_box_bundle(contact=["L_Ankle"], separate=[]), version=version)
    env2.reset(seed=0)
    for _ in range(20):
        _, _, _, _, info2 = env2.step(zeros(env2))
    assert info2["r_contact"] == pytest.approx(math.exp(-3.0)) and info2["label_match"] == 0.0


def _teleported_step(env, root_shift=(0.0, 0.0, 0.0), object_shift=(0.0, 0.0, 0.0)):
    env.reset(seed=0)
    d = env.unwrapped.data
    d.qpos[env.unwrapped.sim.root_qpos[:3]] += root_shift
    d.qpos[env.unwrapped.sim.object_qpos[:3]] += object_shift
    mujoco.mj_forward(env.unwrapped.model, d)
    result = env.step(zeros(env))
    assert result[-1]["termination"] in ("", *TERMINATIONS.values())
    return result


@pytest.mark.parametrize("version", ENV_VERSIONS)
def test_termination_at_half_a_metre_of_body_deviation(version):
    env = HOITrackEnv(task="BoxHold", version=version)
    *_, terminated, _, info = _teleported_step(env, root_shift=(0.0, 0.45, 0.0), object_shift=(0.0, 0.45, 0.0))
    assert not terminated and 0.4 < info["mpjpe_m"] < 0.5
    *_, terminated, _, info = _teleported_step(env, root_shift=(0.0, 0.55, 0.0), object_shift=(0.0, 0.55, 0.0))
    assert terminated and info["termination"] == "body_deviation"


@pytest.mark.parametrize("version", ENV_VERSIONS)
def test_termination_when_the_object_leaves_its_reference(version):
    env = HOITrackEnv(task="BoxHold", version=version)
    *_, terminated, _, info = _teleported_step(env, object_shift=(0.6, 0.0, 0.0))
    assert terminated and info["termination"] == "object_deviation" and info["object_pos_err_m"] > 0.5


@pytest.mark.parametrize("version", ENV_VERSIONS)
def test_fall_rule_low_body_touching_the_floor(version):
    env = HOITrackEnv(task=_lying_bundle(), version=version)
    env.reset(seed=0)
    *_, terminated, _, info = env.step(zeros(env))
    assert terminated and info["termination"] == "fall"
    assert info["mpjpe_m"] < 0.1  # it is the fall rule, not the deviation rule, that fired


@pytest.mark.parametrize("version", ENV_VERSIONS)
def test_unstable_simulation_ends_the_episode_without_raising(version):
    env = HOITrackEnv(task="BoxHold", version=version)
    env.reset(seed=0)
    env.data.qvel[6] = np.nan
    obs, reward, terminated, truncated, info = env.step(zeros(env))
    assert terminated and info["sim_unstable"] is True and info["termination"] == "unstable"
    assert np.isfinite(obs).all() and reward == 0.0


def _run(env, actions, seed):
    """Observations (n+1, obs size), rewards (n,) and the float info terms (n, 8) of an episode."""
    obs, _ = env.reset(seed=seed)
    out, rewards, terms = [obs], [], []
    for a in actions:
        obs, r, terminated, truncated, info = env.step(a)
        out.append(obs)
        rewards.append(r)
        terms.append([info[k] for k in INFO_FLOATS])
        if terminated or truncated:
            break
    return np.array(out), np.array(rewards), np.array(terms)


@pytest.mark.parametrize("version", ENV_VERSIONS)
def test_same_seed_and_actions_are_bit_identical_and_the_seed_matters(version):
    n = SIZES[version][0]
    actions = (0.05 * np.random.default_rng(5).uniform(-1, 1, (12, n))).astype(np.float32)
    a = _run(HOITrackEnv(task="BoxHold", init_noise=0.02, version=version), actions, seed=7)
    b = _run(HOITrackEnv(task="BoxHold", init_noise=0.02, version=version), actions, seed=7)
    c = _run(HOITrackEnv(task="BoxHold", init_noise=0.02, version=version), actions, seed=8)
    assert len(a[1]) == 12
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)
    assert not np.array_equal(a[0][0], c[0][0])


def _golden_actions(version: int):
    """A fixed 30-step sequence: small sinusoids on the leg hinges, zero on the rest (fingers too)."""
    k = np.arange(30)[:, None]
    j = np.arange(69)[None, :]
    legs = np.zeros(69)
    for b in ("L_Hip", "R_Hip", "L_Knee", "R_Knee", "L_Ankle", "R_Ankle", "L_Toe", "R_Toe"):
        i = BODY_INDEX[b] - 1
        legs[3 * i : 3 * i + 3] = 1.0
    body = 0.03 * np.sin(0.2 * k + 0.7 * j) * legs
    return np.pad(body, ((0, 0), (0, SIZES[version][0] - 69))).astype(np.float32)


@pytest.mark.parametrize("version", ENV_VERSIONS)
def test_golden_rollout_of_boxhold(version):
    # Without the object rule, so that the 30 steps run whatever the box does.
    golden_file = GOLDEN if version == 0 else GOLDEN.with_name(f"boxhold_30_steps_v{version}.npz")
    env = gym.make(f"ZeroHOI/BoxHold-v{version}", track_config=TrackConfig(object_termination_distance_m=math.inf))
    obs, rewards, terms = _run(env, _golden_actions(version), seed=0)
    qpos = env.unwrapped.data.qpos.copy()
    bundle_hash = env.unwrapped.bundle.content_hash()
    if os.environ.get("ZEROHOI_UPDATE_GOLDEN") == "1":
        golden_file.parent.mkdir(exist_ok=True)
        np.savez(golden_file, obs=obs, rewards=rewards, terms=terms, qpos=qpos, bundle_hash=bundle_hash, mujoco=mujoco.__version__)
    golden = np.load(golden_file)
    assert str(golden["bundle_hash"]) == bundle_hash, "BoxHold changed: regenerate with ZEROHOI_UPDATE_GOLDEN=1 after review"
    assert len(rewards) == 30
    made_with = f"golden made with mujoco {golden['mujoco']}, running {mujoco.__version__}"
    np.testing.assert_allclose(obs, golden["obs"], atol=1e-6, err_msg=made_with)
    # The product reward can be tiny (a box that slipped), so compare it and its terms relatively.
    np.testing.assert_allclose(rewards, golden["rewards"], rtol=1e-6, atol=1e-12, err_msg=made_with)
    np.testing.assert_allclose(terms, golden["terms"], rtol=1e-6, atol=1e-9, err_msg=made_with)
    np.testing.assert_allclose(qpos, golden["qpos"], atol=1e-6, err_msg=made_with)


def test_rollout_motion_is_the_simulated_episode(box_env):
    box_env.reset(seed=3)
    for _ in range(10):
        box_env.step(zeros(box_env))
    env = box_env.unwrapped
    motion = env.rollout_motion()
    assert motion.num_frames == 11 and motion.fps == 30.0
    assert motion.contact_forces.shape == (11, NUM_BODIES, 3)
    assert motion.meta["task"] == "BoxHold" and motion.meta["seed"] == 3 and motion.meta["init_noise"] == 0.0
    d = mujoco.MjData(env.model)
    d.qpos[:] = env.data.qpos
    mujoco.mj_kinematics(env.model, d)
    np.testing.assert_allclose(motion.joints[-1], d.xpos[env.sim.body_ids], atol=1e-9)
    np.testing.assert_allclose(motion.object_pos[-1], d.xpos[env.sim.object_body], atol=1e-9)
    assert np.linalg.norm(motion.contact_forces, axis=-1).max() > 1.0  # the arms touch the box
    HOIMotion(**{k: getattr(motion, k) for k in ("fps", "root_pos", "local_rot", "object_pos", "object_rot")})
    if env.sim_config.fingers:
        assert motion.hand_rot.shape[0] == 11
    else:
        assert motion.hand_rot is None


@pytest.mark.parametrize(("mode", "version"), [("sync", 0), ("sync", 1), ("async", 1)])
def test_make_vec_runs_100_steps(mode, version):
    envs = gym.make_vec(task_env_id("BoxHold", version), num_envs=2, vectorization_mode=mode)
    assert envs.action_space.shape == (2, SIZES[version][0])
    envs.reset(seed=0)
    for _ in range(100):
        obs, rewards, terminated, truncated, infos = envs.step(envs.action_space.sample())
    assert obs.shape == (2, SIZES[version][1]) and np.isfinite(obs).all()
    envs.close()


@pytest.mark.parametrize("version", ENV_VERSIONS)
def test_sb3_subproc_vec_env_runs_100_steps(version):
    from stable_baselines3.common.vec_env import SubprocVecEnv

    make = functools.partial(gym.make, task_env_id("BoxHold", version))
    venv = SubprocVecEnv([make, make], start_method="fork")
    assert venv.action_space.shape == (SIZES[version][0],)
    venv.seed(0)
    venv.reset()
    for _ in range(100):
        obs, rewards, dones, infos = venv.step(np.stack([venv.action_space.sample() for _ in range(2)]))
    assert obs.shape == (2, SIZES[version][1]) and np.isfinite(obs).all()
    venv.close()


def test_v1s_fingered_body_adds_the_finger_hinges_to_v0s_action_and_observation():
    from gymnasium.utils.env_checker import check_env

    from zerohoi_env import hands
    from zerohoi_env.sim.model import SimConfig

    v0 = HOITrackEnv("BoxHold", version=0)
    env = HOITrackEnv("BoxHold", version=1)
    n = v0.action_space.shape[0] + hands.NUM_FINGER_DOFS
    assert env.action_space.shape == (n,) and env.observation_space.shape == (v0.observation_space.shape[0] + 3 * hands.NUM_FINGER_DOFS,)
    # v0 with the fingered body (the preview before v1): the same spaces, without v1's feedforward.
    preview = HOITrackEnv("BoxHold", version=0, sim_config=SimConfig(fingers=True))
    assert preview.action_space == env.action_space and preview.observation_space == env.observation_space
    assert preview.feedforward is None and env.feedforward is not None
    check_env(env, skip_render_check=True)
    obs, _ = env.reset(seed=0)
    joints = obs_slices(env.obs_layout)["joint_angles"]
    # The reset state is the reference's first frame: its finger pose (the fingers stage's closure).
    first = hands.hand_rot_to_angles(env.bundle.reference.hand_rot_or_relaxed[:1])[0]
    np.testing.assert_allclose(obs[joints][env.sim.hinge_qpos.size :], first, atol=1e-6)
    for _ in range(3):
        env.step(np.zeros(n, np.float32))
    motion = env.rollout_motion()
    assert motion.hand_rot.shape == (4, 30, 4)
    env.close()
