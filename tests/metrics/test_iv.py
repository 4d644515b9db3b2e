import numpy as np
import pytest
import trimesh

from metrics import iv
from metrics import sdf as sdf_mod
from zerohoi_env import body
from zerohoi_env import rotations as rot
from zerohoi_env.motion import HOIMotion
from zerohoi_env.skeleton import rest_pose

PITCH = 0.005
BOX_HALF = np.array([0.08, 0.12, 0.05])
BOX = trimesh.creation.box(extents=2 * BOX_HALF)


def zero_pose(num=2, **kw):
    root, local = rest_pose(num)
    return HOIMotion(30.0, root_pos=root, local_rot=local, **kw)


def left_hand_aabbs():
    """Palm and finger boxes of the left hand in the zero pose (axis-aligned with the world)."""
    m = zero_pose()
    c, _, h, _ = body.hand_boxes(m.joints[:1], m.global_rot[:1])
    return (c[0, 0] - h[0], c[0, 0] + h[0]), (c[0, 1] - h[1], c[0, 1] + h[1])


def overlap(a, b):
    return float(np.prod(np.clip(np.minimum(a[1], b[1]) - np.maximum(a[0], b[0]), 0.0, None)))


def sunk_box(depth_m):
    """The box under the left hand (covering it in x and y), its top ``depth_m`` above the lowest
    point of the hand; returns the motion, the posed mesh and the analytic overlap in cm^3."""
    palm, fingers = left_hand_aabbs()
    bottom = min(palm[0][2], fingers[0][2])
    centre = np.array([-0.08, 0.78, bottom + depth_m - BOX_HALF[2]])
    obj = (centre - BOX_HALF, centre + BOX_HALF)
    both = (np.maximum(palm[0], fingers[0]), np.minimum(palm[1], fingers[1]))
    analytic = overlap(obj, palm) + overlap(obj, fingers) - overlap(obj, both)
    m = zero_pose(object_pos=np.tile(centre, (2, 1)), object_rot=rot.identity((2,)))
    posed = BOX.copy()
    posed.apply_translation(centre)
    footprint = sum(float(np.prod(b[1][:2] - b[0][:2])) for b in (palm, fingers))
    return m, posed, analytic * 1e6, footprint * PITCH * 1e6  # one voxel layer over the footprint


@pytest.mark.parametrize("depth", [0.005, 0.01])
def test_surface_voxel_iv_within_one_voxel_layer_of_analytic_overlap(depth):
    m, posed, analytic, layer = sunk_box(depth)
    value = iv.interpenetration_volume(m, BOX, hand_model="v1")
    assert abs(value - analytic) <= layer
    assert iv.interpenetration_volume_max(m, BOX, hand_model="v1") == pytest.approx(value)
    # the ObMan rule on the posed world meshes counts the same voxels (grids coincide here)
    hands = body.hand_meshes(m.joints[0], m.global_rot[0])
    assert iv.intersection_volume_cm3(hands, posed) == pytest.approx(value)


@pytest.mark.parametrize("depth", [0.005, 0.02, 0.03])
def test_solid_variant_and_exact_boolean_agree_with_analytic_overlap(depth):
    m, posed, analytic, layer = sunk_box(depth)
    hands = body.hand_meshes(m.joints[0], m.global_rot[0])
    assert iv.intersection_volume_exact_cm3(hands, posed) == pytest.approx(analytic, rel=1e-4)
    solid = iv.iv_per_frame_cm3(m, BOX, filled=True, hand_model="v1")
    assert np.all(np.abs(solid - analytic) <= layer)


@pytest.mark.parametrize("face_mm, voxels", [(100, 0), (101, 0), (102, 0), (103, 15 * 15), (104, 15 * 15)])
def test_a_touching_hand_counts_the_outer_half_of_the_face_voxels(face_mm, voxels):
    """The ObMan rule counts the object's *surface* voxel centres inside the hand, and trimesh puts
    the centres on multiples of the pitch, so a flat 8 x 8 cm palm resting exactly on a face, with
    no penetration at all, encloses the face's voxel layer when the face lies in the lower half of
    its voxel (centres up to 2.5 mm outside it) and nothing when it lies in the upper half: by hand,
    0 or (80 mm / 5 mm - 1)^2 = 225 centres strictly inside the palm, 28.1 cm^3. Why a simulated
    hand that holds cannot have a touching reference's IV of 0 (``benchmarks/README.md``)."""
    obj = trimesh.creation.box((0.2, 0.2, 0.2))
    obj.apply_translation((0.0, 0.0, face_mm / 1000 - 0.1))
    palm = trimesh.creation.box((0.08, 0.08, 0.02))
    palm.apply_translation((0.0, 0.0, face_mm / 1000 + 0.01))
    assert iv.intersection_volume_cm3(palm, obj) == pytest.approx(voxels * PITCH**3 * 1e6)
    palm.apply_translation((0.0, 0.0, 0.0045))  # the shown references' 4.5 mm clearance
    assert iv.intersection_volume_cm3(palm, obj) == 0.0


def test_zero_when_apart():
    m, posed, analytic, _ = sunk_box(-0.02)
    assert analytic == 0.0
    assert iv.interpenetration_volume(m, BOX, hand_model="v1") == 0.0
    hands = body.hand_meshes(m.joints[0], m.global_rot[0])
    assert iv.intersection_volume_cm3(hands, posed) == 0.0
    assert iv.intersection_volume_exact_cm3(hands, posed) == 0.0


def test_joints_only_motion_poses_hands_from_elbow_wrist_hand():
    m, _, _, _ = sunk_box(0.01)
    joints_only = HOIMotion(30.0, joints=m.joints, object_pos=m.object_pos, object_rot=m.object_rot)
    assert iv.interpenetration_volume(joints_only, BOX, hand_model="v1") == pytest.approx(
        iv.interpenetration_volume(m, BOX, hand_model="v1")
    )


def test_fast_path_equals_brute_force_inside_test_on_random_poses():
    rng = np.random.default_rng(7)
    mesh = trimesh.creation.icosphere(subdivisions=2, radius=0.08)
    num = 12
    root, local = rest_pose(num)
    local[:, 1:] = rot.normalize(local[:, 1:] + rng.normal(scale=0.3, size=local[:, 1:].shape))
    m = HOIMotion(30.0, root_pos=root, local_rot=local)
    hand = m.joints[:, 22] + rng.normal(scale=0.04, size=(num, 3))
    q = rot.normalize(rng.normal(size=(num, 4)))
    m = m.replace(object_pos=hand, object_rot=q)
    voxels = iv.object_voxels(mesh, PITCH)
    counts = iv.voxels_in_hands_per_frame(voxels, m.joints, m.global_rot, m.object_pos, m.object_rot, PITCH)
    world = m.object_vertices(voxels)
    brute = body.points_in_hands(world, m.joints, m.global_rot).sum(axis=1)
    assert counts.sum() > 0
    np.testing.assert_array_equal(counts, brute)


def test_voxels_are_cached_on_disk_and_reloaded(monkeypatch, tmp_path):
    monkeypatch.setenv("ZEROHOI_CACHE", str(tmp_path))
    sdf_mod.clear_memory_caches()  # an earlier test may hold this mesh in memory (any test order)
    mesh = trimesh.creation.box(extents=(0.05, 0.06, 0.07))
    first = iv.object_voxels(mesh, 0.01)
    files = list((tmp_path / "metrics").glob("voxels_*surface.npz"))
    assert len(files) == 1
    sdf_mod.clear_memory_caches()
    monkeypatch.setattr(trimesh.Trimesh, "voxelized", lambda *a, **k: pytest.fail("cache was not used"))
    np.testing.assert_array_equal(iv.object_voxels(mesh, 0.01), first)


def test_bad_input():
    m, posed, _, _ = sunk_box(0.01)
    with pytest.raises(ValueError, match="object_mesh"):
        iv.interpenetration_volume(m, trimesh.Trimesh())
    with pytest.raises(ValueError, match="object pose"):
        iv.interpenetration_volume(zero_pose(), BOX)
    with pytest.raises(ValueError, match="pitch_m"):
        iv.intersection_volume_cm3(body.hand_meshes(m.joints[0], m.global_rot[0]), posed, pitch_m=0.0)
    with pytest.raises(ValueError, match="hand_mesh"):
        iv.intersection_volume_cm3([], posed)
