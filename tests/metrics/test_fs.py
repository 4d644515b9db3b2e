"""FS and its floor estimate: CHOIS's definition by hand-computed values, and the floor's 1-D DBSCAN
against scikit-learn's DBSCAN, the oracle it replaces.

scikit-learn decides neighbours with a KD-tree from 12 samples on (``|a - b| <= eps`` on the
float64 difference, the rule of :func:`fs.dbscan_labels_1d`) and by brute force below that, where
its distance ``sqrt(a^2 - 2ab + b^2)`` can round a gap within ~1e-17 of eps either way. Tests whose
gaps sit on eps to the last bit therefore use 12 or more samples, or values on a lattice of 2**-10
with eps = 5 * 2**-10, where every distance both ways is exact.
"""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from sklearn.cluster import DBSCAN

from metrics import fs
from tests.metrics.metrics_helpers import set_foot, sliding_xy, standing

TOE_W = 2.0 - 2.0 ** (0.02 / 0.04)  # weight of a toe 2 cm above the floor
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
    at20 = both_sliding(81, 20.0)  # the same 4 s at 20 fps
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


# ----------------------------------------------------------- the floor's 1-D DBSCAN

EPS = fs.FLOOR_DBSCAN_EPS_M
UNIT = 2.0**-10
LATTICE_EPS = 5 * UNIT
KD_TREE_MIN_SAMPLES = 12  # scikit-learn's "auto" switches from brute force to a KD-tree here


def sklearn_labels(values, eps=EPS, min_samples=fs.FLOOR_DBSCAN_MIN_SAMPLES):
    return DBSCAN(eps=eps, min_samples=min_samples).fit(np.asarray(values, float).reshape(-1, 1)).labels_


def chois_floor(values, labels):
    """CHOIS's reduction: the smallest median over np.unique(labels), noise included."""
    return min(float(np.median(values[labels == label])) for label in np.unique(labels))


def assert_same_as_sklearn(values, eps=EPS, min_samples=fs.FLOOR_DBSCAN_MIN_SAMPLES):
    values = np.asarray(values, dtype=np.float64)
    expected = sklearn_labels(values, eps, min_samples)
    labels = fs.dbscan_labels_1d(values, eps, min_samples)
    np.testing.assert_array_equal(labels, expected)  # the numbering too, not only the partition
    if values.size:
        assert fs.lowest_group_median(values, labels) == chois_floor(values, expected)


@settings(max_examples=150, deadline=None)
@given(steps=st.lists(st.integers(0, 40), min_size=1, max_size=60), min_samples=st.integers(1, 6))
def test_lattice_values_with_ties_and_gaps_of_exactly_eps(steps, min_samples):
    assert_same_as_sklearn(np.array(steps) * UNIT, LATTICE_EPS, min_samples)


@settings(max_examples=100, deadline=None)
@given(
    base=st.floats(-0.2, 0.3),
    steps=st.lists(st.integers(0, 8), min_size=KD_TREE_MIN_SAMPLES, max_size=60),
    nudges=st.lists(st.integers(-2, 2), min_size=60, max_size=60),
    min_samples=st.integers(1, 6),
)
def test_gaps_within_a_few_bits_of_eps(base, steps, nudges, min_samples):
    # base + k * eps, each value then moved by a few ulps: gaps land on both sides of eps.
    values = base + np.array(steps) * EPS
    for i, nudge in enumerate(nudges[: len(values)]):
        for _ in range(abs(nudge)):
            values[i] = np.nextafter(values[i], np.sign(nudge) * np.inf)
    assert_same_as_sklearn(values, EPS, min_samples)


@settings(max_examples=100, deadline=None)
@given(values=st.lists(st.floats(-0.05, 0.1, allow_nan=False), min_size=KD_TREE_MIN_SAMPLES, max_size=80), min_samples=st.integers(1, 6))
def test_random_heights(values, min_samples):
    assert_same_as_sklearn(values, EPS, min_samples)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(1, 400), spread=st.sampled_from([0.001, 0.01, 0.05, 0.3]))
def test_random_toe_heights_few_and_many(seed, n, spread):
    rng = np.random.default_rng(seed)
    assert_same_as_sklearn(rng.normal(scale=spread, size=n))


@pytest.mark.parametrize("n", [1, 2, 3, 4, 50])
def test_all_values_equal(n):
    assert_same_as_sklearn(np.full(n, 0.0123))
    assert_same_as_sklearn(np.full(n, 0.0123), min_samples=n)
    assert_same_as_sklearn(np.full(n, 0.0123), min_samples=n + 1)


def test_empty_input_has_no_labels():
    assert fs.dbscan_labels_1d(np.array([])).shape == (0,)


@pytest.mark.parametrize("values", [[0.0, 0.005], [0.0, 0.0051], [0.0, 0.0049], [0.02, 0.02]])
@pytest.mark.parametrize("min_samples", [1, 2, 3])
def test_two_values(values, min_samples):
    assert_same_as_sklearn(values, min_samples=min_samples)


def test_gap_that_rounds_above_eps_is_not_a_neighbour():
    # 0.1 + 0.005 rounds to a value whose difference from 0.1 rounds above eps: searchsorted on
    # s + eps would call the pair neighbours, scikit-learn does not.
    pair = [0.1, 0.1 + EPS]
    assert pair[1] - pair[0] > EPS and pair[1] <= pair[0] + EPS
    far = list(1.0 + np.arange(KD_TREE_MIN_SAMPLES) * 0.1)
    assert_same_as_sklearn(pair + far, min_samples=2)
    assert fs.dbscan_labels_1d(pair + far, min_samples=2)[0] == -1


@pytest.mark.parametrize("a_first", [True, False])
def test_border_value_between_two_clusters_joins_the_one_found_first(a_first):
    # min_samples 4: 0 has only -5u and +5u as neighbours (3 with itself), so it is a border
    # value of both clusters; scikit-learn gives it to the cluster whose first core comes first.
    a = [-5 * UNIT, -6 * UNIT, -7 * UNIT, -8 * UNIT]
    b = [5 * UNIT, 6 * UNIT, 7 * UNIT, 8 * UNIT]
    values = np.array((a + [0.0] + b) if a_first else (b + [0.0] + a))
    labels = fs.dbscan_labels_1d(values, LATTICE_EPS, 4)
    assert labels[4] == labels[0] == 0
    assert_same_as_sklearn(values, LATTICE_EPS, 4)


def test_no_value_borders_two_clusters_at_the_floor_min_samples():
    # With min_samples 3 a value within eps of cores on both sides has 3 neighbours, itself
    # included, so it is core: the floor never depends on scikit-learn's expansion order.
    # The configuration above, at min_samples 3, merges the two clusters.
    values = np.array([-5, -6, -7, -8, 0, 5, 6, 7, 8]) * UNIT
    assert fs.FLOOR_DBSCAN_MIN_SAMPLES == 3
    assert np.all(fs.dbscan_labels_1d(values, LATTICE_EPS, 3) == 0)
    assert_same_as_sklearn(values, LATTICE_EPS, 3)


def test_noise_lower_than_every_cluster_sets_the_floor():
    values = np.r_[np.full(5, 0.02), -0.05, np.full(6, 0.3)]
    assert fs.lowest_group_median(values, fs.dbscan_labels_1d(values)) == -0.05
    assert_same_as_sklearn(values)


def test_floor_of_a_long_standing_motion_equals_sklearn():
    # 1,500 frames standing with millimetre noise: every static toe height in one neighbourhood,
    # the case where DBSCAN's neighbour lists grow with the square of the length.
    rng = np.random.default_rng(7)
    j = standing(1500)
    j[:, [10, 11], 2] = 0.02 + rng.uniform(-0.002, 0.002, size=(1500, 2))
    heights = np.concatenate([j[:, 10, 2], j[:, 11, 2]])
    assert fs.floor_height(j) == chois_floor(heights, sklearn_labels(heights))
