"""Symmetry-aware rotation errors and canonicalisation against hand-made rotations."""

import numpy as np

from reference_builder import symmetry
from reference_builder.templates import make_template
from zerohoi_env import rotations as rot


def _deg(x):
    return np.degrees(x)


def test_half_turn_of_a_box_is_no_error_but_a_quarter_turn_is():
    sym = make_template("wooden_box", max_edge_m=0.1).metadata["symmetry"]
    base = rot.from_axis_angle(np.array([[0.1, 0.2, 0.3]]))
    half = rot.multiply(base, rot.from_axis_angle(np.array([[0.0, 0.0, np.pi]])))
    quarter = rot.multiply(base, rot.from_axis_angle(np.array([[0.0, 0.0, np.pi / 2]])))
    assert _deg(symmetry.symmetric_angle(half, base, sym))[0] < 1e-6
    assert abs(_deg(symmetry.symmetric_angle(quarter, base, sym))[0] - 90.0) < 1e-6
    assert abs(_deg(symmetry.symmetric_angle(half, base, {"type": "none"}))[0] - 180.0) < 1e-6
    # Canonicalising the flipped fit against the intended pose undoes the flip.
    assert _deg(rot.angle_between(symmetry.canonicalize(half, base, sym), base))[0] < 1e-6


def test_axial_objects_ignore_turns_about_the_axis():
    sym = {"type": "axial", "axis": [0.0, 0.0, 1.0], "rotations": [[1.0, 0.0, 0.0, 0.0]]}
    spun = rot.from_axis_angle(np.array([[0.0, 0.0, 1.3]]))
    tilted = rot.from_axis_angle(np.array([[0.2, 0.0, 0.0]]))
    assert _deg(symmetry.symmetric_angle(spun, rot.identity((1,)), sym))[0] < 1e-6
    assert abs(symmetry.symmetric_angle(tilted, rot.identity((1,)), sym)[0] - 0.2) < 1e-9
    canon = symmetry.canonicalize(spun, rot.identity((1,)), sym)
    assert _deg(rot.angle_between(canon, rot.identity((1,))))[0] < 0.5  # the 1-degree grid
    assert symmetry.symmetric_angle(tilted, spun, {"type": "spherical"})[0] == 0.0
