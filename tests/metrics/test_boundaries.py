"""Metrics at their exact boundaries: CP at exactly 5 cm in every variant, IV as exact voxel counts.

The coordinates are chosen so that the floating-point distance *is* the threshold (asserted
first), so a strict ``<`` turned into ``<=`` changes the answer.
"""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from metrics import cp, iv, scoring, sdf
from tests.metrics.metrics_helpers import standing
from tests.metrics.test_iv import BOX, BOX_HALF, PITCH, left_hand_aabbs, zero_pose
from zerohoi_env import rotations as rot
from zerohoi_env.motion import HOIMotion

T = cp.CONTACT_THRESHOLD_M
JUST_INSIDE = np.nextafter(T, 0.0)
FAR = [5.0, 0.0, 0.0]


def hands_at(*left_x: float) -> np.ndarray:
    """(T, 24, 3) standing joints with the left hand point at (x, 0, 0) in frame t, the right far."""
    j = standing(len(left_x))
    j[:, 22] = [[x, 0.0, 0.0] for x in left_x]
    j[:, 23] = FAR
    return j


def slab() -> trimesh.Trimesh:
    """A 0.5 m cube whose +x face is the plane x = 0 (exactly); a vertex at the origin."""
    mesh = trimesh.creation.box(extents=(0.5, 0.5, 0.5))
    mesh.apply_translation((-0.25, 0.0, 0.0))
    assert mesh.vertices[:, 0].max() == 0.0 and any(np.all(mesh.vertices == [0.0, 0.25, 0.25], axis=1))
    return mesh


def test_threshold_is_five_centimetres():
    assert T == 0.05 and scoring.ScoreConfig().contact_threshold_m == 0.05


def test_contact_frames_is_strict():
    d = np.array([[T, 1.0], [1.0, T], [JUST_INSIDE, 1.0], [1.0, JUST_INSIDE]])
    np.testing.assert_array_equal(cp.contact_frames(d), [False, False, True, True])
    np.testing.assert_array_equal(cp.contact_frames(d, threshold_m=JUST_INSIDE), [False, False, False, False])


def test_vertex_rule_at_exactly_five_centimetres():
    j = hands_at(T, JUST_INSIDE)
    verts = np.zeros((2, 1, 3))  # one vertex at the origin
    np.testing.assert_array_equal(cp.hand_vertex_distance(j, verts)[:, 0], [T, JUST_INSIDE])
    assert cp.contact_percentage(j, verts) == 50.0
    assert cp.contact_percentage(hands_at(T, T), verts) == 0.0
    # the right hand counts too
    j = hands_at(1.0, 1.0)
    j[:, 23] = [[0.0, -T, 0.0], [0.0, 0.0, -JUST_INSIDE]]
    assert cp.contact_percentage(j, verts) == 50.0


def test_posed_vertex_rule_at_exactly_five_centimetres():
    pos, q = np.zeros((2, 3)), rot.identity((2,))
    vertex = np.zeros((1, 3))
    j = hands_at(T, JUST_INSIDE)
    np.testing.assert_array_equal(cp.hand_vertex_distance_posed(j, vertex, pos, q)[:, 0], [T, JUST_INSIDE])
    assert cp.contact_percentage_posed(j, vertex, pos, q) == 50.0
    assert cp.contact_percentage_posed(hands_at(T, T, T), vertex, np.zeros((3, 3)), rot.identity((3,))) == 0.0


def test_surface_rule_at_exactly_five_centimetres():
    mesh, pos, q = slab(), np.zeros((2, 3)), rot.identity((2,))
    j = hands_at(T, JUST_INSIDE)
    np.testing.assert_array_equal(cp.hand_surface_signed_distance(j, mesh, pos, q)[:, 0], [T, JUST_INSIDE])
    assert cp.contact_percentage_surface(j, mesh, pos, q) == 50.0
    assert cp.contact_percentage_surface(hands_at(T, T), mesh, pos, q) == 0.0
    # inside the object (negative distance) is contact
    assert cp.contact_percentage_surface(hands_at(-0.1, T), mesh, pos, q) == 50.0


def pyramid() -> trimesh.Trimesh:
    """Apex at the origin, base at x = -0.3: the nearest point of the object to (x > 0, 0, 0) is
    the apex, a vertex and a surface point at once."""
    base = [[-0.3, y, z] for y in (-0.2, 0.2) for z in (-0.2, 0.2)]
    return trimesh.Trimesh(vertices=[[0.0, 0.0, 0.0], *base]).convex_hull


def test_scored_cp_and_cp_surface_at_exactly_five_centimetres():
    mesh = pyramid()
    frames = 4
    j = hands_at(T, T, JUST_INSIDE, T)  # one frame in four is in contact under both rules
    m = HOIMotion(30.0, joints=j, object_pos=np.zeros((frames, 3)), object_rot=rot.identity((frames,)))
    scores, _ = scoring.score_with_frames(m, mesh)
    assert scores["CP"] == 25.0
    assert scores["CP_surface"] == 25.0


# --------------------------------------------------------------------------------------------- IV


def brute_force_voxel_count(centre: np.ndarray, aabbs) -> int:
    """Surface voxel centres of BOX (trimesh's voxelisation, translated to ``centre``) inside the
    union of axis-aligned boxes, counted point by point."""
    points = BOX.voxelized(PITCH).points + centre
    inside = np.zeros(len(points), dtype=bool)
    for lo, hi in aabbs:
        inside |= np.all((points >= lo - 1e-12) & (points <= hi + 1e-12), axis=1)
    return int(inside.sum())


@pytest.mark.parametrize("depth", [0.005, 0.01, 0.02])
def test_iv_is_the_exact_voxel_count_and_max_differs_from_mean(depth):
    palm, fingers = left_hand_aabbs()
    bottom = min(palm[0][2], fingers[0][2])
    sunk = np.array([-0.08, 0.78, bottom + depth - BOX_HALF[2]])
    apart = sunk - [0.0, 0.0, 0.5]  # frame 1: the box well below the hand
    count = brute_force_voxel_count(sunk, (palm, fingers))
    assert count > 0 and brute_force_voxel_count(apart, (palm, fingers)) == 0
    voxel_cm3 = PITCH**3 * 1e6  # 0.125 cm^3
    m = zero_pose(object_pos=np.stack([sunk, apart]), object_rot=rot.identity((2,)))
    per_frame = iv.iv_per_frame_cm3(m, BOX, hand_model="v1")
    np.testing.assert_allclose(per_frame, [count * voxel_cm3, 0.0], rtol=1e-12, atol=0)
    assert iv.interpenetration_volume(m, BOX, hand_model="v1") == pytest.approx(count * voxel_cm3 / 2, rel=1e-12)
    assert iv.interpenetration_volume_max(m, BOX, hand_model="v1") == pytest.approx(count * voxel_cm3, rel=1e-12)


def test_hand_vertex_distance_over_several_chunks():
    rng = np.random.default_rng(0)
    frames = 150  # more than two chunks of 64 frames, and more frames than joints
    j = standing(frames)
    j[:, 22] = rng.normal(size=(frames, 3))
    j[:, 23] = rng.normal(size=(frames, 3))
    verts = rng.normal(size=(frames, 5, 3))
    brute = np.array([[np.linalg.norm(verts[t] - j[t, h], axis=1).min() for h in (22, 23)] for t in range(frames)])
    np.testing.assert_allclose(cp.hand_vertex_distance(j, verts), brute, rtol=1e-12)
    np.testing.assert_allclose(cp.hand_vertex_distance(j, verts, chunk_frames=7), brute, rtol=1e-12)


def test_config_errors_name_their_field():
    with pytest.raises(ValueError, match="^contact_threshold_m must be"):
        scoring.ScoreConfig(contact_threshold_m=0.0)
    with pytest.raises(ValueError, match="^spacing_m must be"):
        sdf.SDFGridConfig(spacing_m=-1.0)
