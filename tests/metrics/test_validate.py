"""Malformed joint arrays raise ValueError naming the argument in every joint-based metric."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import metrics
from metrics import skating, tracking

JOINT_METRICS = [
    lambda j: metrics.foot_sliding(j),
    lambda j: metrics.floor_height(j),
    lambda j: skating.foot_skating_ratio(j),
    lambda j: tracking.jitter(j),
    lambda j: metrics.contact_percentage(j, np.zeros((len(j), 3, 3))),
]


@st.composite
def malformed_joints(draw):
    kind = draw(st.sampled_from(["shape", "nan", "short"]))
    if kind == "shape":
        shape = draw(st.tuples(st.integers(4, 6), st.integers(1, 30), st.integers(1, 4)).filter(lambda s: s[1:] != (24, 3)))
        return np.zeros(shape)
    if kind == "short":
        return np.zeros((1, 24, 3))
    arr = np.zeros((draw(st.integers(4, 8)), 24, 3))
    idx = tuple(draw(st.integers(0, n - 1)) for n in arr.shape)
    arr[idx] = draw(st.sampled_from([np.nan, np.inf, -np.inf]))
    return arr


@settings(max_examples=15, deadline=None)
@given(joints=malformed_joints(), which=st.integers(0, len(JOINT_METRICS) - 1))
def test_malformed_joints_raise_value_error_naming_joints(joints, which):
    with pytest.raises(ValueError, match="joints"):
        JOINT_METRICS[which](joints)
