"""The floor estimate's 1-D DBSCAN against scikit-learn's DBSCAN, the oracle it replaces.

scikit-learn decides neighbours with a KD-tree from 12 samples on (``|a - b| <= eps`` on the
float64 difference, the rule of :func:`fs.dbscan_labels_1d`) and by brute force below that, where
its distance ``sqrt(a^2 - 2ab + b^2)`` can round a gap within ~1e-17 of eps either way. Tests whose
gaps sit on eps to the last bit therefore use 12 or more samples, or values on a lattice of 2**-10
with eps = 5 * 2**-10, where every distance both ways is exact.
"""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from sklearn.cluster import DBSCAN

from metrics import fs
from metrics_helpers import standing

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
@given(base=st.floats(-0.2, 0.3), steps=st.lists(st.integers(0, 8), min_size=KD_TREE_MIN_SAMPLES, max_size=60),
       nudges=st.lists(st.integers(-2, 2), min_size=60, max_size=60), min_samples=st.integers(1, 6))
def test_gaps_within_a_few_bits_of_eps(base, steps, nudges, min_samples):
    # base + k * eps, each value then moved by a few ulps: gaps land on both sides of eps.
    values = base + np.array(steps) * EPS
    for i, nudge in enumerate(nudges[:len(values)]):
        for _ in range(abs(nudge)):
            values[i] = np.nextafter(values[i], np.sign(nudge) * np.inf)
    assert_same_as_sklearn(values, EPS, min_samples)


@settings(max_examples=100, deadline=None)
@given(values=st.lists(st.floats(-0.05, 0.1, allow_nan=False), min_size=KD_TREE_MIN_SAMPLES, max_size=80),
       min_samples=st.integers(1, 6))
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


def test_penetration_in_frame_batches_equals_one_batch(monkeypatch):
    # The long-motion batching of penetration must not change a bit of its per-frame values.
    import trimesh

    from metrics import penetration
    from zerohoi_env import rotations as rot
    from zerohoi_env.motion import HOIMotion
    from zerohoi_env.skeleton import rest_pose

    rng = np.random.default_rng(3)
    root, local = rest_pose(50)
    m = HOIMotion(30.0, root_pos=root + rng.normal(scale=0.05, size=(50, 3)), local_rot=local)
    q = rot.from_axis_angle(rng.normal(scale=0.3, size=(50, 3)))
    m = m.replace(object_pos=m.joints[:, 22] + rng.normal(scale=0.03, size=(50, 3)), object_rot=q)
    rod = trimesh.creation.box(extents=[0.6, 0.1, 0.1])
    joints_only = HOIMotion(30.0, joints=m.joints, object_pos=m.object_pos, object_rot=m.object_rot)
    for motion in (m, joints_only):
        monkeypatch.setattr(penetration, "CHUNK_FRAMES", 10**9)
        whole = penetration.penetration_per_frame_m(motion, rod)
        monkeypatch.setattr(penetration, "CHUNK_FRAMES", 7)
        batched = penetration.penetration_per_frame_m(motion, rod)
        assert np.count_nonzero(whole) > 10
        np.testing.assert_array_equal(batched, whole)
