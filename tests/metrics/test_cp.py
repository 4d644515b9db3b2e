import numpy as np
import pytest
import trimesh

from metrics import cp
from tests.metrics.metrics_helpers import standing
from zerohoi_env import rotations as rot


def two_frame_hands(left, right):
    j = standing(2)
    j[:, 22] = left
    j[:, 23] = right
    return j


def test_vertex_rule_threshold_is_strict_at_five_centimetres():
    vertex = np.array([0.3, 0.2, 1.0])
    far = vertex + [1.0, 0.0, 0.0]
    j = two_frame_hands([vertex + [0.049, 0, 0], vertex + [0.0, 0.051, 0.0]], far)
    verts = np.tile(vertex, (2, 1, 1))
    np.testing.assert_allclose(cp.hand_vertex_distance(j, verts), [[0.049, 1.0], [0.051, 1.0]], atol=1e-12)
    assert cp.contact_percentage(j, verts) == pytest.approx(50.0)
    # either hand counts
    j[1, 23] = vertex - [0.0, 0.0, 0.049]
    assert cp.contact_percentage(j, verts) == pytest.approx(100.0)


def test_point_above_face_centre_far_from_vertices():
    box = trimesh.creation.box(extents=(1.0, 1.0, 1.0))  # 8 vertices, 0.707 m from the face centre
    pos = np.array([[2.0, 0.0, 0.5], [2.0, 0.0, 0.5]])
    q = rot.identity((2,))
    above_top = pos[0] + [0.0, 0.0, 0.51]
    j = two_frame_hands(above_top, above_top)
    verts = np.tile(box.vertices + pos[0], (2, 1, 1))
    assert cp.contact_percentage(j, verts) == 0.0
    assert cp.contact_percentage_surface(j, box, pos, q) == 100.0
    np.testing.assert_allclose(cp.hand_surface_signed_distance(j, box, pos, q), 0.01, atol=1e-12)


def test_posed_vertices_agree_with_world_vertices_under_rotation():
    rng = np.random.default_rng(3)
    mesh = trimesh.creation.icosphere(subdivisions=2, radius=0.2)
    num = 20
    pos = rng.normal(size=(num, 3))
    q = rot.normalize(rng.normal(size=(num, 4)))
    j = standing(num)
    j[:, 22] = pos + rng.normal(scale=0.15, size=(num, 3))
    j[:, 23] = pos + rng.normal(scale=0.3, size=(num, 3))
    world = np.einsum("tij,vj->tvi", rot.to_matrix(q), mesh.vertices) + pos[:, None]
    np.testing.assert_allclose(cp.hand_vertex_distance_posed(j, mesh.vertices, pos, q), cp.hand_vertex_distance(j, world), atol=1e-12)


def test_surface_variant_counts_a_hand_inside_the_object():
    box = trimesh.creation.box(extents=(0.4, 0.4, 0.4))
    pos, q = np.zeros((2, 3)), rot.identity((2,))
    j = two_frame_hands([0.0, 0.0, 0.0], [5.0, 0.0, 0.0])  # left hand at the centre, 20 cm deep
    np.testing.assert_allclose(cp.hand_surface_signed_distance(j, box, pos, q)[:, 0], -0.2, atol=1e-12)
    assert cp.contact_percentage_surface(j, box, pos, q) == 100.0


@pytest.mark.parametrize(
    "verts, word",
    [
        (np.zeros((3, 5, 3)), "object_vertices"),  # wrong number of frames
        (np.zeros((2, 0, 3)), "empty"),
        (np.full((2, 5, 3), np.nan), "object_vertices"),
        (np.zeros((2, 5)), "object_vertices"),
    ],
)
def test_bad_vertices_raise_value_error(verts, word):
    with pytest.raises(ValueError, match=word):
        cp.contact_percentage(standing(2), verts)


def test_bad_mesh_and_pose_raise_value_error():
    j = standing(2)
    with pytest.raises(ValueError, match="object_mesh"):
        cp.contact_percentage_surface(j, trimesh.Trimesh(), np.zeros((2, 3)), rot.identity((2,)))
    with pytest.raises(ValueError, match="object_rot"):
        cp.contact_percentage_surface(j, trimesh.creation.box(), np.zeros((2, 3)), np.zeros((2, 4)))
    with pytest.raises(ValueError, match="threshold_m"):
        cp.contact_percentage(j, np.zeros((2, 4, 3)), threshold_m=-1.0)


def test_posed_percentage_equals_world_percentage():
    mesh = trimesh.creation.icosphere(subdivisions=1, radius=0.1)
    pos = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 1.0], [5.0, 0.0, 0.0]])
    q = rot.identity((3,))
    j = standing(3)
    j[:, 22] = [0.0, 0.0, 1.14]
    world = np.einsum("tij,vj->tvi", rot.to_matrix(q), mesh.vertices) + pos[:, None]
    assert cp.contact_percentage_posed(j, mesh.vertices, pos, q) == cp.contact_percentage(j, world) == pytest.approx(200 / 3)
