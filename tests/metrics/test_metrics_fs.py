import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from metrics_helpers import set_foot, sliding_xy, standing

from metrics import fs

TOE_W = 2.0 - 2.0 ** (0.02 / 0.04)   # weight of a toe 2 cm above the floor
ANKLE_W = 2.0 - 2.0 ** (0.06 / 0.08)  # weight of an ankle 6 cm above the floor


def both_sliding(num_frames=120, fps=30.0):
    j = standing(num_frames)
    set_foot(j, "L", sliding_xy(num_frames, fps, 1.0, 0.1), 0.02, 0.06)
    set_foot(j, "R", sliding_xy(num_frames, fps, 1.0, -0.1), 0.02, 0.06)
    return j


def test_both_feet_sliding_at_one_metre_per_second():
    j = both_sliding()
    assert fs.floor_height(j) == 0.0  # toes move 3.3 cm per frame: never static
    # 119 frame pairs of 1/30 m each, summed over the 119 pairs then divided by T = 120.
    per_toe = TOE_W * (1.0 / 30.0) * 119 / 120 * 1000
    per_ankle = ANKLE_W * (1.0 / 30.0) * 119 / 120 * 1000
    assert fs.foot_sliding(j) == pytest.approx((2 * per_toe + 2 * per_ankle) / 4, rel=1e-12)


def test_one_foot_sliding_one_planted():
    j = standing(120)
    set_foot(j, "L", sliding_xy(120, 30.0, 1.0, 0.1), 0.02, 0.06)
    set_foot(j, "R", np.tile([0.0, -0.1], (120, 1)), 0.0, 0.06)
    assert fs.floor_height(j) == 0.0  # the planted right toe at z = 0 is the only static cluster
    expected = (TOE_W + ANKLE_W) * (1.0 / 30.0) * 119 / 120 * 1000 / 4
    assert fs.foot_sliding(j) == pytest.approx(expected, rel=1e-12)


def test_dbscan_finds_planted_floor_at_two_centimetres():
    j = standing(120)
    # Left toe planted at 2 cm; right foot lifted and held at 12 cm (a second, higher cluster)
    # then sliding 2 cm above the planted floor, i.e. at 4 cm absolute.
    set_foot(j, "L", np.tile([0.0, 0.1], (120, 1)), 0.02, 0.08)
    right_xy = np.tile([0.0, -0.1], (120, 1))
    right_xy[60:] = sliding_xy(60, 30.0, 1.5, -0.1)
    right_z = np.where(np.arange(120) < 60, 0.12, 0.04)
    set_foot(j, "R", right_xy, right_z, right_z + 0.04)
    assert fs.floor_height(j) == pytest.approx(0.02, abs=1e-12)
    # Right toe 2 cm above the floor for the 59 sliding pairs of 1.5/30 m; right ankle at 6 cm.
    expected = (TOE_W + ANKLE_W) * (1.5 / 30.0) * 59 / 120 * 1000 / 4
    assert fs.foot_sliding(j) == pytest.approx(expected, rel=1e-9)


def test_noise_label_counts_as_its_own_cluster():
    j = standing(120)
    set_foot(j, "L", np.tile([0.0, 0.1], (120, 1)), 0.02, 0.08)
    set_foot(j, "R", np.tile([0.0, -0.1], (120, 1)), 0.02, 0.08)
    # Frame 60 of the left toe dips to -5 cm for two frames: only frame 60 is static there
    # (the jumps in and out are fast), a single DBSCAN noise sample. CHOIS takes the noise
    # "cluster" median when it is the lowest, so the floor is -5 cm.
    j[60:62, 10, 2] = -0.05
    assert fs.floor_height(j) == pytest.approx(-0.05, abs=1e-12)


def test_no_static_frame_gives_floor_zero():
    j = both_sliding()
    j[:, :, 2] += 0.5
    assert fs.floor_height(j) == 0.0


def test_twenty_fps_matches_thirty_fps():
    at30 = both_sliding(121, 30.0)  # 4 s
    at20 = both_sliding(81, 20.0)   # the same 4 s at 20 fps
    assert fs.foot_sliding(at20, fps=20.0) == pytest.approx(fs.foot_sliding(at30, fps=30.0), rel=1e-9)


def test_input_array_is_unchanged():
    j = both_sliding()
    j[:, :, 2] += 0.03
    before = j.copy()
    fs.foot_sliding(j)
    fs.floor_height(j)
    np.testing.assert_array_equal(j, before)


def chois_loops(joints):
    """CHOIS's two functions written out with Python loops from their published definition."""
    from sklearn.cluster import DBSCAN

    num = len(joints)
    heights = []
    for toe in (10, 11):
        for t in range(num):
            # speed to the next frame; the last frame repeats the previous frame's speed
            a = min(t, num - 2)
            if math.dist(joints[a + 1, toe], joints[a, toe]) < 0.005:
                heights.append(joints[t, toe, 2])
    floor = 0.0
    if heights:
        h = np.array(heights)
        labels = DBSCAN(eps=0.005, min_samples=3).fit(h.reshape(-1, 1)).labels_
        floor = min(float(np.median(h[labels == lab])) for lab in set(labels.tolist()))
    total = 0.0
    for joint, thresh in ((7, 0.08), (10, 0.04), (8, 0.08), (11, 0.04)):
        s = 0.0
        for t in range(num - 1):
            hgt = joints[t, joint, 2] - floor
            if hgt < thresh:
                d = math.hypot(joints[t + 1, joint, 0] - joints[t, joint, 0], joints[t + 1, joint, 1] - joints[t, joint, 1])
                s += abs(d * (2 - 2 ** (hgt / thresh)))
        total += s / num * 1000
    return floor, total / 4


@settings(max_examples=8, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), num_frames=st.integers(2, 90))
def test_equals_chois_definition_on_random_walks(seed, num_frames):
    rng = np.random.default_rng(seed)
    j = standing(num_frames)
    steps = rng.normal(scale=0.004, size=(num_frames, 24, 3))
    steps[rng.random(num_frames) < 0.4] = 0.0  # plenty of static frames for the floor estimate
    j = j + np.cumsum(steps, axis=0)
    floor, value = chois_loops(j)
    assert fs.floor_height(j) == pytest.approx(floor, abs=1e-12)
    assert fs.foot_sliding(j) == pytest.approx(value, rel=1e-9, abs=1e-12)


@pytest.mark.parametrize(
    "bad, fps",
    [
        (np.zeros((10, 22, 3)), 30.0),
        (np.zeros((10, 24)), 30.0),
        (np.zeros((1, 24, 3)), 30.0),
        (np.full((10, 24, 3), np.nan), 30.0),
        (np.zeros((10, 24, 3)), 0.0),
        (np.zeros((10, 24, 3)), -5.0),
        ("not an array", 30.0),
    ],
)
def test_bad_input_raises_value_error_naming_the_argument(bad, fps):
    with pytest.raises(ValueError) as info:
        fs.foot_sliding(bad, fps=fps)
    assert "joints" in str(info.value) or "fps" in str(info.value)
