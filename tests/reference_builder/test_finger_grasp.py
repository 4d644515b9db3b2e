"""Finger closure: fingertips end on the surface, nothing sinks in, and the squeeze holds in MuJoCo.

Every check uses trimesh's signed distance (positive inside), independent of the closure's own."""

import numpy as np
import pytest
import trimesh

from reference_builder import finger_grasp
from zerohoi_env import hands
from zerohoi_env import rotations as rot
from zerohoi_env.sim import hands as sim_hands

WRIST_POS = np.array([0.0, 0.0, 1.0])
PALM_FACE_M = -hands.PALM_FACE_DEPTH_M


def _under_the_knuckles(mesh: trimesh.Trimesh, center_local: np.ndarray, wrist_rot: np.ndarray) -> trimesh.Trimesh:
    """The mesh moved to ``center_local`` in the left wrist's frame, then into the world."""
    transform = np.eye(4)
    transform[:3, :3] = rot.to_matrix(wrist_rot)
    transform[:3, 3] = WRIST_POS + rot.rotate(wrist_rot, center_local)
    return mesh.copy().apply_transform(transform)


def _cylinder(wrist_rot: np.ndarray) -> trimesh.Trimesh:
    across = trimesh.creation.cylinder(radius=0.03, height=0.2, sections=32)
    across.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [0, 1, 0]))  # axis along the palm's width
    return _under_the_knuckles(across, np.array([-0.02, 0.075, PALM_FACE_M - 0.0305]), wrist_rot)


OBJECTS = {
    "box": lambda q: _under_the_knuckles(trimesh.creation.box([0.16, 0.05, 0.06]), np.array([-0.02, 0.07, PALM_FACE_M - 0.0305]), q),
    "cylinder": _cylinder,
    "sphere": lambda q: _under_the_knuckles(trimesh.creation.icosphere(2, radius=0.04), np.array([-0.02, 0.07, PALM_FACE_M - 0.0405]), q),
}


def _segment_depth_m(mesh: trimesh.Trimesh, angles: np.ndarray, wrist_rot: np.ndarray, side: int = 0) -> np.ndarray:
    """(15,) deepest point of each capsule of one hand, by trimesh (positive: inside)."""
    a, b, radius = hands.finger_capsules(np.tile(WRIST_POS, (2, 1)), np.tile(wrist_rot, (2, 1)), hands.angles_to_hand_rot(angles[None])[0])
    own = slice(15 * side, 15 * (side + 1))
    t = np.linspace(0.0, 1.0, 21)
    pts = a[own, None] + t[None, :, None] * (b - a)[own, None]
    inside = trimesh.proximity.signed_distance(mesh, pts.reshape(-1, 3)).reshape(15, -1)
    return (inside + radius[own, None]).max(axis=1)


def _tip_clearance_m(mesh, angles, wrist_rot, side: int = 0) -> np.ndarray:
    _, _, tips = hands.finger_forward_kinematics(
        np.tile(WRIST_POS, (2, 1)), np.tile(wrist_rot, (2, 1)), hands.angles_to_hand_rot(angles[None])[0]
    )
    own = slice(5 * side, 5 * (side + 1))
    return -trimesh.proximity.signed_distance(mesh, tips[own]) - hands.SEGMENT_RADIUS_M[hands.TIP_JOINTS[own]]


def test_own_signed_distance_agrees_with_trimesh():
    mesh = OBJECTS["sphere"](rot.identity())
    points = np.random.default_rng(0).uniform(-0.08, 0.08, (300, 3)) + mesh.centroid
    ours, _ = finger_grasp.MeshDistance(mesh)(points)
    assert np.abs(ours + trimesh.proximity.signed_distance(mesh, points)).max() < 1e-6


@pytest.mark.parametrize("name", sorted(OBJECTS))
def test_fingertips_end_on_the_surface_and_nothing_sinks_in(name):
    wrist_rot = rot.identity()
    mesh = OBJECTS[name](wrist_rot)
    grasp = finger_grasp.close_hand(mesh, WRIST_POS, wrist_rot, "L", opposition_levels=3)
    clearance = _tip_clearance_m(mesh, grasp.angles, wrist_rot)
    assert np.sum(np.abs(clearance) <= 0.005) >= 3, clearance
    assert np.all(clearance >= -0.002)
    assert _segment_depth_m(mesh, grasp.angles, wrist_rot).max() <= 0.002
    assert np.allclose(grasp.tip_clearance_m, clearance, atol=2e-4)
    assert np.all((grasp.angles >= hands.DOF_LOWER_RAD - 1e-12) & (grasp.angles <= hands.DOF_UPPER_RAD + 1e-12))
    # The squeeze presses each touching finger about squeeze_depth_m in, never less deep than contact.
    squeezed = _segment_depth_m(mesh, grasp.squeeze_angles, wrist_rot)
    deepest = squeezed.reshape(5, 3).max(axis=1)[grasp.in_contact]
    assert np.all((deepest > 0.004) & (deepest < 0.008)), deepest


def test_right_hand_mirrors_the_left():
    mirror = np.diag([1.0, -1.0, 1.0, 1.0])
    left = OBJECTS["cylinder"](rot.identity())
    right = left.copy().apply_transform(mirror)
    right.invert()  # the reflection turned the faces inside out
    g_left = finger_grasp.close_hand(left, WRIST_POS, rot.identity(), "L", opposition_levels=3)
    g_right = finger_grasp.close_hand(right, WRIST_POS * [1, -1, 1], rot.identity(), "R", opposition_levels=3)
    assert np.allclose(g_left.angles[:21], g_right.angles[21:], atol=1e-6)


def test_squeezed_grip_holds_a_vertical_cylinder_for_three_seconds():
    # The wrist turned so that the palm faces sideways and the cylinder stands upright: only
    # friction from the squeeze holds it (the contact pose alone lets it fall).
    wrist_rot = rot.from_axis_angle(np.array([0.0, -np.pi / 2, 0.0]))
    mesh = _cylinder(wrist_rot)
    assert np.allclose(mesh.bounding_box.extents[2], 0.2)
    grasp = finger_grasp.close_hand(mesh, WRIST_POS, wrist_rot, "L", opposition_levels=3)
    path = sim_hands.simulate_hold("L", WRIST_POS, wrist_rot, mesh, 0.3, grasp.angles, grasp.squeeze_angles, 3.0)
    assert np.linalg.norm(path[-1] - path[0]) < 0.02
    assert np.linalg.norm(path - path[0], axis=1).max() < 0.02
    loose = sim_hands.simulate_hold("L", WRIST_POS, wrist_rot, mesh, 0.3, grasp.angles, grasp.angles, 1.0)
    assert loose[0, 2] - loose[-1, 2] > 0.5
