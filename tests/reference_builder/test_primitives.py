"""IK, grasp placement and motion primitives against independently computed expectations."""

import numpy as np
import pytest

import metrics
from reference_builder import grasp, ik, primitives
from reference_builder.templates import make_template
from zerohoi_env import rotations as rot
from zerohoi_env.skeleton import REST_OFFSETS, forward_kinematics, rest_pose
from zerohoi_env.tasks import Support


def test_two_bone_ik_reaches_a_target_with_the_requested_end_orientation():
    root, local = rest_pose(3)
    target = np.array([[0.25, 0.35, 1.2], [0.3, 0.2, 1.5], [0.1, 0.45, 1.0]])
    end = rot.from_axis_angle(np.array([[0.0, 0.0, 0.5], [0.3, 0.0, 0.0], [0.0, -0.4, 0.2]]))
    out = ik.two_bone_ik(root, local, ik.LEFT_ARM, target, np.array([0.0, 0.0, -1.0]), end_rot=end)
    joints, grot = forward_kinematics(root, out)
    assert np.abs(joints[:, 20] - target).max() < 1e-9
    assert rot.angle_between(grot[:, 20], end).max() < 1e-9
    # Bone lengths are kept and the body above the shoulder is untouched.
    rest_joints, _ = forward_kinematics(root, local)
    assert np.allclose(np.linalg.norm(joints[:, 18] - joints[:, 16], axis=-1), np.linalg.norm(REST_OFFSETS[18]))
    assert np.allclose(joints[:, :16], rest_joints[:, :16])
    # The elbow bends towards the pole (down).
    mid = 0.5 * (joints[:, 16] + joints[:, 20])
    assert np.all(joints[:, 18, 2] < mid[:, 2])


def test_unreachable_target_stretches_towards_it():
    root, local = rest_pose(1)
    target = np.array([[0.0, 2.0, 1.4]])
    out = ik.two_bone_ik(root, local, ik.LEFT_ARM, target, np.array([0.0, 0.0, -1.0]))
    joints, _ = forward_kinematics(root, out)
    reach = np.linalg.norm(REST_OFFSETS[18]) + np.linalg.norm(REST_OFFSETS[20])
    assert np.linalg.norm(joints[0, 20] - joints[0, 16]) == pytest.approx(0.999 * reach, rel=1e-6)


def test_twist_moves_to_the_parent_without_moving_anything():
    rng = np.random.default_rng(2)
    root, local = rest_pose(4)
    local[:, 18] = rot.normalize(rng.normal(size=(4, 4)))
    local[:, 20] = rot.normalize(rng.normal(size=(4, 4)))
    out = ik.twist_to_parent(local, 20)
    j0, g0 = forward_kinematics(root, local)
    j1, g1 = forward_kinematics(root, out)
    assert np.abs(j0 - j1).max() < 1e-12 and rot.angle_between(g0[:, 20], g1[:, 20]).max() < 1e-9
    # What is left at the wrist has no twist about the forearm bone.
    _, twist = ik.swing_twist(out[:, 20], REST_OFFSETS[20])
    assert rot.angle_between(twist, rot.identity((4,))).max() < 1e-9


@pytest.fixture(scope="module")
def box():
    return make_template("wooden_box", max_edge_m=0.05)


def _run(name, category, left, right, mesh, **kw):
    return primitives.generate(name, category, mesh.metadata["frame_offset_m"], mesh.metadata["size_m"], left, right, **kw).motion


def test_standing_primitive_has_planted_feet_and_palms_on_the_grasp_points(box):
    m = _run("stand_hold", "wooden_box", True, True, box)
    assert m.num_frames == 90 and m.fps == 30.0
    joints = m.joints
    assert np.abs(joints[:, [7, 8, 10, 11]] - joints[:1, [7, 8, 10, 11]]).max() < 1e-9
    assert metrics.foot_sliding(joints, 30.0) < 1e-6
    points, normals, _ = grasp.palm_frames(joints, m.global_rot)
    for side, contact in grasp.contacts_for(grasp.grasp_spec("wooden_box"), True, True).items():
        target, normal, _ = grasp.palm_targets(m.object_pos, m.object_rot, contact, box.metadata["frame_offset_m"])
        assert np.abs(points[:, side] - target).max() < 1e-6
        assert np.abs(normals[:, side] - normal).max() < 1e-6
    # The grasp heuristic, run on the posed hands, puts the object back where the primitive had it.
    pos, q = grasp.place_object(joints, m.global_rot, "wooden_box", True, True, box.metadata["frame_offset_m"])
    assert np.abs(pos - m.object_pos).max() < 1e-6 and rot.angle_between(q, m.object_rot).max() < 1e-6


def test_walking_primitive_moves_forward_with_low_foot_sliding(box):
    m = _run("carry", "wooden_box", True, True, box, duration_s=4.0)
    joints = m.joints
    assert joints[-1, 0, 0] - joints[0, 0, 0] > 1.5  # about 0.9 m/s for 4 s minus start and stop
    assert metrics.foot_sliding(joints, 30.0) < 1.0
    assert joints[:, [7, 8], 2].min() >= 0.08 - 1e-6  # soles never below the floor


def test_a_walks_swing_foot_eases_along_a_cosine_and_strikes_at_heel_speed():
    """At 0.9 m/s and 0.55 s steps a full step's foot travels two strides, 0.99 m, in the 90 % of
    its 0.495 s swing between the lift-only ends: a cosine ease peaks at pi / 2 times that mean,
    3.49 m/s (a person's swing foot at that pace: about 3.5; it was 5.9), and the ankle comes down
    at about ``lift * pi / swing_s`` = 0.57 m/s for the 9 cm lift (sin's slope at the end)."""
    fps = 240.0
    times = np.arange(0.0, 4.0, 1.0 / fps)
    plan = primitives.walking_plan(times, np.random.default_rng(0), speed_m_s=0.9, step_s=0.55)
    swing_s = primitives.SWING_SHARE * 0.55
    travel_s = (1.0 - 2.0 * primitives.SWING_VERTICAL) * swing_s
    speed = np.linalg.norm(np.diff(plan.feet[..., :2], axis=0), axis=-1) * fps
    assert speed.max() == pytest.approx(np.pi / 2 * 2 * 0.9 * 0.55 / travel_s, rel=0.01)
    assert speed.max() < 3.6
    fall = -np.diff(plan.feet[..., 2], axis=0) * fps
    lift = plan.feet[..., 2].max() - primitives.ANKLE_HEIGHT_M
    assert fall.max() == pytest.approx(lift * np.pi / swing_s, rel=0.05)
    # The toe is 4 cm up (CHOIS's toe threshold: a swing below it counts as sliding) before its foot
    # has travelled 1 cm.
    right = plan.feet[:, 1]
    moved = np.flatnonzero(np.abs(right[:, 0] - right[0, 0]) > 0.01)[0]
    assert right[moved, 2] - primitives.ANKLE_HEIGHT_M > 0.04


def test_the_built_in_walk_lands_its_swinging_feet_where_the_reference_does():
    """Root-held PD playback of UmbrellaWalk (the v2 env's body and residual base, balance out of
    play): every swing foot is within 5 cm of its footprint 3 frames after the reference lands it.
    With the old swing (5.9 m/s peaks, 1077 N m asked of a hip that stops at 400) the feet landed
    28 cm short on average, 45 at most."""
    from zerohoi_env.sim.model import SimConfig
    from zerohoi_env.sim.playback import bundle_fingers, root_held_playback
    from zerohoi_env.skeleton import L_ANKLE, R_ANKLE
    from zerohoi_env.tasks import TaskBundle

    walk = TaskBundle.load("UmbrellaWalk")
    body = np.zeros((walk.reference.num_frames, 24, 3))
    root_held_playback(walk, SimConfig.v2(), *bundle_fingers(walk), body_pos=body)
    ref = walk.reference.joints
    misses = []
    for ankle in (L_ANKLE, R_ANKLE):
        up = ref[:, ankle, 2] > ref[:, ankle, 2].min() + 0.005
        for landing in np.flatnonzero(up[:-1] & ~up[1:]) + 1:
            frame = min(landing + 3, len(ref) - 1)
            misses.append(np.linalg.norm(body[frame, ankle, :2] - ref[frame, ankle, :2]))
    assert len(misses) >= 6  # the walk's seven steps, the last one maybe past the clip
    assert max(misses) < 0.05


def test_a_walking_hand_carries_its_object_without_the_pelvis_surge():
    """The pelvis of a walk surges once a step while the legs swing; the hand that carries an
    umbrella follows its smoothed path, so the umbrella's peak acceleration (finite differences)
    is a fraction of the pelvis's, and the arm takes up the difference within reach."""
    umbrella = make_template("umbrella", max_edge_m=0.05)
    m = _run("walk_hold", "umbrella", False, True, umbrella, duration_s=4.0)
    accel = lambda p: np.linalg.norm(np.diff(p, 2, axis=0), axis=-1).max() * 30.0**2  # noqa: E731
    pelvis, carried = accel(m.root_pos), accel(m.object_pos)
    assert pelvis > 5.0  # m/s^2: the surge that a hand fixed to the pelvis would pass on (8.8)
    assert carried < 0.25 * pelvis
    # The hand stays within a few centimetres of where a hand fixed to the pelvis would be.
    spread = (m.object_pos - m.root_pos) - (m.object_pos - m.root_pos).mean(axis=0)
    assert np.abs(spread[:, :2]).max() < 0.08


def test_sitting_primitive_puts_the_pelvis_on_the_seat():
    chair = make_template("chair", max_edge_m=0.05)
    m = _run("sit_down", "chair", False, False, chair)
    seat_top = 0.38
    assert m.joints[-1, 0, 2] == pytest.approx(seat_top + primitives.SEAT_DEPTH_BELOW_PELVIS_M, abs=1e-6)
    assert m.object_pos[:, 2] == pytest.approx(np.full(m.num_frames, 0.83 / 2), abs=1e-6)  # chair on the floor
    assert metrics.foot_sliding(m.joints, 30.0) < 1e-6


def test_seated_thighs_rest_on_the_seat_without_entering_it():
    """The body's thigh capsules (7.5 cm) touch the chair on the seated frames, neither more than 2 mm
    inside nor more than 5 mm above: checked with trimesh's signed distance (positive inside) on
    points along each thigh's axis, minus its radius. The 0.45 m seat of an earlier template held
    them 4.3 cm inside its front edge."""
    import trimesh

    from zerohoi_env import body
    from zerohoi_env.skeleton import BODY_INDEX

    chair = make_template("chair", max_edge_m=0.02)
    m = _run("sit_down", "chair", False, False, chair)
    a, b, radius, owner = body.posed_capsules(m.joints, m.global_rot)
    seated = slice(int(0.8 * m.num_frames), m.num_frames)
    world = chair.copy()
    world.apply_translation(m.object_pos[0])  # the chair stands still, unrotated
    assert np.allclose(m.object_rot, [1.0, 0.0, 0.0, 0.0])
    t = np.linspace(0.0, 1.0, 25)
    for name in ("L_Hip", "R_Hip"):
        (cap,) = np.flatnonzero(owner == BODY_INDEX[name])
        points = a[seated, cap, None] + t[None, :, None] * (b - a)[seated, cap, None]
        clearance = -trimesh.proximity.signed_distance(world, points.reshape(-1, 3)) - radius[cap]
        assert -0.002 <= clearance.min() <= 0.005, (name, clearance.min())


def test_standing_up_retraces_sitting_down_from_the_seat():
    """The pelvis starts on the chair's seat (0.38 m) and rises to standing; the whole body path is
    sitting down's, frame for frame backwards, with the chair in the same place on the floor."""
    chair = make_template("chair", max_edge_m=0.05)
    down, up = (_run(name, "chair", False, False, chair) for name in ("sit_down", "stand_up"))
    assert up.joints[0, 0, 2] == pytest.approx(0.38 + primitives.SEAT_DEPTH_BELOW_PELVIS_M, abs=1e-6)
    assert up.joints[-1, 0, 2] > up.joints[0, 0, 2] + 0.3
    np.testing.assert_allclose(up.joints, down.joints[::-1], atol=1e-9)
    np.testing.assert_allclose(up.object_pos, down.object_pos, atol=1e-12)
    with pytest.raises(primitives.PrimitiveError, match="cannot stand up from a flag: it has no seat; seats: .*chair"):
        _run("stand_up", "flag", False, False, make_template("flag", max_edge_m=0.1))


def test_seed_varies_details_and_same_seed_repeats(box):
    a = _run("stand_hold", "wooden_box", True, True, box, seed=1)
    b = _run("stand_hold", "wooden_box", True, True, box, seed=1)
    c = _run("stand_hold", "wooden_box", True, True, box, seed=2)
    assert np.array_equal(a.local_rot, b.local_rot) and not np.allclose(a.root_pos, c.root_pos)


def test_bad_primitive_inputs(box):
    with pytest.raises(primitives.PrimitiveError, match="unknown motion primitive"):
        _run("backflip", "wooden_box", True, True, box)
    with pytest.raises(primitives.PrimitiveError, match="duration_s"):
        _run("stand_hold", "wooden_box", True, True, box, duration_s=0.1)
    with pytest.raises(primitives.PrimitiveError, match="it has no seat; seats: "):
        _run("sit_down", "flag", False, False, make_template("flag", max_edge_m=0.1))


# --------------------------------------------------------------------------- issue 16 primitives


def _hand_distance(m, mesh):
    from metrics.cp import hand_vertex_distance

    return hand_vertex_distance(m.joints, m.object_vertices(np.asarray(mesh.vertices)))


def _lowest_z(m, mesh):
    return m.object_vertices(np.asarray(mesh.vertices))[:, :, 2].min(axis=1)


def test_crouch_for_reach_stands_for_a_high_target_and_reaches_a_low_one():
    high = primitives.crouch_for_reach(np.array([[0.25, 0.2, 1.0], [0.25, -0.2, 1.0]]), (0, 1))
    assert high.reachable and high.pitch_rad == 0.0 and high.pelvis[2] == pytest.approx(primitives.STAND_PELVIS_Z)
    low_targets = np.array([[0.45, 0.17, 0.2], [0.45, -0.17, 0.2]])
    low = primitives.crouch_for_reach(low_targets, (0, 1))
    # Pose the body as the crouch says and measure the shoulders independently of the search.
    n = 1
    share = primitives.HIP_SHARE
    plan = primitives.BodyPlan(
        np.zeros(n),
        low.pelvis[None],
        np.array([(1 - share) * low.pitch_rad]),
        primitives.FOOT_REST[None].copy(),
        np.zeros((n, 2)),
        np.zeros(n),
        np.array([share * low.pitch_rad]),
    )
    joints, _ = forward_kinematics(*primitives.compose(plan, {}))
    reach = np.linalg.norm(joints[0, [16, 17]] - low_targets, axis=-1)
    arm = np.linalg.norm(REST_OFFSETS[18]) + np.linalg.norm(REST_OFFSETS[20])
    assert np.all(reach <= 0.96 * arm + 1e-9) and low.pelvis[2] < 0.8
    assert np.abs(joints[0, [7, 8]] - primitives.FOOT_REST).max() < 1e-6  # feet stay on their footprint


def test_pick_up_from_the_floor_bends_down_to_an_object_on_the_floor():
    box = make_template("box", max_edge_m=0.05)
    res = primitives.generate("lift_from_floor", "box", box.metadata["frame_offset_m"], box.metadata["size_m"], True, True)
    m = res.motion
    low = _lowest_z(m, box)
    assert abs(low[0]) < 0.03 and low[-1] - low[0] >= 0.5
    assert m.root_pos[:, 2].min() <= m.root_pos[0, 2] - 0.25
    start, end = res.params["hold_s"]
    held = (np.arange(m.num_frames) / 30.0 >= start) & (np.arange(m.num_frames) / 30.0 <= end)
    assert 0 < start < 0.4 * m.duration_s and held.sum() > 0.6 * m.num_frames
    assert (_hand_distance(m, box)[held] < 0.05).all()
    # The knees never reach into the box resting on the floor.
    back = m.object_pos[:, 0] - 0.15
    resting = low < 0.01
    assert (m.joints[resting][:, [4, 5], 0].max(axis=1) < back[resting]).all()


def test_push_slides_a_low_box_on_the_floor_bent_over_and_a_cart_less_so():
    box = make_template("box", max_edge_m=0.05)
    m = _run("push", "box", True, True, box)
    low = _lowest_z(m, box)
    assert np.abs(low).max() < 1e-3 and m.object_pos[-1, 0] - m.object_pos[0, 0] >= 0.5
    assert (_hand_distance(m, box) < 0.05).mean() > 0.9
    assert m.root_pos[:, 2].max() < primitives.STAND_PELVIS_Z - 0.2  # a 30 cm box is pushed bent over
    import trimesh

    cart = trimesh.creation.box((0.7, 0.5, 0.9)).subdivide_to_size(0.03)  # CP counts vertices
    c = primitives.generate("push", "cart", (0.0, 0.0, 0.0), (0.7, 0.5, 0.9), True, True).motion
    assert (_hand_distance(c, cart) < 0.05).mean() > 0.9
    assert m.root_pos[:, 2].max() < c.root_pos[:, 2].min() - 0.02  # the lower object, the deeper crouch


def test_throw_lets_go_and_the_object_flies_a_ballistic_arc():
    ball = make_template("volleyball", max_edge_m=0.05)
    res = primitives.generate("throw", "volleyball", ball.metadata["frame_offset_m"], ball.metadata["size_m"], False, True)
    m = res.motion
    t = np.arange(m.num_frames) / 30.0
    start, release = res.params["hold_s"]
    assert start == 0.0 and 0.3 * m.duration_s < release < 0.7 * m.duration_s
    d = _hand_distance(m, ball)[:, 1]
    assert (d[t <= release] < 0.05).all() and d[-1] > 2.0
    # In the air the height's second difference is -g dt^2; later it rests on the floor.
    z = m.object_pos[:, 2]
    air = np.flatnonzero((t > release) & (z > 0.11))
    acc = (z[air[1:-1] + 1] - 2 * z[air[1:-1]] + z[air[1:-1] - 1]) * 30.0**2
    assert np.allclose(acc, -9.81, atol=1e-6) and len(air) > 10
    assert z[-1] == pytest.approx(0.105, abs=1e-3) and m.object_pos[-1, 0] - m.object_pos[0, 0] > 2.0


def test_kick_strikes_a_ball_on_the_floor_which_rolls_away():
    ball = make_template("volleyball", max_edge_m=0.05)
    m = _run("kick", "volleyball", False, False, ball)
    verts = m.object_vertices(np.asarray(ball.vertices))
    moved = np.linalg.norm(m.object_pos - m.object_pos[0], axis=-1) > 1e-6
    first = int(np.argmax(moved))
    toe = m.joints[first - 1, 11]
    assert 0 < first < m.num_frames - 10 and np.linalg.norm(verts[first - 1] - toe, axis=-1).min() < 0.05
    assert np.abs(m.object_pos[:, 2] - 0.105).max() < 1e-3 and m.object_pos[-1, 0] - m.object_pos[0, 0] > 1.0
    # Rolling without slipping: the turn about +y equals the distance over the radius.
    travelled = m.object_pos[-1, 0] - m.object_pos[0, 0]
    expected = rot.from_axis_angle(np.array([0.0, travelled / 0.105, 0.0]))
    assert rot.angle_between(m.object_rot[-1:], expected[None])[0] < 1e-3
    assert np.abs(m.joints[:, 7] - m.joints[:1, 7]).max() < 1e-9  # the standing (left) foot stays put


def test_put_down_ends_on_the_floor_and_the_hands_let_go_of_it():
    box = make_template("box", max_edge_m=0.05)
    res = primitives.generate("put_down", "box", box.metadata["frame_offset_m"], box.metadata["size_m"], True, True)
    m = res.motion
    low = _lowest_z(m, box)
    assert low[0] >= 0.5 and abs(low[-1]) < 1e-6 and m.root_pos[:, 2].min() <= m.root_pos[0, 2] - 0.25
    start, end = res.params["hold_s"]
    t = np.arange(m.num_frames) / 30.0
    d = _hand_distance(m, box)
    assert start == 0.0 and (d[t <= end] < 0.05).all()
    assert d[-1].min() > 0.3  # standing again, arms hanging free
    free = primitives.compose(primitives.standing_plan(t[-1:], np.random.default_rng(0)), {})[1]
    assert rot.angle_between(m.local_rot[-1, [16, 18]], free[0, [16, 18]]).max() < 1e-6


def test_put_down_on_a_table_ends_on_its_top_and_the_body_and_hands_keep_out_of_it():
    from zerohoi_env.body import body_mesh

    box = make_template("box", max_edge_m=0.05)
    res = primitives.generate("put_down_on_table", "box", box.metadata["frame_offset_m"], box.metadata["size_m"], True, True)
    m = res.motion
    (table,) = [Support.from_dict(d) for d in res.params["supports"]]
    hx, hy, hz = primitives.TABLE_HALF_SIZE_M
    assert np.isclose(table.top_m, 2 * hz) and np.isclose(table.center_m[0] - hx, primitives.TABLE_GAP_M)
    low = _lowest_z(m, box)
    assert low[0] >= table.top_m + 0.05 and abs(low[-1] - table.top_m) < 1e-6
    # the box's back face TABLE_INSET_M past the near edge (a box held square: its half depth by hand)
    back = m.object_pos[-1, 0] - 0.5 * box.metadata["size_m"][0]
    assert abs(back - (primitives.TABLE_GAP_M + primitives.TABLE_INSET_M)) < 0.01
    d = _hand_distance(m, box)
    assert d[-1].min() > 0.3
    lo, hi = table.bounds_m
    for t in range(m.num_frames):
        v = body_mesh(m.joints[t], m.global_rot[t]).vertices
        assert not np.all((v >= lo) & (v <= hi), axis=1).any(), f"the body enters the table at frame {t}"


def test_pull_walks_backwards_and_the_box_follows_on_the_floor():
    box = make_template("box", max_edge_m=0.05)
    m = _run("pull", "box", True, True, box)
    assert m.root_pos[-1, 0] - m.root_pos[0, 0] < -0.8 and m.object_pos[-1, 0] - m.object_pos[0, 0] < -0.8
    assert np.abs(_lowest_z(m, box)).max() < 1e-6 and (_hand_distance(m, box) < 0.05).all()
    assert (m.joints[:, [4, 5], 0].max(axis=1) < m.object_pos[:, 0] - 0.15).all()  # knees behind the box


def test_drink_tilts_the_bottle_at_the_mouth_in_one_hand():
    bottle = make_template("cylinder", max_edge_m=0.05)
    m = _run("drink", "cylinder", False, True, bottle)
    tilt = np.degrees(rot.angle_between(m.object_rot, m.object_rot[:1]))
    most = int(np.argmax(tilt))
    assert tilt[most] == pytest.approx(primitives.DRINK_TILT_DEG, abs=0.5) and tilt[0] < 1e-6
    half = 0.5 * bottle.metadata["size_m"][2]
    rim = m.object_pos[most] + rot.rotate(m.object_rot[most], np.array([0.0, 0.0, half]))
    assert np.linalg.norm(rim - (m.root_pos[most] + primitives.MOUTH_FROM_PELVIS_M)) < 1e-6
    assert (_hand_distance(m, bottle)[:, 1] < 0.05).all()
