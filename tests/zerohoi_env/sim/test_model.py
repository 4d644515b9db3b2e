"""The MuJoCo model: structure, kinematics against the skeleton, object inertia, contact readout,
and stability under random actions."""

import mujoco
import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from zerohoi_env import body
from zerohoi_env import rotations as rot
from zerohoi_env.sim.contacts import floor_contacts, object_forces
from zerohoi_env.sim.model import OBJECT_SLOT, SimConfig, build_humanoid, build_task_model, excluded_body_pairs
from zerohoi_env.sim.reference import hinges_to_local_rot, local_rot_to_hinges, prepare_reference
from zerohoi_env.skeleton import BODY_NAMES, NUM_BODIES, PARENTS, forward_kinematics, rest_pose
from zerohoi_env.tasks import TaskBundle


@pytest.fixture(scope="module")
def box_hold():
    return TaskBundle.load("BoxHold")


@pytest.fixture(scope="module")
def task_model(box_hold):
    return build_task_model(box_hold.collision, box_hold.object_mesh, box_hold.reference.object_pos[0])


def test_humanoid_structure_and_mass():
    sim = build_humanoid()
    m = sim.model
    assert m.nu == 69 and len(sim.hinge_qpos) == 69
    assert m.nq == 7 + 69 and m.nv == 6 + 69
    masses = m.body_mass[sim.body_ids]
    np.testing.assert_allclose(masses, body.body_masses_kg(), rtol=1e-9)
    assert 60.0 < masses.sum() < 80.0
    for b in range(1, NUM_BODIES):
        assert m.body_parentid[sim.body_ids[b]] == sim.body_ids[PARENTS[b]]


def test_gains_follow_the_body_groups():
    m = build_humanoid().model
    kp = {m.actuator(i).name: m.actuator_gainprm[i, 0] for i in range(m.nu)}
    assert kp["L_Hip_x"] == 800 and kp["Chest_y"] == 1000 and kp["R_Wrist_z"] == 300 and kp["Neck_x"] == 500
    limit = m.actuator_forcerange[m.actuator("L_Shoulder_x").id]
    np.testing.assert_allclose(limit, [-250.0, 250.0])


def test_hinge_kinematics_equal_skeleton_fk_on_random_poses():
    sim = build_humanoid()
    m, d = sim.model, mujoco.MjData(sim.model)
    rng = np.random.default_rng(0)
    local = rot.from_scipy(Rotation.random(5 * NUM_BODIES, random_state=1)).reshape(5, NUM_BODIES, 4)
    root = rng.normal(size=(5, 3))
    joints, global_rot = forward_kinematics(root, local)
    hinge = local_rot_to_hinges(local)
    np.testing.assert_allclose(np.abs(np.sum(hinges_to_local_rot(local[:, 0], hinge) * local, axis=-1)), 1.0, atol=1e-12)
    for t in range(5):
        d.qpos[:3], d.qpos[3:7], d.qpos[sim.hinge_qpos] = root[t], local[t, 0], hinge[t]
        mujoco.mj_kinematics(m, d)
        np.testing.assert_allclose(d.xpos[sim.body_ids], joints[t], atol=1e-12)
        np.testing.assert_allclose(np.abs(np.sum(d.xquat[sim.body_ids] * global_rot[t], axis=-1)), 1.0, atol=1e-12)


def test_body_center_of_mass_is_mujocos_on_random_poses():
    """``body.center_of_mass`` (each primitive's mass at its centre) against MuJoCo's own
    ``subtree_com`` of the root, from the geoms' inertia, on random poses of the v0 body."""
    sim = build_humanoid()
    m, d = sim.model, mujoco.MjData(sim.model)
    local = rot.from_scipy(Rotation.random(4 * NUM_BODIES, random_state=2)).reshape(4, NUM_BODIES, 4)
    root = np.random.default_rng(2).normal(size=(4, 3))
    joints, global_rot = forward_kinematics(root, local)
    hinge = local_rot_to_hinges(local)
    for t in range(4):
        d.qpos[:3], d.qpos[3:7], d.qpos[sim.hinge_qpos] = root[t], local[t, 0], hinge[t]
        mujoco.mj_forward(m, d)
        np.testing.assert_allclose(body.center_of_mass(joints[t], global_rot[t]), d.subtree_com[sim.body_ids[0]], atol=1e-9)


def test_rest_pose_stands_on_the_floor():
    sim = build_humanoid()
    d = mujoco.MjData(sim.model)
    mujoco.mj_forward(sim.model, d)
    lowest = min(
        d.geom_xpos[g, 2] - sim.model.geom_size[g, 2] for g in range(sim.model.ngeom) if sim.model.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX
    )
    assert lowest == pytest.approx(0.0, abs=1e-6)


def test_excluded_pairs_are_documented_kinds():
    pairs = excluded_body_pairs()
    assert ("L_Hip", "R_Hip") in pairs and ("L_Shoulder", "Spine") in pairs
    assert all(a in BODY_NAMES and b in BODY_NAMES for a, b in pairs)


def test_object_inertia_is_set_from_the_mesh_at_100_kg_m3():
    box = trimesh.creation.box(extents=(0.2, 0.3, 0.4))
    sim = build_task_model([box], box, np.array([1.0, 0.0, 0.5]))
    m = sim.model
    mass = 100.0 * 0.2 * 0.3 * 0.4
    assert m.body_mass[sim.object_body] == pytest.approx(mass)
    expected = sorted(mass / 12.0 * np.array([0.3**2 + 0.4**2, 0.2**2 + 0.4**2, 0.2**2 + 0.3**2]))
    np.testing.assert_allclose(sorted(m.body_inertia[sim.object_body]), expected, rtol=1e-6)
    assert sim.geom_slot[m.geom("object_hull0").id] == OBJECT_SLOT
    assert m.geom_contype[m.geom("object_visual").id] == 0


def test_reference_arrays_reproduce_the_motion(box_hold, task_model):
    ref = prepare_reference(box_hold.reference, task_model)
    # Equal up to the float32 storage of the reference quaternions (the Euler round trip normalises).
    np.testing.assert_allclose(ref.body_pos, box_hold.reference.joints, atol=1e-6)
    assert ref.qpos.shape == (box_hold.reference.num_frames, task_model.model.nq)
    # A standing hold: all reference velocities vanish.
    assert np.abs(ref.qvel).max() < 1e-9 and np.abs(ref.body_vel).max() < 1e-9


def test_contact_sensors_equal_a_loop_over_mj_contact_force(box_hold, task_model):
    m = task_model.model
    d = mujoco.MjData(m)
    ref = prepare_reference(box_hold.reference, task_model)
    d.qpos[:] = ref.qpos[0]
    rng = np.random.default_rng(3)
    checked = 0
    for _ in range(40):
        d.ctrl[:] = ref.hinge[1] + 0.02 * rng.uniform(-1, 1, 69)
        mujoco.mj_step(m, d, nstep=task_model.substeps)
        fast = object_forces(task_model, d)
        slow = np.zeros((NUM_BODIES, 3))
        floor = np.zeros(NUM_BODIES, dtype=bool)
        f6 = np.zeros(6)
        for i in range(d.ncon):
            c = d.contact[i]
            s1, s2 = task_model.geom_slot[c.geom[0]], task_model.geom_slot[c.geom[1]]
            mujoco.mj_contactForce(m, d, i, f6)
            world = c.frame.reshape(3, 3).T @ f6[:3]
            if s1 == OBJECT_SLOT and s2 < NUM_BODIES:
                slow[s2] += world
            elif s2 == OBJECT_SLOT and s1 < NUM_BODIES:
                slow[s1] -= world
            for a, b in ((s1, s2), (s2, s1)):
                if a == NUM_BODIES + 1 and b < NUM_BODIES:
                    floor[b] = True
        np.testing.assert_allclose(fast, slow, atol=1e-9)
        np.testing.assert_array_equal(floor_contacts(task_model, d), floor)
        checked += int(np.abs(slow).sum() > 0)
    assert checked >= 5


def test_force_direction_object_resting_on_the_floor_pushes_up_on_nothing_human():
    """A box dropped beside the humanoid: no object force on any body, feet on the floor."""
    box = trimesh.creation.box(extents=(0.2, 0.2, 0.2))
    sim = build_task_model([box], box, np.array([1.0, 0.0, 0.1]))
    d = mujoco.MjData(sim.model)
    mujoco.mj_step(sim.model, d, nstep=50)
    assert not object_forces(sim, d).any()
    touching = floor_contacts(sim, d)
    assert set(np.flatnonzero(touching)) <= {7, 8, 10, 11} and touching[[7, 8]].all()


@pytest.mark.parametrize(("category", "mu"), [("mop", 0.2), ("box", 1.0)])
def test_the_floor_friction_of_an_objects_category_slows_it_at_mu_g(category, mu):
    """A 20 cm box sliding on the floor at 1 m/s, 2 m from the humanoid: with
    ``object_floor_friction`` a mop's decelerates at 0.2 g (v = 1 - 0.2 * 9.81 * t: 0.608 m/s
    after 0.2 s), any other category's at the model's 1.0 g (stopped by 0.102 s). The explicit
    pairs replace the automatic floor contacts rather than doubling them."""
    box = trimesh.creation.box(extents=(0.2, 0.2, 0.2))
    models = [build_task_model([box], box, np.array([2.0, 0.0, 0.1]), cfg, category=category) for cfg in (SimConfig.v2(), SimConfig.v3())]
    floor_contacts_of = []
    for sim in models:
        m, d = sim.model, mujoco.MjData(sim.model)
        mujoco.mj_step(m, d, nstep=60)  # settled on the floor (0.5 s)
        floor = m.geom("floor").id
        floor_contacts_of.append(
            [
                float(c.friction[0])
                for c in d.contact[: d.ncon]
                if floor in (c.geom1, c.geom2) and m.geom_bodyid[c.geom1 + c.geom2 - floor] == sim.object_body
            ]
        )
        d.qvel[sim.object_dof[:3]] = [0.0, 1.0, 0.0]
        steps = round(0.2 / m.opt.timestep)
        mujoco.mj_step(m, d, nstep=steps)
    assert m.npair == (1 if category == "mop" else 0)
    assert d.qvel[sim.object_dof[1]] == pytest.approx(max(0.0, 1.0 - mu * 9.81 * steps * m.opt.timestep), abs=0.02)
    v2_friction, v3_friction = floor_contacts_of
    assert len(v3_friction) == len(v2_friction) > 0
    assert v3_friction == pytest.approx([mu] * len(v3_friction)) and v2_friction == [1.0] * len(v2_friction)


@pytest.mark.parametrize("absolute", [False, True])
def test_random_actions_never_produce_nan(box_hold, task_model, absolute):
    m = task_model.model
    d = mujoco.MjData(m)
    ref = prepare_reference(box_hold.reference, task_model)
    rng = np.random.default_rng(11)
    d.qpos[:], d.qvel[:] = ref.qpos[0], ref.qvel[0]
    warnings0 = d.warning[mujoco.mjtWarning.mjWARN_BADQACC].number
    for k in range(150):
        a = rng.uniform(-1, 1, 69)
        d.ctrl[:] = np.pi * a if absolute else ref.hinge[min(k + 1, ref.num_frames - 1)] + 0.5 * a
        mujoco.mj_step(m, d, nstep=task_model.substeps)
        assert np.isfinite(d.qpos).all() and np.isfinite(d.qvel).all()
    assert d.warning[mujoco.mjtWarning.mjWARN_BADQACC].number == warnings0


def test_sim_config_rejects_a_timestep_that_does_not_divide_the_policy_step():
    with pytest.raises(ValueError, match="timestep_s"):
        _ = SimConfig(timestep_s=0.01).substeps


def test_rest_pose_helper_matches_model_zero_state():
    root, local = rest_pose(1)
    sim = build_humanoid()
    np.testing.assert_allclose(sim.model.qpos0[:3], root[0], atol=1e-12)


def test_the_fingered_body_puts_the_finger_bodies_where_the_hand_fk_says():
    from zerohoi_env import hands
    from zerohoi_env.sim.hands import hand_rot_to_finger_hinges
    from zerohoi_env.sim.model import build_humanoid
    from zerohoi_env.skeleton import forward_kinematics, rest_pose

    sim = build_humanoid(SimConfig(fingers=True))
    m, d = sim.model, mujoco.MjData(sim.model)
    assert m.nu == 69 + hands.NUM_FINGER_DOFS and sim.finger_qpos.shape == (hands.NUM_FINGER_DOFS,)
    root, local = rest_pose(1)
    curled = hands.angles_to_hand_rot(np.tile(np.radians(40.0) * np.ones(hands.NUM_FINGER_DOFS), (1, 1)))
    d.qpos[:3] = root[0]
    d.qpos[sim.finger_qpos] = hand_rot_to_finger_hinges(curled)[0]
    mujoco.mj_kinematics(m, d)
    joints, grot = forward_kinematics(root, local)
    idx = list(hands.WRIST_BODIES)
    expected, _, _ = hands.finger_forward_kinematics(joints[:, idx], grot[:, idx], curled)
    got = np.array([d.xpos[m.body(n).id] for n in hands.FINGER_JOINT_NAMES])
    np.testing.assert_allclose(got, expected[0], atol=1e-9)


def test_the_fingered_wrist_sensor_sums_the_objects_force_on_palm_and_fingers():
    from zerohoi_env import hands
    from zerohoi_env.sim.contacts import object_forces
    from zerohoi_env.tasks import load_task

    bundle = load_task("BoxHold")
    sim = build_task_model(bundle.collision, bundle.object_mesh, bundle.reference.object_pos[0], SimConfig(fingers=True))
    m, d = sim.model, mujoco.MjData(sim.model)
    ref = prepare_reference(bundle.reference, sim)
    d.qpos[:] = ref.qpos[0]
    d.qpos[sim.finger_qpos] = np.radians(60.0) * (hands.DOF_KIND == "flex")  # fingers curl into the box
    mujoco.mj_forward(m, d)
    left = {m.body("L_Wrist").id, m.body("L_Hand").id} | {m.body(n).id for n in hands.FINGER_JOINT_NAMES[:15]}
    total, f6, fingers_touch = np.zeros(3), np.zeros(6), False
    for i in range(d.ncon):
        c = d.contact[i]
        b1, b2 = m.geom_bodyid[c.geom1], m.geom_bodyid[c.geom2]
        if sim.object_body in (b1, b2) and (b1 in left or b2 in left):
            mujoco.mj_contactForce(m, d, i, f6)
            # mj_contactForce is geom1's force on geom2 in the contact frame (rows of frame).
            world = c.frame.reshape(3, 3).T @ f6[:3]
            total += world if b1 == sim.object_body else -world
            fingers_touch |= m.body(b1 if b2 == sim.object_body else b2).name not in ("L_Wrist", "L_Hand")
    assert fingers_touch
    np.testing.assert_allclose(object_forces(sim, d)[hands.WRIST_BODIES[0]], total, atol=1e-6)


def test_the_v1_config_moves_the_pd_damping_into_the_joints_and_v0_keeps_it_in_the_actuators():
    v0, v1 = build_humanoid(SimConfig(fingers=True)).model, build_humanoid(SimConfig.v1()).model
    assert SimConfig().pd_damping == "actuator" and SimConfig.v1().fingers and SimConfig.v1().integrator == "implicitfast"
    kd = -v0.actuator_biasprm[:, 2]
    assert (kd > 0).all() and not v0.dof_damping.any()
    assert not v1.actuator_biasprm[:, 2].any()
    np.testing.assert_array_equal(v1.dof_damping[v1.jnt_dofadr[v1.actuator_trnid[:, 0]]], kd)
    np.testing.assert_array_equal(v1.actuator_gainprm, v0.actuator_gainprm)
    np.testing.assert_array_equal(v1.actuator_forcerange, v0.actuator_forcerange)
    with pytest.raises(ValueError, match="pd_damping"):
        build_humanoid(SimConfig(pd_damping="both"))


def test_the_v2_config_is_v1_at_4_substeps_with_pgs_and_hands_that_touch_only_the_object_and_floor():
    bundle = TaskBundle.load("BoxHold")
    v1, v2 = (
        build_task_model(bundle.collision, bundle.object_mesh, bundle.reference.object_pos[0], cfg)
        for cfg in (SimConfig.v1(), SimConfig.v2())
    )
    assert v2.substeps == 4 and v2.model.opt.solver == mujoco.mjtSolver.mjSOL_PGS and v2.model.opt.iterations == 20
    assert v1.model.opt.solver == mujoco.mjtSolver.mjSOL_NEWTON and v1.model.opt.iterations == 100
    assert (v2.model.nv, v2.model.nu, v2.model.ngeom) == (v1.model.nv, v1.model.nu, v1.model.ngeom)
    np.testing.assert_array_equal(v2.model.dof_damping, v1.model.dof_damping)

    def collide(sim, a: str, b: str) -> bool:
        m = sim.model
        g1, g2 = m.geom(a).id, m.geom(b).id
        return bool(m.geom_contype[g1] & m.geom_conaffinity[g2] or m.geom_contype[g2] & m.geom_conaffinity[g1])

    for hand in ("L_palm", "R_Index3_cap", "L_Thumb1_cap"):
        assert collide(v2, hand, "object_hull0") and collide(v2, hand, "floor")
        assert not collide(v2, hand, "Chest_cap3") and not collide(v2, hand, "L_Hip_cap6") and collide(v1, hand, "Chest_cap3")
    assert not collide(v2, "L_Index3_cap", "R_palm") and collide(v1, "L_Index3_cap", "R_palm")
    assert collide(v2, "L_Elbow_forearm0", "Chest_cap3")


@pytest.mark.parametrize("config", ["v1", "v2"])
@pytest.mark.parametrize("task", ["BoxHold", "WoodenBoxRaise"])
@pytest.mark.parametrize("absolute", [False, True])
def test_fingered_random_actions_stay_stable(config, task, absolute):
    """``implicitfast`` with the damping in the joints (v1, and v2 at 4 substeps with PGS): no
    blow-up in either action mode (with the damping in the force-limited actuators the free root
    spins up in absolute mode)."""
    bundle = TaskBundle.load(task)
    sim = build_task_model(bundle.collision, bundle.object_mesh, bundle.reference.object_pos[0], getattr(SimConfig, config)())
    m, d = sim.model, mujoco.MjData(sim.model)
    ref = prepare_reference(bundle.reference, sim, bundle.finger_targets)
    base = np.concatenate([ref.hinge, ref.finger_target], axis=1)
    rng = np.random.default_rng(5)
    d.qpos[:], d.qvel[:] = ref.qpos[0], ref.qvel[0]
    bad = (mujoco.mjtWarning.mjWARN_BADQPOS, mujoco.mjtWarning.mjWARN_BADQVEL, mujoco.mjtWarning.mjWARN_BADQACC)
    for k in range(300):
        a = rng.uniform(-1, 1, m.nu)
        d.ctrl[:] = np.pi * a if absolute else base[min(k + 1, ref.num_frames - 1)] + 0.5 * a
        mujoco.mj_step(m, d, nstep=sim.substeps)
        assert np.isfinite(d.qvel).all() and np.abs(d.qacc).max() < 1e6, f"step {k}"
        assert not any(d.warning[w].number for w in bad), f"step {k}"


def test_a_support_holds_the_object_on_its_top(box_hold):
    import dataclasses

    from zerohoi_env.sim.model import bundle_model
    from zerohoi_env.tasks import Support

    # A table 2 m ahead, clear of the humanoid; the box (0.3 m high, by its mesh) is let go 10 cm above its top.
    table = Support("table", (2.0, 0.0, 0.365), (0.3, 0.5, 0.365))
    sim = bundle_model(dataclasses.replace(box_hold, supports=(table,)))
    assert bundle_model(box_hold).model.ngeom == sim.model.ngeom - 1
    data = mujoco.MjData(sim.model)
    half_h = 0.5 * float(box_hold.object_mesh.extents[2])
    data.qpos[sim.object_qpos] = [2.0, 0.0, table.top_m + half_h + 0.1, 1.0, 0.0, 0.0, 0.0]
    mujoco.mj_forward(sim.model, data)
    for _ in range(int(1.5 / sim.model.opt.timestep)):
        mujoco.mj_step(sim.model, data)
    low = data.qpos[sim.object_qpos[2]] - half_h
    assert abs(low - table.top_m) < 0.005, low
    assert np.linalg.norm(data.qvel[sim.object_dof]) < 0.01


def test_finger_gains_scale_each_hands_kp_and_its_damping_by_the_square_root():
    """``build_task_model(finger_gain=(2, 4))``: the left hand's finger actuators get twice the
    hand table's kp, the right hand's four times; the finger hinges' damping (v2's PD damping in
    the joints) sqrt(2) and 2 times; the body's 69 hinges keep theirs."""
    from zerohoi_env import hands

    box = trimesh.creation.box(extents=(0.2, 0.2, 0.2))
    plain, scaled = (
        build_task_model([box], box, np.array([2.0, 0.0, 0.1]), SimConfig.v3(), finger_gain=g) for g in ((1.0, 1.0), (2.0, 4.0))
    )
    m0, m1 = plain.model, scaled.model
    for d, name in enumerate(hands.DOF_NAMES):
        k = 2.0 if d < hands.DOFS_PER_HAND else 4.0
        a0, a1 = m0.actuator(name), m1.actuator(name)
        assert a0.gainprm[0] == pytest.approx(hands.DOF_KP[d]) and a1.gainprm[0] == pytest.approx(k * hands.DOF_KP[d])
        assert a1.biasprm[1] == pytest.approx(-k * hands.DOF_KP[d])
        assert a1.forcerange[1] == pytest.approx(hands.DOF_FORCE_LIMIT_NM[d])
        dof0, dof1 = m0.jnt_dofadr[m0.joint(name).id], m1.jnt_dofadr[m1.joint(name).id]
        assert m0.dof_damping[dof0] == pytest.approx(hands.DOF_KD[d]) and m1.dof_damping[dof1] == pytest.approx(
            np.sqrt(k) * hands.DOF_KD[d]
        )
    body = np.setdiff1d(np.arange(m0.nu), [m0.actuator(n).id for n in hands.DOF_NAMES])
    np.testing.assert_array_equal(m0.actuator_gainprm[body], m1.actuator_gainprm[body])
    np.testing.assert_array_equal(m0.dof_damping[plain.hinge_dof], m1.dof_damping[scaled.hinge_dof])
