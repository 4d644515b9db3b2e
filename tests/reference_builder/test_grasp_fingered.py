"""Grasp placement for the fingered palm and finger closure along a reference (issue 13).

Independent checks: trimesh's signed distance for the surfaces, the hand module's palm box for the
palm face, forward kinematics for where the placed object ends up in the wrist's frame."""

import numpy as np
import pytest
import trimesh

from reference_builder import finger_grasp, grasp, primitives, templates
from zerohoi_env import hands
from zerohoi_env import rotations as rot
from zerohoi_env.motion import HOIMotion
from zerohoi_env.skeleton import NUM_BODIES, R_WRIST


def test_palm_point_is_the_palm_face_centre_of_the_hand_module():
    left, right = grasp.PALM_POINT_LOCAL
    assert np.allclose(left[:2], hands.PALM_BOX_CENTER_LEFT_M[:2])
    assert np.isclose(left[2], hands.PALM_BOX_CENTER_LEFT_M[2] - hands.PALM_BOX_HALF_M[2])
    assert np.allclose(right, left * [1, -1, 1])
    # 1 cm past the palm face's centre (0.038 m from the wrist), short of the knuckles (0.079 m);
    # a one-handed power grasp 9 mm nearer them
    assert grasp.HANDLE_Y_M == pytest.approx(left[1] + 0.010, abs=0.001)
    assert grasp.POWER_HANDLE_Y_M - grasp.HANDLE_Y_M == pytest.approx(0.009, abs=1e-12)


@pytest.mark.parametrize("category", ["microphone", "umbrella", "flag", "mop", "barbell", "guitar", "camera", "wooden_box", "volleyball"])
def test_every_grasp_point_lies_on_its_template_surface(category):
    mesh = templates.make_template(category, max_edge_m=0.02)
    offset = np.asarray(mesh.metadata.get("frame_offset_m", (0, 0, 0)))
    spec = grasp.GRASPS[category]
    for c in (spec.left, spec.right, spec.single):
        if c is None:
            continue
        p = np.asarray(c.point) + offset
        n = np.asarray(c.normal)
        sd = trimesh.proximity.signed_distance(mesh, [p, p + 0.003 * n, p - 0.003 * n])  # positive inside
        assert abs(sd[0]) < 0.001, (category, c)
        assert sd[1] > 0.002 and sd[2] < -0.002, (category, c)  # the normal points into the object


def _t_pose(num: int = 2):
    root = np.tile([0.0, 0.0, 1.0], (num, 1))
    return HOIMotion(fps=30.0, root_pos=root, local_rot=rot.identity((num, NUM_BODIES)))


def _in_wrist_frame(motion, points_world, t=0):
    q, p = motion.global_rot[t, R_WRIST], motion.joints[t, R_WRIST]
    return rot.rotate(rot.conjugate(q), points_world - p) * [1, -1, 1]  # mirrored into the left hand's frame


def test_a_handle_in_one_hand_is_a_power_grasp_and_in_two_a_fingertip_grasp():
    one = grasp.contacts_for(grasp.grasp_spec("microphone"), False, True)
    two = grasp.contacts_for(grasp.grasp_spec("barbell"), True, True)
    assert one[1].handle and one[1].power
    assert all(c.handle and not c.power for c in two.values())
    left_only = grasp.contacts_for(grasp.grasp_spec("microphone"), True, False)
    assert left_only[0].power and left_only[0].finger == one[1].finger


def test_only_a_hand_holding_a_handle_alone_closes_in_a_power_grasp():
    assert grasp.power_sides("microphone", (1,)) == (1,)
    assert grasp.power_sides("flag", (0,)) == (0,)
    assert grasp.power_sides("barbell", (0, 1)) == ()  # two hands on a bar: fingertip grasps
    assert grasp.power_sides("volleyball", (1,)) == ()  # a ball on the palm is no handle
    assert grasp.power_sides("microphone", ()) == ()


def test_a_handle_is_placed_on_the_palm_face_past_its_centre():
    mesh = templates.make_template("microphone", max_edge_m=0.02)
    m = _t_pose()
    pos, q = grasp.place_object(m.joints, m.global_rot, "microphone", False, True, mesh.metadata.get("frame_offset_m", (0, 0, 0)))
    local = _in_wrist_frame(m, rot.rotate(q[0], np.asarray(mesh.vertices)) + pos[0])
    # Vertices across the palm's width (near the palm-centre line) lie below the palm face, touching it
    # at the one-handed (power) handle distance, not at the palm centre.
    band = local[np.abs(local[:, 0] - grasp.PALM_POINT_LOCAL[0, 0]) < 0.01]
    top = band[np.argmax(band[:, 2])]
    assert top[2] == pytest.approx(-hands.PALM_FACE_DEPTH_M, abs=0.0015)
    assert top[1] == pytest.approx(grasp.POWER_HANDLE_Y_M, abs=0.004)
    # The handle clears the thumb base (CMC) by more than its radius.
    cmc = np.array(hands.HAND_TABLE[12].offset_m)
    assert np.linalg.norm(local - cmc, axis=1).min() > hands.HAND_TABLE[12].radius_m


def test_a_two_handed_palm_hold_presses_the_palms_in_by_the_stated_depth():
    mesh = templates.make_template("wooden_box", max_edge_m=0.02)
    m = primitives.generate("stand_hold", "wooden_box", mesh.metadata["frame_offset_m"], mesh.metadata["size_m"], True, True).motion
    points, _, _ = grasp.palm_frames(m.joints, m.global_rot)
    for t in (0, 45):
        posed = mesh.copy().apply_transform(_pose(m.object_pos[t], m.object_rot[t]))
        depth = trimesh.proximity.signed_distance(posed, points[t])  # positive inside
        assert depth == pytest.approx([grasp.PALM_PRESS_M] * 2, abs=0.0005)


def _pose(p, q):
    out = np.eye(4)
    out[:3, :3] = rot.to_matrix(q)
    out[:3, 3] = p
    return out


def test_grasp_reference_closes_once_reuses_and_relaxes_away_from_the_object():
    mesh = templates.make_template("microphone", max_edge_m=0.02)
    num = 24
    m = _t_pose(num)
    pos, q = grasp.place_object(m.joints, m.global_rot, "microphone", False, True, mesh.metadata.get("frame_offset_m", (0, 0, 0)))
    pos[16:] += [0.0, 0.0, -0.3]  # dropped away from the hand on the last 8 frames
    m = m.replace(object_pos=pos, object_rot=q)
    g = finger_grasp.grasp_reference(m, mesh, (1,), key_frames=[0, 5, 10, 15, 20])
    right = g.provenance["hands"]["right"]
    assert right["holding_span"] == [0, 15] and right["key_frames"] == [0, 5, 10, 15]
    assert right["closures"] == 1 and right["reused_frames"] == [5, 10, 15]
    assert right["fingers_touching"][0] >= 4
    angles = hands.hand_rot_to_angles(g.hand_rot)
    relaxed = hands.RELAXED_ANGLES_RAD
    own = slice(hands.DOFS_PER_HAND, 2 * hands.DOFS_PER_HAND)
    assert np.allclose(angles[:, : hands.DOFS_PER_HAND], relaxed[: hands.DOFS_PER_HAND], atol=1e-6)  # the left hand stays relaxed
    assert np.allclose(angles[16 + finger_grasp.BLEND_FRAMES :, own], relaxed[own], atol=1e-6)
    assert not np.allclose(angles[10, own], relaxed[own], atol=0.05)
    # Blended, not jumping: no hinge moves more than its share of the transition per frame.
    step = np.abs(np.diff(angles[:, own], axis=0)).max()
    assert step <= np.abs(angles[15, own] - relaxed[own]).max() / finger_grasp.BLEND_FRAMES + 1e-6
    # On the holding frames no finger is inside the object by more than 2 mm (trimesh, independent).
    world = mesh.copy().apply_transform(_pose(pos[10], q[10]))
    wrist_pos = m.joints[10, list(hands.WRIST_BODIES)]
    wrist_rot = m.global_rot[10, list(hands.WRIST_BODIES)]
    a, b, radius = hands.finger_capsules(wrist_pos, wrist_rot, g.hand_rot[10])
    t = np.linspace(0, 1, 11)
    pts = a[15:, None] + t[None, :, None] * (b - a)[15:, None]
    depth = trimesh.proximity.signed_distance(world, pts.reshape(-1, 3)).reshape(15, -1) + radius[15:, None]
    assert depth.max() < 0.002
    # The squeezed targets go further into the surface than the contact pose.
    squeeze = hands.hand_rot_to_angles(g.grip)
    assert (squeeze[10, own] - angles[10, own]).max() > 0.05
