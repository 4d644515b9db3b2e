import numpy as np
import pytest

from metrics import skating, tracking
from tests.metrics.metrics_helpers import set_foot, sliding_xy, standing
from zerohoi_env import rotations as rot


def one_toe(speed, height, num=30, fps=30.0):
    j = standing(num)
    set_foot(j, "L", sliding_xy(num, fps, speed, 0.1), height, height + 0.05)
    set_foot(j, "R", np.tile([0.0, -0.1], (num, 1)), 0.02, 0.08)
    return j


def test_fast_toe_in_contact_skates_in_every_frame_pair():
    # 1 m/s: even the zero-padded mean at the ends (3/5 of 1 m/s) is above 0.5 m/s
    assert skating.foot_skating_ratio(one_toe(1.0, 0.02)) == pytest.approx(1.0)


def test_zero_padded_moving_mean_spares_the_two_end_pairs():
    # 0.7 m/s: the end pairs' mean is 0.7 * 3/5 = 0.42 < 0.5, the next ones 0.7 * 4/5 = 0.56
    flags = skating.skating_frames(one_toe(0.7, 0.02))
    assert flags.tolist() == [False] + [True] * 27 + [False]


def test_no_skating_when_lifted_slow_or_planted():
    assert skating.foot_skating_ratio(one_toe(1.0, 0.06)) == 0.0
    assert skating.foot_skating_ratio(one_toe(0.4, 0.02)) == 0.0
    assert skating.foot_skating_ratio(one_toe(0.0, 0.02)) == 0.0


def test_contact_needs_both_frames_of_a_pair_low():
    j = one_toe(1.0, 0.02)
    j[10:, 10, 2] = 0.2  # the toe lifts at frame 10: pairs 0..8 have both frames low
    assert skating.skating_frames(j).tolist() == [True] * 9 + [False] * 20


def test_either_foot_counts_once():
    j = one_toe(1.0, 0.02)
    j[10:, 10, 2] = 0.2
    set_foot(j, "R", sliding_xy(30, 30.0, 1.0, -0.1), 0.02, 0.07)
    j[:5, 11, 2] = 0.2  # right toe low from frame 5: pairs 5..28
    assert skating.foot_skating_ratio(j) == pytest.approx(29 / 29)
    j[15:, 11, 2] = 0.2  # right toe low only in frames 5..14: pairs 5..13; left pairs 0..8
    assert skating.foot_skating_ratio(j) == pytest.approx(14 / 29)


def test_tracking_errors_against_hand_computed_offsets():
    ref = standing(10)
    j = ref + np.array([0.03, 0.0, 0.04])  # 5 cm everywhere
    np.testing.assert_allclose(tracking.mpjpe_mm(j, ref), 50.0)
    np.testing.assert_allclose(tracking.root_error_mm(j, ref), 50.0)
    pos_ref = np.zeros((10, 3))
    np.testing.assert_allclose(tracking.object_position_error_cm(pos_ref + [0, 0.02, 0], pos_ref), 2.0)
    q_ref = rot.from_axis_angle(np.tile([0.0, 0.0, 0.3], (10, 1)))
    q = rot.multiply(q_ref, rot.from_axis_angle(np.tile([np.radians(30.0), 0.0, 0.0], (10, 1))))
    np.testing.assert_allclose(tracking.object_rotation_error_deg(q, q_ref), 30.0, atol=1e-9)
    np.testing.assert_allclose(tracking.object_rotation_error_deg(-q_ref, q_ref), 0.0, atol=1e-6)


def test_jitter_of_a_cubic_path_is_its_constant_jerk():
    t = np.arange(20) / 30.0
    j = standing(20)
    j[:, :, 0] += (t**3)[:, None]  # x = t^3: jerk 6 m/s^3 for every joint
    assert tracking.jitter(j, fps=30.0) == pytest.approx(6.0, rel=1e-6)
    assert tracking.jitter(standing(5)) == 0.0


def test_tracking_bad_input():
    with pytest.raises(ValueError, match="frames"):
        tracking.mpjpe_mm(standing(10), standing(9))
    with pytest.raises(ValueError, match="joints"):
        tracking.jitter(standing(3))
    with pytest.raises(ValueError, match="fps"):
        skating.foot_skating_ratio(standing(5), fps=float("nan"))
