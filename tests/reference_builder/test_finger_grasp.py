"""Finger closure: fingertips end on the surface, nothing sinks in, and the squeeze holds in MuJoCo.

Every check uses trimesh's signed distance (positive inside), independent of the closure's own."""

import numpy as np
import pytest
import trimesh

from metrics.sdf import closest_on_triangles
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


def _segment_depth_m(
    mesh: trimesh.Trimesh, angles: np.ndarray, wrist_rot: np.ndarray, side: int = 0, wrist_pos: np.ndarray = WRIST_POS
) -> np.ndarray:
    """(15,) deepest point of each capsule of one hand, by trimesh (positive: inside)."""
    a, b, radius = hands.finger_capsules(np.tile(wrist_pos, (2, 1)), np.tile(wrist_rot, (2, 1)), hands.angles_to_hand_rot(angles[None])[0])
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


def _winding_number(p, a, b, c):
    """Generalised winding number (Jacobson et al. 2013): 1 inside a closed mesh, 0 outside."""
    ra, rb, rc = a - p, b - p, c - p
    la, lb, lc = (np.linalg.norm(r, axis=-1) for r in (ra, rb, rc))
    det = np.sum(ra * np.cross(rb, rc), axis=-1)
    den = la * lb * lc + np.sum(ra * rb, -1) * lc + np.sum(rb * rc, -1) * la + np.sum(rc * ra, -1) * lb
    return np.sum(2.0 * np.arctan2(det, den), axis=-1) / (4.0 * np.pi)


class _BruteDistance:
    """The oracle: every point against every triangle, the sign from the winding number (what
    MeshDistance computed before its hierarchy and its pseudo-normals)."""

    def __init__(self, mesh):
        tri = np.asarray(mesh.triangles, dtype=np.float64)
        self.a, self.b, self.c = tri[:, 0], tri[:, 1], tri[:, 2]
        self.rest = 0.0

    def winding(self, points):
        p = np.asarray(points, dtype=np.float64)[:, None]
        return _winding_number(p, self.a[None], self.b[None], self.c[None]) + self.rest

    def __call__(self, points):
        p = np.asarray(points, dtype=np.float64)[:, None]
        closest, _ = closest_on_triangles(p, self.a[None], self.b[None], self.c[None])
        dist2 = np.sum((p - closest) ** 2, axis=-1)
        best = np.argmin(dist2, axis=1)
        rows = np.arange(len(best))
        return np.where(self.winding(points) > 0.5, -1.0, 1.0) * np.sqrt(dist2[rows, best]), closest[rows, best]

    outward_normal = finger_grasp.MeshDistance.outward_normal


class _BruteLocalDistance(_BruteDistance):
    def __init__(self, mesh, center, radius_m):
        super().__init__(mesh)
        center = np.asarray(center, dtype=np.float64)
        near = np.linalg.norm(closest_on_triangles(center[None, None], self.a[None], self.b[None], self.c[None])[0][0] - center, axis=-1)
        far = near > radius_m
        self.rest = float(_winding_number(center[None, None], self.a[None, far], self.b[None, far], self.c[None, far])[0])
        self.a, self.b, self.c = self.a[~far], self.b[~far], self.c[~far]


def _l_prism() -> trimesh.Trimesh:
    outline = np.array([[0, 0], [0.12, 0], [0.12, 0.04], [0.04, 0.04], [0.04, 0.1], [0, 0.1]])
    return trimesh.creation.extrude_triangulation(outline, np.array([[0, 1, 2], [0, 2, 3], [0, 3, 4], [0, 4, 5]]), 0.05)


def _remeshed_box() -> trimesh.Trimesh:
    box = trimesh.creation.box([0.2, 0.15, 0.1])
    return trimesh.Trimesh(*trimesh.remesh.subdivide_to_size(box.vertices, box.faces, max_edge=0.01))


SHAPES = {
    "box": lambda: trimesh.creation.box([0.16, 0.05, 0.06]),
    "cylinder": lambda: trimesh.creation.cylinder(radius=0.03, height=0.2, sections=32),
    "sphere": lambda: trimesh.creation.icosphere(3, radius=0.05),
    "torus": lambda: trimesh.creation.torus(0.06, 0.02),
    "l_prism": _l_prism,
    "remeshed_box": _remeshed_box,
}


def _near_and_far_points(mesh: trimesh.Trimesh, num: int = 300) -> np.ndarray:
    """Points within 1e-5..1e-2 of the surface on both sides, on the vertices, and in a box around the mesh."""
    rng = np.random.default_rng(1)
    surface, face = trimesh.sample.sample_surface(mesh, num, seed=2)
    offset = rng.choice([-1.0, 1.0], num) * 10.0 ** rng.uniform(-5, -2, num)
    near = surface + offset[:, None] * mesh.face_normals[face]
    far = rng.uniform(mesh.bounds[0] - 0.1, mesh.bounds[1] + 0.1, (num, 3))
    return np.concatenate([near, mesh.vertices[:50] + rng.normal(scale=0.003, size=(min(50, len(mesh.vertices)), 3)), far])


@pytest.mark.parametrize("name", sorted(SHAPES))
def test_hierarchy_gives_the_brute_force_distances_closest_points_and_signs(name):
    mesh = SHAPES[name]()
    points = _near_and_far_points(mesh)
    fast, brute = finger_grasp.MeshDistance(mesh), _BruteDistance(mesh)
    sd, closest = fast(points)
    sd_ref, closest_ref = brute(points)
    assert np.abs(sd - sd_ref).max() <= 1e-12
    assert np.all(np.sign(sd) == np.sign(sd_ref))
    assert np.abs(closest - closest_ref).max() <= 1e-12  # ties go to the lowest triangle index in both


def test_local_hierarchy_gives_the_brute_force_answers():
    mesh = _remeshed_box()
    center = np.array([0.1, 0.02, 0.0])
    fast, brute = finger_grasp.LocalMeshDistance(mesh, center, 0.12), _BruteLocalDistance(mesh, center, 0.12)
    assert fast.kept == len(brute.a) < len(mesh.faces) and brute.rest != 0.0
    points = center + np.random.default_rng(3).uniform(-0.06, 0.06, (400, 3))
    sd, closest = fast(points)
    sd_ref, closest_ref = brute(points)
    assert np.abs(sd - sd_ref).max() <= 1e-12 and np.abs(closest - closest_ref).max() <= 1e-12
    # and the whole mesh's answers: every nearest triangle is kept, its sign from the whole mesh
    sd_all, _ = _BruteDistance(mesh)(points)
    assert np.abs(sd - sd_all).max() <= 1e-12


@pytest.mark.parametrize("name", ["box", "sphere"])
def test_close_hand_gives_the_brute_force_grasp(name):
    wrist_rot = rot.identity()
    mesh = OBJECTS[name](wrist_rot)
    fast = finger_grasp.close_hand(mesh, WRIST_POS, wrist_rot, "L", opposition_levels=3)
    brute = finger_grasp.close_hand(mesh, WRIST_POS, wrist_rot, "L", opposition_levels=3, distance=_BruteDistance(mesh))
    assert np.abs(fast.angles - brute.angles).max() <= 1e-9
    assert np.abs(fast.squeeze_angles - brute.squeeze_angles).max() <= 1e-9
    # The hand's local view (grasp_reference's) of a long pole: a radius that drops its far ends
    # but keeps every triangle a finger can be nearest to gives the whole mesh's grasp.
    pole = _under_the_knuckles(
        trimesh.creation.cylinder(radius=0.03, height=1.5, sections=24), np.array([-0.02, 0.07, PALM_FACE_M - 0.031]), wrist_rot
    )
    local = finger_grasp.LocalMeshDistance(pole, WRIST_POS, 0.3)
    assert local.kept < len(pole.faces)
    fast = finger_grasp.close_hand(pole, WRIST_POS, wrist_rot, "L", opposition_levels=3, distance=local)
    brute = finger_grasp.close_hand(pole, WRIST_POS, wrist_rot, "L", opposition_levels=3, distance=_BruteDistance(pole))
    assert np.abs(fast.angles - brute.angles).max() <= 1e-9


def test_an_inside_out_mesh_is_refused():
    inverted = trimesh.creation.box([0.1, 0.1, 0.1])
    inverted.invert()
    with pytest.raises(ValueError, match="faces point inwards"):
        finger_grasp.MeshDistance(inverted)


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
    assert right.volume > 0  # trimesh re-winds the faces of a reflected mesh: still outward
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


def _handle(radius_m: float) -> trimesh.Trimesh:
    """A handle across the left palm where the grasp heuristic puts one (``grasp.POWER_HANDLE_Y_M`` from
    the wrist along the fingers), resting on the palm face."""
    from reference_builder import grasp

    bar = trimesh.creation.cylinder(radius=radius_m, height=0.2, sections=48)
    bar.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [0, 1, 0]))
    centre = np.array([hands.PALM_BOX_CENTER_LEFT_M[0], grasp.POWER_HANDLE_Y_M, PALM_FACE_M - radius_m - 0.0005])
    return _under_the_knuckles(bar, centre, rot.identity())


def _segment_clearance_m(mesh, angles) -> np.ndarray:
    """(5, 3) each phalanx's least clearance to the mesh (trimesh; positive outside)."""
    return -_segment_depth_m(mesh, angles, rot.identity()).reshape(5, 3)


def test_a_wrapping_closure_lays_every_phalanx_on_a_handle():
    """Closed joint by joint, proximal first, the four fingers wrap a 36 mm handle with all three
    phalanges (each within 5 mm of it, none more than 2 mm in); closed together, the fingertips
    land on it first and the middle phalanges stay more than 5 mm off (a fingertip grasp)."""
    mesh = _handle(0.018)
    wrapped = finger_grasp.close_hand(mesh, WRIST_POS, rot.identity(), "L", opposition_levels=3, wrap=True)
    coupled = finger_grasp.close_hand(mesh, WRIST_POS, rot.identity(), "L", opposition_levels=3)
    wrap_clear, coupled_clear = _segment_clearance_m(mesh, wrapped.angles), _segment_clearance_m(mesh, coupled.angles)
    assert np.all(wrap_clear[:4] <= 0.005) and np.all(wrap_clear >= -0.002), wrap_clear
    assert np.all(coupled_clear[:4, 1] > 0.005), coupled_clear
    assert np.all(np.abs(coupled_clear[:4, 2]) <= 0.005)
    assert np.all((wrapped.angles >= hands.DOF_LOWER_RAD - 1e-12) & (wrapped.angles <= hands.DOF_UPPER_RAD + 1e-12))


def test_a_thumb_that_every_opposition_buries_starts_from_a_clear_pose():
    """GuitarPlay's fretting hand, palm behind the neck (key frame 45 of the shipped drive): the
    open hand's thumb is 15-20 mm inside the guitar at every opposition level, so it closes from
    the nearest clear CMC pose instead and ends on the surface, not in it (trimesh's distance)."""
    from zerohoi_env.tasks import TaskBundle

    b = TaskBundle.load("GuitarPlay")
    t, wrist = 45, hands.WRIST_BODIES[0]
    pose = np.eye(4)
    pose[:3, :3], pose[:3, 3] = rot.to_matrix(b.reference.object_rot[t]), b.reference.object_pos[t]
    guitar = b.object_mesh.copy().apply_transform(pose)
    wrist_pos, wrist_rot = b.drive.joints[t, wrist], b.drive.global_rot[t, wrist]

    def thumb_depth_m(angles):
        return float(_segment_depth_m(guitar, angles, wrist_rot, wrist_pos=wrist_pos)[12:15].max())

    assert thumb_depth_m(np.zeros(hands.NUM_FINGER_DOFS)) > 0.01  # the open hand's thumb is in the neck
    g = finger_grasp.close_hand(guitar, wrist_pos, wrist_rot, "L")
    assert thumb_depth_m(g.angles) <= 0.002
    assert np.all((g.angles >= hands.DOF_LOWER_RAD - 1e-12) & (g.angles <= hands.DOF_UPPER_RAD + 1e-12))
