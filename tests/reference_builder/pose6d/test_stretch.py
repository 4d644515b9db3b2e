"""The local search's stretch of the template's axes: a pose that draws the template with other
proportions, its uniform size kept apart."""

import numpy as np
import pytest

from reference_builder.pose6d.estimator import _stretched
from reference_builder.pose6d.geometry import CamPose


def test_a_stretch_changes_one_axis_and_keeps_the_product_of_the_axes_one():
    start = CamPose(np.eye(3), np.array([0.0, 0.0, 2.0]), 1.5)
    pose = _stretched(start, np.array([np.log(1.08), 0.0, 0.0]), (0.8, 1.25))
    assert np.prod(pose.axes) == pytest.approx(1.0)
    # a corner (0.1, 0.2, 0.3) drawn 1.08 x farther out along x only, at the start's size 1.5
    assert np.allclose(pose.transform(np.array([[0.1, 0.2, 0.3]])), [[1.5 * 0.108, 1.5 * 0.2, 2.0 + 1.5 * 0.3]])
    # stretching y by 1.08 and then x by 1 / 1.08 keeps the size and the product
    back = _stretched(_stretched(start, np.array([0.0, np.log(1.08), 0.0]), (0.8, 1.25)), np.array([-np.log(1.08), 0.0, 0.0]), (0.8, 1.25))
    assert back.s == pytest.approx(1.5)
    assert np.allclose(back.transform(np.array([[1.0, 1.0, 1.0]])), [[1.5 / 1.08, 1.5 * 1.08, 2.0 + 1.5]])
    assert start.axes is None  # the start is left as it was


def test_a_stretch_beyond_the_bounds_is_refused():
    # (1.3, 1, 1) renormalised is 1.3^(2/3) = 1.19 along x, 1.3^(-1/3) = 0.916 along y and z
    start = CamPose(np.eye(3), np.zeros(3), 1.0)
    assert _stretched(start, np.array([np.log(1.3), 0.0, 0.0]), (0.8, 1.25)) is not None
    assert _stretched(start, np.array([np.log(1.3), 0.0, 0.0]), (0.95, 1.25)) is None
    assert _stretched(start, np.array([np.log(1.5), 0.0, 0.0]), (0.8, 1.25)) is None  # 1.5^(2/3) = 1.31
