"""IV@zerohoi-hand-v2: object surface voxels inside the articulated hands (palm box + 15 finger capsules).

The lattice-accelerated count (:func:`metrics.iv.voxels_in_articulated_hands_per_frame`) is checked
against the inside test of :func:`zerohoi_env.hands.points_in_hands` applied to every voxel centre
of every frame (no candidate selection), and against trimesh's ray-based ``contains`` on closed
capsule meshes of the posed hand (the ObMan rule, :func:`metrics.iv.intersection_volume_cm3`).
"""

import numpy as np
import pytest
import trimesh

import metrics
from metrics import iv
from zerohoi_env import hands
from zerohoi_env import rotations as rot
from zerohoi_env.motion import HOIMotion
from zerohoi_env.skeleton import L_HAND, L_WRIST, R_HAND, rest_pose

PITCH = 0.005
BOX_HALF = np.array([0.08, 0.12, 0.05])
BOX = trimesh.creation.box(extents=2 * BOX_HALF)
FLEX = hands.DOF_KIND == "flex"
FIST = hands.angles_to_hand_rot(np.where(FLEX, 0.9 * hands.DOF_UPPER_RAD, 0.0)[None])[0]  # every flexion at 90 % of its limit
FLAT = rot.identity((hands.NUM_FINGER_JOINTS,))  # identity: the flat hand of the T-pose


def zero_pose(num=2, **kw):
    root, local = rest_pose(num)
    return HOIMotion(30.0, root_pos=root, local_rot=local, **kw)


def brute_force_counts(motion, mesh, hand_rot=None):
    """(T,) surface voxel centres of ``mesh`` posed by the motion inside either hand, every voxel tested."""
    voxels = iv.object_voxels(mesh, PITCH)
    wrist_pos, wrist_rot = iv.wrist_poses(motion)
    hand_rot = motion.hand_rot_or_relaxed if hand_rot is None else hand_rot
    return hands.points_in_hands(motion.object_vertices(voxels), wrist_pos, wrist_rot, hand_rot).sum(axis=1)


def box_under_left_hand(top_below_wrist_m, num=2):
    """BOX under the left hand of the zero pose (covering it), its top face ``top_below_wrist_m``
    below the wrist, offset off the voxel grid's symmetry by a few tenths of a millimetre."""
    wrist = zero_pose().joints[0, L_WRIST]
    centre = wrist + np.array([0.0003, 0.0797, -top_below_wrist_m - BOX_HALF[2]])
    return np.tile(centre, (num, 1)), rot.identity((num,))


def left_hand_mesh(motion, frame):
    """A closed mesh of the left articulated hand in one frame: finger capsules and palm box, unioned
    (polygonal capsules, at most 0.5 % of the radius inside the true ones)."""
    wrist_pos, wrist_rot = iv.wrist_poses(motion)
    a, b, radius = hands.finger_capsules(wrist_pos[frame], wrist_rot[frame], motion.hand_rot_or_relaxed[frame])
    centers, rotations, half = hands.palm_boxes(wrist_pos[frame][None], wrist_rot[frame][None])
    parts = []
    for k in range(hands.JOINTS_PER_HAND):
        axis = b[k] - a[k]
        capsule = trimesh.creation.capsule(height=float(np.linalg.norm(axis)), radius=float(radius[k]), count=[32, 32])
        capsule = trimesh.convex.convex_hull(capsule.vertices)  # closed for every size (the capsule is convex)
        transform = trimesh.geometry.align_vectors([0.0, 0.0, 1.0], axis / np.linalg.norm(axis))
        transform[:3, 3] = (a[k] + b[k]) / 2
        capsule.apply_transform(transform)
        parts.append(capsule)
    transform = np.eye(4)
    transform[:3, :3], transform[:3, 3] = rotations[0, 0], centers[0, 0]
    parts.append(trimesh.creation.box(extents=2 * half[0], transform=transform))
    return trimesh.boolean.union(parts, engine="manifold")


def test_lattice_count_equals_points_in_hands_on_every_voxel_for_random_poses_and_fingers(monkeypatch):
    rng = np.random.default_rng(11)
    num = 16
    root, local = rest_pose(num)
    local[:, 1:] = rot.normalize(local[:, 1:] + rng.normal(scale=0.3, size=local[:, 1:].shape))
    angles = rng.uniform(hands.DOF_LOWER_RAD, hands.DOF_UPPER_RAD, size=(num, hands.NUM_FINGER_DOFS))
    m = HOIMotion(30.0, root_pos=root, local_rot=local, hand_rot=hands.angles_to_hand_rot(angles))
    hand = m.joints[np.arange(num), np.where(np.arange(num) % 2 == 0, L_HAND, R_HAND)]  # near the left hand, then the right
    m = m.replace(object_pos=hand + rng.normal(scale=0.04, size=(num, 3)), object_rot=rot.normalize(rng.normal(size=(num, 4))))
    mesh = trimesh.creation.icosphere(subdivisions=2, radius=0.08)
    brute = brute_force_counts(m, mesh)
    voxels = iv.object_voxels(mesh, PITCH)
    wrist_pos, wrist_rot = iv.wrist_poses(m)
    assert np.count_nonzero(brute) >= num // 2 and np.count_nonzero(brute == 0) >= 1
    for block in (1, 2, 3, 8):
        counts = iv.voxels_in_articulated_hands_per_frame(
            voxels, wrist_pos, wrist_rot, m.hand_rot, m.object_pos, m.object_rot, PITCH, block
        )
        np.testing.assert_array_equal(counts, brute)
    np.testing.assert_allclose(iv.iv_per_frame_cm3(m, mesh), brute * PITCH**3 * 1e6, rtol=1e-12)
    monkeypatch.setattr(iv, "CHUNK_FRAMES", 5)  # the frames posed 5 at a time: each frame still counts its own voxels
    np.testing.assert_allclose(iv.iv_per_frame_cm3(m, mesh), brute * PITCH**3 * 1e6, rtol=1e-12)


def test_relaxed_fingertips_through_a_box_face_count_exactly_and_match_the_obman_rule():
    # The relaxed fingers curl 6.7 cm below the wrist; the palm face is 2.4 cm below it. A box
    # whose top lies 6 cm below the wrist meets the fingertips only.
    pos, q = box_under_left_hand(0.060)
    m = zero_pose(object_pos=pos, object_rot=q)
    per_frame = iv.iv_per_frame_cm3(m, BOX)
    brute = brute_force_counts(m, BOX)
    assert brute[0] >= 10
    np.testing.assert_allclose(per_frame, brute * PITCH**3 * 1e6, rtol=1e-12)
    assert iv.iv_per_frame_cm3(m, BOX, hand_model="v1")[0] == 0.0  # the rigid boxes stop 1.9 cm below the wrist
    # The ObMan rule on world meshes: a smaller box with the same top face under the fingertips,
    # voxelised where it stands (its own voxel grid), and closed capsule meshes of the hand.
    small = trimesh.creation.box(extents=(0.12, 0.10, 0.03))
    small.apply_translation(pos[0] + [0.0, 0.04, BOX_HALF[2] - 0.015])
    points = small.voxelized(PITCH).points
    wrist_pos, wrist_rot = iv.wrist_poses(m)
    inside = hands.points_in_hands(points[None], wrist_pos[:1], wrist_rot[:1], m.hand_rot_or_relaxed[:1])[0]
    obman = iv.intersection_volume_cm3(left_hand_mesh(m, 0), small)
    assert inside.sum() >= 10
    assert abs(obman - inside.sum() * PITCH**3 * 1e6) <= PITCH**3 * 1e6  # polygonal capsules: at most a voxel at the rim


def test_fist_and_open_hand_differ_in_v2_and_agree_in_v1():
    # The box top 1.7 cm below the wrist: the palm (face at 2.4 cm) and the flat fingers (undersides
    # at 2.2 cm) are in it, and the v1 palm box (bottom at 1.9 cm) too.
    pos, q = box_under_left_hand(0.017)
    values = {}
    for name, fingers in (("open", FLAT), ("fist", FIST)):
        m = zero_pose(object_pos=pos, object_rot=q, hand_rot=np.tile(fingers, (2, 1, 1)))
        v2 = iv.iv_per_frame_cm3(m, BOX)
        np.testing.assert_allclose(v2, brute_force_counts(m, BOX) * PITCH**3 * 1e6, rtol=1e-12)
        values[name] = (v2[0], iv.iv_per_frame_cm3(m, BOX, hand_model="v1")[0])
    (open_v2, open_v1), (fist_v2, fist_v1) = values["open"], values["fist"]
    assert open_v1 == fist_v1 > 0.0
    assert open_v2 > 0.0 and fist_v2 > 0.0 and abs(open_v2 - fist_v2) >= 5.0  # cm^3: the flat fingers lie in the top face


def test_motion_without_hand_rot_is_scored_with_the_relaxed_hand():
    pos, q = box_under_left_hand(0.040)
    bare = zero_pose(object_pos=pos, object_rot=q)
    relaxed = bare.replace(hand_rot=hands.relaxed_hand_rot(2))
    flat = bare.replace(hand_rot=np.tile(FLAT, (2, 1, 1)))
    assert bare.hand_rot is None
    np.testing.assert_array_equal(iv.iv_per_frame_cm3(bare, BOX), iv.iv_per_frame_cm3(relaxed, BOX))
    assert iv.interpenetration_volume(bare, BOX) > 0.0 == iv.interpenetration_volume(flat, BOX)  # flat fingers stay above the box
    # a joints-only motion: the palm posed from elbow, wrist and hand joints (the zero pose's
    # rotations exactly), the relaxed fingers
    joints_only = HOIMotion(30.0, joints=bare.joints, object_pos=pos, object_rot=q)
    np.testing.assert_allclose(iv.iv_per_frame_cm3(joints_only, BOX), iv.iv_per_frame_cm3(bare, BOX), rtol=1e-12)


def test_a_voxel_inside_several_primitives_counts_once():
    # The palm box and the knuckle capsules overlap; the solid box through the whole hand counts
    # each of its voxels once, so the count equals the brute-force union, below the sum over primitives.
    pos, q = box_under_left_hand(-0.02)  # top face 2 cm above the wrist: the hand is inside the box
    m = zero_pose(object_pos=pos, object_rot=q, hand_rot=np.tile(FIST, (2, 1, 1)))
    solid = iv.object_voxels(BOX, PITCH, filled=True)
    wrist_pos, wrist_rot = iv.wrist_poses(m)
    counts = iv.voxels_in_articulated_hands_per_frame(solid, wrist_pos, wrist_rot, m.hand_rot, pos, q, PITCH)
    world = m.object_vertices(solid)
    np.testing.assert_array_equal(counts, hands.points_in_hands(world, wrist_pos, wrist_rot, m.hand_rot).sum(axis=1))
    a, b, radius = hands.finger_capsules(wrist_pos, wrist_rot, m.hand_rot)
    per_primitive = 0
    for k in range(15):  # the left hand's capsules and palm one at a time
        ap, ab = world[0] - a[0, k], b[0, k] - a[0, k]
        u = np.clip(ap @ ab / (ab @ ab), 0.0, 1.0)
        per_primitive += int(np.sum(np.linalg.norm(ap - u[:, None] * ab, axis=1) <= radius[k]))
    centers, rotations, half = hands.palm_boxes(wrist_pos, wrist_rot)
    per_primitive += int(np.sum(np.all(np.abs((world[0] - centers[0, 0]) @ rotations[0, 0]) <= half[0], axis=1)))
    assert counts[0] < per_primitive
    # the solid count approaches the true volume of hand ∩ box (here the whole left hand):
    volume = iv.intersection_volume_exact_cm3(left_hand_mesh(m, 0), BOX.copy().apply_translation(pos[0]))
    assert counts[0] * PITCH**3 * 1e6 == pytest.approx(volume, rel=0.03)


def test_score_reports_v2_as_iv_and_v1_beside_it():
    pos, q = box_under_left_hand(0.017)
    m = zero_pose(object_pos=pos, object_rot=q)
    result = metrics.score(m, BOX)
    assert result["IV"]["definition"] == "IV@zerohoi-hand-v2" and result["IV_max"]["definition"] == "IV_max@zerohoi-hand-v2"
    assert result["IV_v1"]["definition"] == "IV@zerohoi-hand-v1" and result["IV_max_v1"]["definition"] == "IV_max@zerohoi-hand-v1"
    assert result["IV"]["value"] == pytest.approx(iv.interpenetration_volume(m, BOX, hand_model="v2"), rel=1e-12)
    assert result["IV_max"]["value"] == pytest.approx(iv.interpenetration_volume_max(m, BOX), rel=1e-12)
    assert result["IV_v1"]["value"] == pytest.approx(iv.interpenetration_volume(m, BOX, hand_model="v1"), rel=1e-12)
    assert result["IV_max_v1"]["value"] == pytest.approx(iv.interpenetration_volume_max(m, BOX, hand_model="v1"), rel=1e-12)
    assert result["IV"]["value"] != result["IV_v1"]["value"]
    _, frames = metrics.score_with_frames(m, BOX)
    np.testing.assert_allclose(frames["IV_cm3"], brute_force_counts(m, BOX) * PITCH**3 * 1e6, rtol=1e-12)
    assert set(metrics.METRIC_DESCRIPTIONS) == set(metrics.METRIC_INFO)


def test_empty_object_and_bad_hand_model():
    m = zero_pose()
    wrist_pos, wrist_rot = iv.wrist_poses(m)
    counts = iv.voxels_in_articulated_hands_per_frame(
        np.zeros((0, 3)), wrist_pos, wrist_rot, m.hand_rot_or_relaxed, np.zeros((2, 3)), rot.identity((2,))
    )
    np.testing.assert_array_equal(counts, [0, 0])
    pos, q = box_under_left_hand(0.017)
    with pytest.raises(ValueError, match="hand_model"):
        iv.iv_per_frame_cm3(zero_pose(object_pos=pos, object_rot=q), BOX, hand_model="v3")
