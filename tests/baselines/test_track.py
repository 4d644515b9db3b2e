"""The ``track`` baseline on a short clip of BoxHold with the small ``test`` preset."""

from __future__ import annotations

import copy
import dataclasses

import numpy as np
import pytest

from baselines.track import SteppingOverrides, TrackerConfig, track
from baselines.track.config import CostWeights
from baselines.track.cost import HAND_BODIES, Targets, entity_velocities, reward_log_terms, step_costs
from baselines.track.engine import MujocoRolloutEngine
from baselines.track.tracker import RESIDUAL_SCALE_RAD, Planner, build_problem, foot_travel_m, grip_directions, initial_state
from metrics import score
from zerohoi_env import hands
from zerohoi_env import rewards as rw
from zerohoi_env.envs.registration import VERSION
from zerohoi_env.envs.track import HOITrackEnv
from zerohoi_env.skeleton import BODY_INDEX
from zerohoi_env.tasks import TaskBundle

TASK = "BoxHold"
CLIP = 40


@pytest.fixture(scope="module")
def bundle():
    return TaskBundle.load(TASK)


RIGID = TrackerConfig.test(fingers=False, feedforward=False)
"""The v0 env's body and residual base: the reference alone, which PD playback tracks poorly, so
that what the planner adds shows (on the latest env the residual base carries BoxHold by itself:
MPJPE 3 mm, and the tracker returns the PD episode, see the last test)."""


@pytest.fixture(scope="module")
def tracked(bundle):
    return track(bundle, RIGID, seed=0, num_frames=CLIP, progress=False)


def _pd_playback(bundle, frames, version=0):
    env = HOITrackEnv(bundle, version=version)
    env.reset(seed=0)
    for _ in range(frames - 1):
        _, _, terminated, truncated, _ = env.step(np.zeros(env.action_space.shape))
        if terminated or truncated:
            break
    return env.rollout_motion()


def _same(a, b):
    for field in ("root_pos", "local_rot", "object_pos", "object_rot", "contact_forces"):
        np.testing.assert_array_equal(getattr(a, field), getattr(b, field), err_msg=field)


def test_beats_pd_playback_and_keeps_the_box(bundle, tracked):
    pd = _pd_playback(bundle, CLIP)
    assert tracked.complete and tracked.motion.num_frames == CLIP
    mpjpe = lambda m: score(m, bundle.object_mesh, reference=bundle.reference)["MPJPE"]["value"]  # noqa: E731
    assert mpjpe(tracked.motion) < mpjpe(pd)
    obj_err = lambda m: np.linalg.norm(m.object_pos[-1] - bundle.reference.object_pos[m.num_frames - 1])  # noqa: E731
    # 12 cm at frame 40 (PD playback: 15 cm): the zero-plan candidate trades the 40-frame figure
    # (6 cm before it) for the whole clip, which it now holds (6.7 cm at frame 90, success).
    assert obj_err(tracked.motion) < 0.15 and obj_err(tracked.motion) < obj_err(pd)
    assert not tracked.outcome["fell"]
    # The hands hold the box: the object pushes on both hand chains in most frames.
    forces = np.linalg.norm(tracked.motion.contact_forces[:, [20, 21, 22, 23]], axis=-1)
    assert (forces[:, [0, 2]].max(axis=1) > 1.0).mean() > 0.8 and (forces[:, [1, 3]].max(axis=1) > 1.0).mean() > 0.8
    assert tracked.motion.meta["method"] == "track"


def test_same_seed_is_bit_identical(bundle, tracked):
    again = track(bundle, RIGID, seed=0, num_frames=CLIP, progress=False)
    _same(tracked.motion, again.motion)


@pytest.fixture(scope="module")
def perturbed(bundle):
    return track(bundle, TrackerConfig.test(), seed=1, init_noise=0.1, num_frames=CLIP, progress=False)


def test_perturbed_start_pose_is_recovered(bundle, perturbed):
    n = perturbed.motion.num_frames
    err = np.linalg.norm(perturbed.motion.joints - bundle.reference.joints[:n], axis=-1).mean(axis=1)
    assert err[0] > 0.05  # the noise moved the body
    assert not perturbed.outcome["fell"]
    # From the same perturbed start PD playback (the second method of the comparison) does worse:
    # its episode is lost (a fall or the env's termination by frame 40: an infinite episode error),
    # the test preset's ends with the box 11 cm off (the cpu preset keeps it, below).
    errors, frames = perturbed.outcome["episode_error_m"], perturbed.outcome["episode_frames"]
    assert perturbed.outcome["selected"] == "track"
    assert (errors["track"], -frames["track"]) < (errors["pd"], -frames["pd"])


def test_a_pushed_start_that_topples_pd_playback_is_carried_without_a_fall_with_the_cpu_preset(bundle):
    """About 30 s. From a start pushed by 0.1 rad on every hinge, PD playback falls (by frame 18-24
    on seeds 1-3); the cpu preset's tracker carries the body all 40 frames. It does not bring it
    back: on seeds 1-3 the MPJPE grows from 64-96 mm to 78-149 mm and the box ends 12-37 cm off
    (the v4 env's seed 1: 5.6 cm; ``benchmarks/README.md``), so keeping the box is not asserted."""
    result = track(bundle, TrackerConfig.cpu(), seed=1, init_noise=0.1, num_frames=CLIP, progress=False)
    frames, errors = result.outcome["episode_frames"], result.outcome["episode_error_m"]
    assert not result.outcome["fell"] and result.motion.num_frames == CLIP
    assert frames["pd"] < CLIP and errors["pd"] == float("inf")


def test_stop_and_resume_equals_an_uninterrupted_run(bundle, tmp_path):
    config = TrackerConfig.test(checkpoint_every=4)
    frames = 16
    whole = track(bundle, config, seed=3, num_frames=frames, progress=False)
    path = tmp_path / "ckpt.npz"
    part = track(bundle, config, seed=3, num_frames=frames, checkpoint=path, stop_after=6, progress=False)
    assert not part.complete and part.motion.num_frames == 7 and path.exists()
    resumed = track(bundle, config, seed=3, num_frames=frames, checkpoint=path, progress=False)
    assert resumed.complete
    _same(whole.motion, resumed.motion)
    with pytest.raises(ValueError, match="checkpoint"):
        track(bundle, config, seed=4, num_frames=frames, checkpoint=path, progress=False)


def test_fingered_run_is_bit_identical_and_moves_the_fingers(bundle):
    config = TrackerConfig.test(fingers=True, grip_contact=0.3, grip_noise=0.2)
    runs = [track(bundle, config, seed=0, init_noise=0.02, num_frames=10, progress=False) for _ in range(2)]
    _same(*(r.motion for r in runs))
    assert runs[0].motion.hand_rot is not None and runs[0].motion.hand_rot.shape == (10, hands.NUM_FINGER_JOINTS, 4)
    assert runs[0].motion.meta["config"]["fingers"] is True


def test_grip_needs_fingers():
    with pytest.raises(ValueError, match="^grip_noise"):
        TrackerConfig.test(fingers=False, grip_noise=0.1)
    with pytest.raises(ValueError, match="^grip_contact"):
        TrackerConfig.test(fingers=False, grip_contact=0.5)


def test_finger_targets_are_the_bundles_plus_the_grip(bundle):
    """Zero plan without grip: the bundle's finger targets (the env's residual base, so zero finger
    action); on relaxed hands (the bundle without its closure) a grip of 1 on the left hand closes
    its flex hinges to their upper limits only."""
    bundle = dataclasses.replace(bundle, grip=None, reference=bundle.reference.replace(hand_rot=None))
    problem = build_problem(bundle, TrackerConfig.test(fingers=True))
    planner = Planner(problem, TrackerConfig.test(fingers=True), engine=None)
    frames = np.arange(3)
    zero = np.zeros((1, 3, 69 + 2 + 1))  # hinges, the two grips, the squeeze scale
    ctrl, action = planner.controls(frames, zero)
    np.testing.assert_array_equal(ctrl[0, :, 69:], problem.ref.finger_target[frames])
    np.testing.assert_array_equal(action[0, :, 69:], 0.0)
    zero[..., 69] = 1.0
    ctrl, action = planner.controls(frames, zero)
    flex = hands.DOF_KIND == "flex"
    left = np.arange(42) < 21
    np.testing.assert_allclose(ctrl[0, :, 69:][:, flex & left], np.broadcast_to(hands.DOF_UPPER_RAD[flex & left], (3, (flex & left).sum())))
    np.testing.assert_array_equal(ctrl[0, :, 69:][:, ~(flex & left)], problem.ref.finger_target[frames][:, ~(flex & left)])
    assert (grip_directions()[0, flex & left] > 0).all() and (grip_directions()[1, left] == 0).all()


def test_the_body_noise_follows_the_tracking_error(bundle):
    """Knot noise is the generator's standard normals times 0.03 rad on the arms and, on the other
    hinges, 0.01 rad times the last MPJPE over 30 mm clipped to [0.3, 1]: full before the first
    step, half at 15 mm, the 0.3 floor at 2 mm, full (not more) at 60 mm; never on the grips."""
    config = TrackerConfig.test(fingers=True)
    problem = build_problem(bundle, config)
    planner = Planner(problem, config, engine=None)
    state = initial_state(problem, config, seed=0, init_noise=0.0)
    arm = np.zeros(69 + 2, bool)
    for name in ("L_Thorax", "R_Thorax", "L_Shoulder", "R_Shoulder", "L_Elbow", "R_Elbow", "L_Wrist", "R_Wrist", "L_Hand", "R_Hand"):
        arm[3 * (BODY_INDEX[name] - 1) : 3 * BODY_INDEX[name]] = True
    grips = np.arange(69 + 2) >= 69
    for log, body_std in (([], 0.01), ([0.02, 0.015], 0.005), ([0.002], 0.003), ([0.06], 0.01)):
        state.mpjpe_log = list(log)
        z = copy.deepcopy(state.rng).standard_normal((5, config.num_knots, 69 + 2))
        noise = planner.sample_noise(state, 5, data=None)[..., :-1]  # the squeeze scale's column (std 0) is last
        np.testing.assert_allclose(noise[..., arm], 0.03 * z[..., arm], rtol=1e-12)
        np.testing.assert_allclose(noise[..., ~arm & ~grips], body_std * z[..., ~arm & ~grips], rtol=1e-12)
        np.testing.assert_array_equal(noise[..., grips], 0.0)  # the grips' std is 0 by default
    with pytest.raises(ValueError, match="^body_noise_min_fraction"):
        TrackerConfig(body_noise_min_fraction=1.5)
    with pytest.raises(ValueError, match="^body_noise_full_mpjpe_m"):
        TrackerConfig(body_noise_full_mpjpe_m=0.0)


@pytest.mark.parametrize("fingers", [False, True], ids=["rigid", "fingered"])
def test_cost_is_the_envs_reward_on_the_same_states(bundle, fingers):
    """The env's info terms after random residual actions equal the cost's reward terms computed
    from a rollout of the same PD targets through the tracker's engine (on either body)."""
    # Each body on its env version: rigid on v0 (no feedforward), fingered on the latest (SimConfig.v2()
    # and the feedforward residual base, which the tracker's base then matches).
    config = TrackerConfig.test(fingers=fingers, feedforward=fingers)
    problem = build_problem(bundle, config)
    env = HOITrackEnv(bundle, version=VERSION if fingers else 0)
    env.reset(seed=0)
    actions = np.random.default_rng(0).uniform(-1, 1, (6, env.action_space.shape[0]))
    infos = [env.step(a)[4] for a in actions]

    state = initial_state(problem, config, seed=0, init_noise=0.0)
    import mujoco

    data = mujoco.MjData(problem.model)
    mujoco.mj_setState(problem.model, data, state.sim_state, mujoco.mjtState.mjSTATE_INTEGRATION)
    full = np.empty(mujoco.mj_stateSize(problem.model, mujoco.mjtState.mjSTATE_FULLPHYSICS))
    mujoco.mj_getState(problem.model, data, full, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    frames = np.arange(1, len(actions) + 1)
    ctrl = np.concatenate([problem.base, problem.ref.finger_target], axis=1)[frames] + RESIDUAL_SCALE_RAD * actions
    nsub = problem.sim.substeps
    _, sens = MujocoRolloutEngine(problem.model).rollout(full, np.repeat(ctrl[None], nsub, axis=1), data.qacc_warmstart.copy())
    sensors = problem.layout.split(sens[:, nsub - 1 :: nsub])
    vel, vel_before = entity_velocities(sensors["pos"], state.prev_pos, state.prev_vel, problem.ref.fps)
    terms = reward_log_terms(
        sensors["pos"],
        sensors["quat"],
        sensors["angvel"],
        vel,
        vel_before,
        sensors["force"],
        actions[None],
        problem.targets.window(frames),
        problem.labels,
        rw.RewardWeights(),
    )
    for key in ("body", "obj", "reg", "contact"):
        np.testing.assert_allclose(np.exp(terms[f"log_{key}"][0]), [i[f"r_{key}"] for i in infos], rtol=1e-9, atol=1e-12, err_msg=key)
    # ... and the readable scalar definitions agree on one of those states.
    h = 3
    pos, quat = sensors["pos"][0, h], sensors["quat"][0, h]
    ref = problem.targets.window(frames[h : h + 1])
    r_body = rw.body_reward(
        pos[:24],
        ref.pos[0, :24],
        quat[:24],
        ref.quat[0, :24],
        vel[0, h, :24],
        ref.vel[0, :24],
        sensors["angvel"][0, h, :24],
        ref.angvel[0, :24],
    )
    assert r_body == pytest.approx(infos[h]["r_body"], rel=1e-9)


@pytest.mark.parametrize("fingers", [False, True], ids=["rigid", "fingered"])
def test_pd_plan_is_the_envs_zero_action(bundle, fingers):
    """The safeguard's PD plan gives the env's zero-action PD targets (no squeeze, no grip) and a
    zero action; the zero plan keeps the squeeze."""
    config = TrackerConfig.test(fingers=fingers, feedforward=fingers, lookahead_steps=6, grip_contact=0.3 if fingers else 0.0)
    problem = build_problem(bundle, config)
    planner = Planner(problem, config, engine=None)
    frames = np.arange(20, 24)
    pd = np.einsum("hk,kj->hj", planner.interp, planner.pd_plan())[None]
    ctrl, action = planner.controls(frames, pd)
    # The env's residual base: the reference hinges plus (fingered: the v1 env's) feedforward.
    env_base = np.concatenate([problem.base, problem.ref.finger_target], axis=1) if fingers else problem.ref.hinge
    np.testing.assert_array_equal(ctrl[0], env_base[frames])
    np.testing.assert_array_equal(action, 0.0)
    ctrl, _ = planner.controls(frames, np.zeros_like(pd))
    np.testing.assert_allclose(ctrl[0, :, :69], (problem.base + problem.squeeze)[frames])
    assert np.abs(problem.squeeze[frames]).max() > 0.0


def test_safeguard_run_is_bit_identical_and_resumes(bundle, tmp_path):
    config = TrackerConfig.test(lookahead_steps=6, checkpoint_every=4)
    whole = track(bundle, config, seed=3, num_frames=12, progress=False)
    _same(whole.motion, track(bundle, config, seed=3, num_frames=12, progress=False).motion)
    path = tmp_path / "ckpt.npz"
    track(bundle, config, seed=3, num_frames=12, checkpoint=path, stop_after=5, progress=False)
    _same(whole.motion, track(bundle, config, seed=3, num_frames=12, checkpoint=path, progress=False).motion)


def test_on_the_latest_env_it_is_never_worse_than_pd_playback(bundle):
    """The default (fingered, latest base) tracker against the latest env's zero action: the episode-level
    safeguard returns whichever episode tracks better (mean object error plus MPJPE), so it is never
    worse by the metrics' own figures, and it keeps the box. (Neither term alone is ordered: on v4,
    3.49 mm MPJPE and 1.80 cm object error against pd-playback's 2.97 and 2.14.)"""
    result = track(bundle, TrackerConfig.test(), seed=0, num_frames=CLIP, progress=False)
    pd = _pd_playback(bundle, CLIP, version=VERSION)

    def error_m(motion):
        s = score(motion, bundle.object_mesh, reference=bundle.reference)
        return s["MPJPE"]["value"] / 1000.0 + s["object_pos_error"]["value"] / 100.0

    # The metrics average over the motion's frames and the tracker over its simulated steps: 0.1 mm apart.
    assert error_m(result.motion) <= error_m(pd) + 1e-4
    errors = result.outcome["episode_error_m"]
    assert errors[result.outcome["selected"]] == min(errors.values())
    assert result.outcome["success"]


def test_foot_travel_is_the_farthest_horizontal_move_of_a_foot_joint():
    joints = np.zeros((3, 24, 3))
    joints[1, BODY_INDEX["R_Toe"]] = [0.3, 0.0, 0.5]  # 0.3 m forward, lifted 0.5 m (not counted)
    joints[2, BODY_INDEX["L_Ankle"], 1] = -0.2
    joints[2, BODY_INDEX["Pelvis"], 0] = 1.0  # not a foot
    assert foot_travel_m(joints) == pytest.approx(0.3)


def test_a_reference_that_takes_steps_gets_the_stepping_settings():
    cpu = TrackerConfig.cpu()
    assert cpu.for_reference(0.05) is cpu
    walk = cpu.for_reference(1.0)
    assert (walk.horizon_steps, walk.num_knots, walk.body_noise_std_rad, walk.body_noise_min_fraction) == (24, 4, 0.03, 1.0)
    assert walk.stepping is None and walk.num_samples == cpu.num_samples
    assert TrackerConfig.test().for_reference(1.0).horizon_steps == 4
    assert TrackerConfig.cpu(stepping=None).for_reference(1.0).horizon_steps == cpu.horizon_steps
    with pytest.raises(ValueError, match="^num_knots"):
        TrackerConfig(stepping=SteppingOverrides(horizon_steps=2, num_knots=3))


def test_a_walking_task_is_tracked_with_the_stepping_horizon():
    config = TrackerConfig.test(stepping=SteppingOverrides(horizon_steps=6, num_knots=3))
    run = track("UmbrellaWalk", config, seed=0, num_frames=3, progress=False)
    assert run.motion.meta["config"]["horizon_steps"] == 6
    assert run.motion.meta["config"]["stepping"] is None


def test_a_free_hand_pays_for_touching_what_a_holding_hand_is_paid_for():
    s, h = 1, 2
    force = np.zeros((s, h, 24, 3))
    force[0, 0, HAND_BODIES[0, 1]] = [0.0, 0.0, 5.0]  # 5 N on the left hand at step 0
    force[0, 1, HAND_BODIES[1, 0]] = [30.0, 0.0, 0.0]  # 30 N (over the 20 N cap) on the right wrist at step 1
    pos = np.zeros((s, h, 25, 3))
    pos[..., 2] = 1.0
    sensors = {
        "pos": pos,
        "quat": np.tile([1.0, 0, 0, 0], (s, h, 25, 1)),
        "angvel": np.zeros((s, h, 25, 3)),
        "force": force,
        "floor": np.zeros((s, h, 24)),
        "com": np.zeros((s, h, 3)),
    }
    ref = Targets(
        pos=pos[0],
        quat=sensors["quat"][0],
        vel=np.zeros((h, 25, 3)),
        angvel=np.zeros((h, 25, 3)),
        com=np.zeros((h, 3)),
        hand_contact=np.array([[False, True], [False, False]]),
    )
    cw = CostWeights(free_hand=10.0, grip=2.0, grip_cap_n=20.0)
    _, terms = step_costs(
        sensors,
        np.zeros((s, h, 25, 3)),
        np.zeros((s, h, 25, 3)),
        np.zeros((s, h, 69)),
        ref,
        rw.ContactLabels.from_lists([], []),
        rw.RewardWeights(),
        cw,
    )
    # Step 0: the left hand is free and touched by 5 N (a quarter of the cap); the right holds, untouched.
    # Step 1: both are free; the right wrist's 30 N saturates at the cap.
    np.testing.assert_allclose(terms["free_hand"], [[10.0 * 5 / 20, 10.0 * 1.0]])
    np.testing.assert_allclose(terms["grip"], [[0.0, 0.0]])


@pytest.fixture(scope="module")
def retried(bundle):
    """The perturbed start of ``perturbed`` with a second attempt allowed: both its tracked episode
    and PD playback fail there, so the clip is tracked again."""
    return track(bundle, TrackerConfig.test(attempts=2), seed=1, init_noise=0.1, num_frames=CLIP, progress=False)


def test_a_failed_episode_is_tracked_again_from_the_same_start(perturbed, retried):
    assert not perturbed.outcome["success"] and retried.outcome["attempts"] == 2
    errors = retried.outcome["episode_error_m"]
    assert set(errors) == {"track", "pd", "track#1"}
    # The first attempt is the one-attempt run, bit for bit; the retry starts where it started.
    assert errors["track"] == perturbed.outcome["episode_error_m"]["track"]
    assert errors["pd"] == perturbed.outcome["episode_error_m"]["pd"]
    assert errors["track#1"] != errors["track"]
    np.testing.assert_array_equal(retried.motion.root_pos[0], perturbed.motion.root_pos[0])
    np.testing.assert_array_equal(retried.motion.local_rot[0], perturbed.motion.local_rot[0])
    # No success among them (the first attempt, with the smallest episode error, ends 11 cm off):
    # the smallest tracking error is returned.
    assert not retried.outcome["success"]
    assert errors[retried.outcome["selected"]] == min(errors.values())


def test_a_retried_run_resumes_into_the_same_output(bundle, retried, tmp_path):
    path = tmp_path / "ckpt.npz"
    config = TrackerConfig.test(attempts=2)
    # 39 steps finish the first attempt; 10 more stop inside the retry.
    part = track(bundle, config, seed=1, init_noise=0.1, num_frames=CLIP, checkpoint=path, stop_after=49, progress=False)
    assert not part.complete and path.with_name("ckpt.attempt1.npz").exists()
    resumed = track(bundle, config, seed=1, init_noise=0.1, num_frames=CLIP, checkpoint=path, progress=False)
    assert resumed.complete and resumed.outcome["selected"] == retried.outcome["selected"]
    _same(retried.motion, resumed.motion)


def test_a_success_is_not_tracked_again(bundle):
    result = track(bundle, TrackerConfig.test(attempts=3), seed=0, num_frames=CLIP, progress=False)
    assert result.outcome["success"] and result.outcome["attempts"] == 1
    assert set(result.outcome["episode_error_m"]) == {"track", "pd"}
