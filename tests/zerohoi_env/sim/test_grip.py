"""The grip controller and the feedforward PD targets: forces by hand, and what they do in simulation."""

import dataclasses

import numpy as np
import pytest

from zerohoi_env.sim.feedforward import FeedforwardConfig, feedforward_offsets
from zerohoi_env.sim.grip import GripConfig, carry_load_n, grip_frames, hand_forces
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
