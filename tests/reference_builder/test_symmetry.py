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


def _half_turn_axes(quats):
    out = []
    for q in quats:
        q = np.asarray(q)
        assert abs(q[0]) < 1e-9, f"{q} is not a half-turn"
        out.append(tuple(np.round(np.abs(q[1:]), 6)))
    return sorted(out)


def test_a_cuboid_has_the_three_half_turns_and_no_quarter_turn():
    import trimesh

    box = trimesh.creation.box(extents=(0.4, 0.3, 0.2))
    found = symmetry.geometric_rotations(box.vertices, box.faces)
    assert _half_turn_axes(found) == [(0.0, 0.0, 1.0), (0.0, 1.0, 0.0), (1.0, 0.0, 0.0)]
    sym = symmetry.with_geometric({"type": "none"}, box.vertices, box.faces)
    assert sym["type"] == "discrete" and len(sym["rotations"]) == 4 and sym["found"] == "geometry"
    assert np.allclose(sym["rotations"][0], [1, 0, 0, 0])


def test_a_square_prism_gains_its_quarter_turn_and_the_closed_group():
    import trimesh

    prism = trimesh.creation.box(extents=(0.3, 0.3, 0.5))
    sym = symmetry.with_geometric({"type": "none"}, prism.vertices, prism.faces)
    # D4: the identity, three quarter/half turns about z and four half-turns about horizontal axes
    assert len(sym["rotations"]) == 8
    quarter = rot.from_axis_angle(np.array([0.0, 0.0, np.pi / 2]))
    assert min(abs(abs(float(np.dot(quarter, q))) - 1.0) for q in sym["rotations"]) < 1e-9


def test_an_asymmetric_shape_finds_nothing_and_axial_declarations_are_kept():
    import trimesh

    box = trimesh.creation.box(extents=(0.4, 0.3, 0.2))
    knob = trimesh.creation.box(extents=(0.1, 0.1, 0.1), transform=trimesh.transformations.translation_matrix([0.15, 0.1, 0.12]))
    bumped = trimesh.util.concatenate([box, knob])
    assert symmetry.geometric_rotations(bumped.vertices, bumped.faces) == []
    assert symmetry.with_geometric({"type": "none"}, bumped.vertices, bumped.faces) == {"type": "none"}
    axial = {"type": "axial", "axis": [0.0, 0.0, 1.0], "rotations": [[1.0, 0.0, 0.0, 0.0]]}
    assert symmetry.with_geometric(axial, box.vertices, box.faces) == axial


def test_the_guitar_template_lists_its_half_turn_about_the_neck():
    sym = make_template("guitar").metadata["symmetry"]
    assert sym["type"] == "discrete" and sym["found"] == "geometry"
    assert _half_turn_axes(sym["rotations"][1:]) == [(1.0, 0.0, 0.0)]
    # the camera (lens off-centre, a grip on one side) has none
    assert make_template("camera").metadata["symmetry"]["type"] == "none"
