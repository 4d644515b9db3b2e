"""The grip controller and the feedforward PD targets: forces by hand, and what they do in simulation."""

import dataclasses

import numpy as np
import pytest

from zerohoi_env.envs.track import version_defaults
from zerohoi_env.sim.feedforward import UPPER_BODY_GROUPS, FeedforwardConfig, feedforward_offsets
from zerohoi_env.sim.grip import (
    FINGER_GAIN_MAX,
    GRIP_MOMENT_FULL_NM,
    GripConfig,
    bundle_finger_gains,
    carry_load_n,
    finger_gain_scales,
    grip_frames,
    hand_forces,
    load_moments_nm,
)
from zerohoi_env.sim.model import KP_KD, SimConfig, build_task_model
from zerohoi_env.sim.playback import held_frames, root_held_playback
from zerohoi_env.sim.reference import prepare_reference
from zerohoi_env.tasks import TaskBundle

G = 9.81
FACING = np.array([[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]])
PALMS = np.array([[-0.2, 0.0, 1.0], [0.2, 0.0, 1.0]])


def test_two_facing_palms_share_the_load_and_squeeze_by_the_friction_margin():
    load = np.array([0.0, 0.0, 4.725 * G])  # WoodenBoxRaise's box at rest
    f = hand_forces(PALMS, FACING, load, GripConfig(safety=2.0, friction=1.0))
    # By hand: each palm carries half the weight (23.18 N up) and pushes 2 * 23.18 / 1.0 = 46.35 N inward.
    np.testing.assert_allclose(f[0], [46.35, 0.0, 23.18], atol=0.01)
    np.testing.assert_allclose(f[1], [-46.35, 0.0, 23.18], atol=0.01)
    np.testing.assert_allclose(f.sum(axis=0), load, atol=1e-9)  # the squeeze is internal


def test_load_along_the_line_between_palms_is_added_to_the_pushing_palm():
    load = np.array([10.0, 0.0, 0.0])  # a sideways acceleration: 5 N each along +x, no tangential part
    f = hand_forces(PALMS, FACING, load, GripConfig(safety=2.0))
    # squeeze = 2 * 0 / 1 + |5| = 5 N: the left palm pushes 10 N, the right one 0 N.
    np.testing.assert_allclose(f, [[10.0, 0.0, 0.0], [0.0, 0.0, 0.0]], atol=1e-9)


def test_palms_on_top_of_a_bar_do_not_squeeze_and_one_palm_carries_it_all():
    down = np.array([[0.0, 0.0, -1.0], [0.0, 0.0, -1.0]])
    load = np.array([0.0, 0.0, 20.0 * G])
    np.testing.assert_allclose(hand_forces(PALMS, down, load, GripConfig()), [load / 2, load / 2])
    np.testing.assert_allclose(hand_forces(PALMS[:1], FACING[:1], load, GripConfig()), [load])


def test_squeeze_is_capped_and_scaled_by_how_squarely_the_palms_face():
    load = np.array([0.0, 0.0, 100.0])
    tilted = np.array([[1.0, 0.0, 0.0], [-0.5, 0.0, -np.sqrt(0.75)]])  # -n_L . n_R = 0.5
    f = hand_forces(PALMS, tilted, load, GripConfig(safety=6.0, max_squeeze_n=120.0))
    # uncapped 6 * 50 / 1 = 300 N, capped at 120 N, times 0.5 for the tilt: 60 N.
    np.testing.assert_allclose(f[0], [60.0, 0.0, 50.0], atol=1e-9)


def test_the_line_facing_rule_squeezes_by_each_palms_normal_along_the_line_between_them():
    load = np.array([0.0, 0.0, 100.0])
    line = GripConfig(safety=6.0, max_squeeze_n=120.0, line_facing=True)
    # Palms facing each other across a box: n_L . u = -n_R . u = 1, as the old rule's -n_L . n_R.
    np.testing.assert_allclose(
        hand_forces(PALMS, FACING, load, line), hand_forces(PALMS, FACING, load, dataclasses.replace(line, line_facing=False))
    )
    # Two hands round a level pole (along y), 24 cm apart, facing each other across it along x: the
    # old rule squeezes them along the pole (facing 1: 6 * 50 N capped at 120 N along u = +y), a
    # shear that friction has to carry; this one not at all (n . u = 0).
    pole = np.array([[0.0, -0.12, 1.0], [0.0, 0.12, 1.0]])
    old = hand_forces(pole, FACING, load, dataclasses.replace(line, line_facing=False))
    np.testing.assert_allclose(old, [[0.0, 120.0, 50.0], [0.0, -120.0, 50.0]], atol=1e-9)
    np.testing.assert_allclose(hand_forces(pole, FACING, load, line), [load / 2, load / 2])
    # The tilted right palm of the test above (n_R = (-0.5, 0, -0.87)): n_L . u = 1, -n_R . u = 0.5, so 60 N again.
    tilted = np.array([[1.0, 0.0, 0.0], [-0.5, 0.0, -np.sqrt(0.75)]])
    np.testing.assert_allclose(hand_forces(PALMS, tilted, load, line)[0], [60.0, 0.0, 50.0], atol=1e-9)


def test_carry_load_is_the_weight_plus_mass_times_acceleration():
    fps, mass = 30.0, 2.0
    t = np.arange(10) / fps
    still = carry_load_n(mass, np.zeros((10, 3)), fps)
    np.testing.assert_allclose(still, np.tile([0.0, 0.0, mass * G], (10, 1)))
    rising = np.stack([np.zeros(10), np.zeros(10), 0.5 * 3.0 * t**2], axis=1)  # a = 3 m/s^2 up
    np.testing.assert_allclose(carry_load_n(mass, rising, fps)[1:-1, 2], mass * (3.0 + G), rtol=1e-9)


def test_grip_frames_follow_the_palm_distance_and_the_hand_flags():
    verts = np.zeros((3, 1, 3))
    palm = np.zeros((3, 2, 3))
    palm[:, :, 0] = [[0.02, 0.02], [0.06, 0.02], [0.02, 0.06]]
    np.testing.assert_array_equal(grip_frames(palm, verts, (True, True)), [[True, True], [False, True], [True, False]])
    np.testing.assert_array_equal(grip_frames(palm, verts, (False, True))[:, 0], [False, False, False])


def test_velocity_lead_is_kd_over_kp_times_the_central_hinge_velocity():
    bundle = TaskBundle.load("BoxHold")
    sim = build_task_model(bundle.collision, bundle.object_mesh, bundle.reference.object_pos[0], SimConfig())
    ref = prepare_reference(bundle.reference, sim)
    cfg = FeedforwardConfig(velocity_lead=True, inverse_dynamics=False, grip=GripConfig(enabled=False))
    off = feedforward_offsets(sim, ref, np.zeros((ref.num_frames, 1, 3)), (True, True), cfg)
    kp, kd = KP_KD["Hip"]  # the left hip's x hinge is the first
    central = np.gradient(ref.hinge[:, 0], 1.0 / ref.fps)
    np.testing.assert_allclose(off[1:-1, 0], kd / kp * central[1:-1], atol=1e-9)


@pytest.fixture(scope="module")
def box():
    return TaskBundle.load("WoodenBoxRaise")


def _grip_targets(bundle):
    from zerohoi_env.sim.hands import hand_rot_to_finger_hinges

    return hand_rot_to_finger_hinges(bundle.reference.hand_rot_or_relaxed), hand_rot_to_finger_hinges(bundle.finger_targets)


def test_grip_forces_keep_the_two_handed_box_that_plain_pd_drops(box):
    """The 4.7 kg box between the palms, root held: in the hands' grip (its wrist-frame error
    within the issue's 5 cm band) for the whole clip with the feedforward, lost early without the
    grip term."""
    assert box.grip is not None, "the built-in WoodenBoxRaise carries its finger closure (grip.npz)"
    start, target = _grip_targets(box)
    cfg = SimConfig.v1()
    num = box.reference.num_frames
    slip_with, slip_without = np.zeros(num), np.zeros(num)
    root_held_playback(box, cfg, start, target, slip=slip_with)
    without = root_held_playback(box, cfg, start, target, slip=slip_without, ff=FeedforwardConfig(grip=GripConfig(enabled=False)))
    assert held_frames(slip_with) == num
    assert held_frames(without) < num // 2 and held_frames(slip_without) < num // 2


def test_arm_inverse_dynamics_cuts_the_root_held_tracking_error(box):
    cfg = SimConfig()
    off = FeedforwardConfig(velocity_lead=False, inverse_dynamics=False, grip=GripConfig(enabled=False))
    on = FeedforwardConfig(velocity_lead=False, inverse_dynamics=True, grip=GripConfig(enabled=False))
    err_off, err_on = np.zeros(box.reference.num_frames), np.zeros(box.reference.num_frames)
    root_held_playback(box, cfg, ff=off, body_err=err_off)
    root_held_playback(box, cfg, ff=on, body_err=err_on)
    # The first 20 frames, before the box (dropped either way without grip) can hit the arms.
    assert np.nanmean(err_on[1:20]) < 0.9 * np.nanmean(err_off[1:20])


def test_a_hand_holding_alone_takes_the_whole_gravity_moment_and_two_hands_share_the_part_along_their_line():
    num = 4
    palms = np.broadcast_to(PALMS, (num, 2, 3)).copy()
    alone = np.zeros((num, 2), dtype=bool)
    alone[:, 1] = True
    # A 1 kg rod held in the right hand, its centre of mass 0.3 m out sideways and 0.1 m up: the
    # weight's moment about the palm is 9.81 N x 0.3 m (the vertical offset adds nothing).
    com = PALMS[1] + np.array([0.0, 0.3, 0.1])
    np.testing.assert_allclose(load_moments_nm(palms, alone, np.broadcast_to(com, (num, 3)), 1.0), [0.0, G * 0.3])
    # Both hands, the palms 0.4 m apart along x: a 2 kg box centred between them loads neither
    # grasp; 0.1 m behind their line (along y) it has 2 x 9.81 x 0.1 = 1.962 N m about the line,
    # half for each hand; 0.1 m along the line it has no moment about it.
    both = np.ones((num, 2), dtype=bool)
    middle = PALMS.mean(axis=0)
    for offset, expected in (((0.0, 0.0, 0.0), 0.0), ((0.0, 0.1, 0.0), 0.981), ((0.1, 0.0, 0.05), 0.0)):
        com = np.broadcast_to(middle + np.array(offset), (num, 3))
        np.testing.assert_allclose(load_moments_nm(palms, both, com, 2.0), [expected, expected], atol=1e-12)
    np.testing.assert_array_equal(load_moments_nm(palms, np.zeros((num, 2), dtype=bool), com, 2.0), [0.0, 0.0])


def test_finger_gains_follow_the_load_moment_between_one_and_the_cap():
    np.testing.assert_allclose(finger_gain_scales([0.0, 0.15, 0.45, 100.0]), [1.0, 1.0, 3.0, FINGER_GAIN_MAX])
    assert GRIP_MOMENT_FULL_NM == 0.15


def test_the_load_gains_use_the_simulated_objects_mass_and_centre_of_mass():
    """:func:`bundle_finger_gains` computes the object's mass and centre of mass from its mesh;
    the compiled model's (MuJoCo's ``body_mass`` and ``xipos`` at each reference pose) give the
    same gains. FlagWave's flag (0.25 kg, 0.95 N m at most on the right hand) stiffens only
    the right hand, to the cap."""
    import mujoco

    from zerohoi_env import hands
    from zerohoi_env.sim.grip import palm_face_centres

    bundle = TaskBundle.load("FlagWave")
    sim = build_task_model(bundle.collision, bundle.object_mesh, bundle.reference.object_pos[0], SimConfig.v3())
    m, d = sim.model, mujoco.MjData(sim.model)
    ref = bundle.reference
    com = np.zeros((ref.num_frames, 3))
    for t in range(ref.num_frames):
        d.qpos[sim.object_qpos] = np.concatenate([ref.object_pos[t], ref.object_rot[t]])
        mujoco.mj_kinematics(m, d)
        com[t] = d.xipos[sim.object_body]
    wrists = list(hands.WRIST_BODIES)
    palms = palm_face_centres(ref.joints[:, wrists], ref.global_rot[:, wrists])
    holding = grip_frames(palms, ref.object_vertices(bundle.object_mesh.vertices), (False, True))
    moments = load_moments_nm(palms, holding, com, float(m.body_mass[sim.object_body]))
    gains = bundle_finger_gains(bundle)
    np.testing.assert_allclose(gains, finger_gain_scales(moments), rtol=1e-6)
    np.testing.assert_allclose(gains, [1.0, FINGER_GAIN_MAX])
    assert 0.9 < moments[1] < 1.0 and moments[0] == 0.0


def _root_held_error(bundle: TaskBundle, version: int) -> np.ndarray:
    """Object error (T,) of root-held PD playback on env ``version``'s physics and grip rule, with
    ``benchmarks/grip.py``'s feedforward: with the root held the trunk's inverse dynamics is exact too."""
    from zerohoi_env.sim.playback import bundle_fingers

    sim_config, ff = version_defaults(version)
    grip_ff = FeedforwardConfig(grip=ff.grip, inverse_dynamics_groups=UPPER_BODY_GROUPS)
    return root_held_playback(bundle, sim_config, *bundle_fingers(bundle), ff=grip_ff)


@pytest.mark.parametrize("task", ["FlagWave", "GuitarPlay"])
def test_load_following_finger_gains_keep_what_the_table_gains_let_go(task):
    """Root-held PD playback (the grip target of the hands issue): with the hand table's finger
    gains (v3) the flag turns out of the right hand and the guitar's neck out of the left, more
    than 5 cm off by frame 30 and 38; with v4's load-following gains both stay within 5 cm all
    clip long. (The bounds leave room for another CPU's rounding, which moves these runs.)"""
    bundle = TaskBundle.load(task)
    held = {v: held_frames(_root_held_error(bundle, v)) for v in (3, 4)}
    assert held[3] < 60 and held[4] == bundle.reference.num_frames, held


def test_v5s_squeeze_keeps_the_heavy_box_within_the_grip_target():
    """Root-held PD playback of WoodenBoxRaise (4.7 kg between two flat palms) on v5 (``safety``
    8, pushed along the line between the palms) keeps the box within the grip target's 5 cm all
    clip long: 4.4 cm at most, at frame 24, and 4.1 after frame 35. v4's squeeze lets it sag to
    5.3 cm at frame 97 (``benchmarks/README.md``). That late sag is where runs diverge, and another
    CPU's rounding moves it, so v4 is not asserted here."""
    bundle = TaskBundle.load("WoodenBoxRaise")
    assert held_frames(_root_held_error(bundle, 5)) == bundle.reference.num_frames
