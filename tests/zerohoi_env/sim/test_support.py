"""The ground's share of the inverse dynamics (sim.support): feet found, wrenches by statics, balance."""

import mujoco
import numpy as np
import pytest

from zerohoi_env.envs.registration import make_env
from zerohoi_env.sim.feedforward import FeedforwardConfig, feedforward_offsets
from zerohoi_env.sim.model import SimConfig, build_task_model
from zerohoi_env.sim.reference import prepare_reference
from zerohoi_env.sim.support import BalanceGains, Support, pelvis_wrench
from zerohoi_env.tasks import TaskBundle

G = 9.81


@pytest.fixture(scope="module")
def standing():
    """The WoodenBoxRaise body at its first (standing, both feet down) reference frame."""
    bundle = TaskBundle.load("WoodenBoxRaise")
    sim = build_task_model(bundle.collision, bundle.object_mesh, bundle.reference.object_pos[0], SimConfig.v1())
    ref = prepare_reference(bundle.reference, sim)
    data = mujoco.MjData(sim.model)
    data.qpos[:] = ref.qpos[0]
    mujoco.mj_forward(sim.model, data)
    return sim, ref, data


def _body_mass(sim) -> float:
    m = sim.model
    return float(m.body_subtreemass[sim.body_ids[0]])


def test_both_feet_carry_a_standing_body_and_its_weight_goes_to_the_floor(standing):
    sim, _, data = standing
    support = Support(sim)
    names = sorted(sim.model.body(b).name for b, _ in support.contact_points(data))
    assert names == ["L_Ankle", "L_Toe", "R_Ankle", "R_Toe"]
    # A static body: the root needs exactly its weight, upward, and the moment of that weight.
    m = sim.model
    still = mujoco.MjData(m)
    still.qpos[:] = data.qpos
    flags = m.opt.disableflags
    m.opt.disableflags = flags | mujoco.mjtDisableBit.mjDSBL_CONTACT
    try:
        mujoco.mj_inverse(m, still)  # qvel = qacc = 0, no contacts: gravity alone (the object is a separate body)
    finally:
        m.opt.disableflags = flags
    root = still.qfrc_inverse[sim.root_dof]
    assert root[2] == pytest.approx(_body_mass(sim) * G, rel=1e-6)
    reaction = support.ground_reaction(still, root)
    # The feet's wrench gives the root what it needs: the root rows of tau = ID - J_c^T w vanish.
    np.testing.assert_allclose(reaction[sim.root_dof], root, atol=1e-6 * root[2])


def test_stance_torques_do_the_virtual_work_of_the_pelvis_wrench(standing):
    """Statics, checked by virtual work: for any motion that keeps the feet planted (J_c dq = 0),
    the hinge torques' work equals the work of the wrench on the pelvis."""
    sim, _, data = standing
    support = Support(sim)
    m = sim.model
    wrench_world = np.array([30.0, -20.0, 50.0, 4.0, 6.0, -3.0])
    tau = support.stance_torques(data, wrench_world)
    points = support.contact_points(data)
    jac = np.zeros((6 * len(points), m.nv))
    for k, (body, point) in enumerate(points):
        mujoco.mj_jac(m, data, jac[6 * k : 6 * k + 3], jac[6 * k + 3 : 6 * k + 6], point, body)
    dofs = np.concatenate([sim.root_dof, sim.hinge_dof])
    _, s, vt = np.linalg.svd(jac[:, dofs])
    null = vt[np.sum(s > 1e-9) :]
    rng = np.random.default_rng(0)
    for _ in range(3):
        dq = null.T @ rng.standard_normal(len(null))
        r = np.empty(9)
        mujoco.mju_quat2Mat(r, data.xquat[sim.body_ids[0]])
        # The free joint's velocity: world linear, then angular in the pelvis frame.
        pelvis_work = wrench_world[:3] @ dq[:3] + wrench_world[3:] @ (r.reshape(3, 3) @ dq[3:6])
        assert tau @ dq[6:] == pytest.approx(pelvis_work, rel=1e-6, abs=1e-9)


def test_no_foot_on_the_floor_means_no_ground_reaction(standing):
    sim, ref, _ = standing
    data = mujoco.MjData(sim.model)
    data.qpos[:] = ref.qpos[0]
    data.qpos[sim.root_qpos[2]] += 0.2  # 20 cm up: in flight
    mujoco.mj_forward(sim.model, data)
    support = Support(sim)
    assert support.contact_points(data) == []
    np.testing.assert_array_equal(support.ground_reaction(data, np.ones(6)), np.zeros(sim.model.nv))


def test_pelvis_wrench_is_a_spring_damper():
    g = BalanceGains(position_n_per_m=100.0, velocity_n_s_per_m=10.0, rotation_nm_per_rad=5.0, angular_velocity_nm_s_per_rad=2.0)
    w = pelvis_wrench(np.array([0.1, 0, 0]), np.array([0, 1.0, 0]), np.array([0, 0, 0.2]), np.array([0.5, 0, 0]), g)
    np.testing.assert_allclose(w, [10.0, 10.0, 0.0, 1.0, 0.0, 1.0])


def test_the_supported_feedforward_keeps_the_heavy_ball_that_the_arms_only_one_drops():
    """YogaBallHold (8.7 kg ball held in front): with only the arms' inverse dynamics the free-root
    zero action leans forward and falls (body deviation at step 38); with the legs' torques from
    the ground reaction it stands and keeps the ball (benchmarks/README.md)."""
    ends = {}
    for support in (False, True):
        env = make_env("YogaBallHold", feedforward=FeedforwardConfig(support=support))
        env.reset(seed=0)
        steps, info, term = 0, {}, False
        while not term:
            _, _, term, trunc, info = env.step(np.zeros(env.action_space.shape))
            steps += 1
            if trunc:
                break
        ends[support] = (term, info["object_pos_err_m"])
        env.close()
    assert ends[False][0]  # fell
    assert not ends[True][0] and ends[True][1] < 0.10


def test_support_leaves_the_arms_and_moves_the_legs(standing):
    sim, ref, _ = standing
    bundle = TaskBundle.load("WoodenBoxRaise")
    verts = bundle.reference.object_vertices(bundle.object_mesh.vertices)
    arms = feedforward_offsets(sim, ref, verts, (True, True), FeedforwardConfig())
    full = feedforward_offsets(sim, ref, verts, (True, True), FeedforwardConfig(support=True))
    names = [sim.model.joint(sim.model.dof_jntid[d]).name for d in sim.hinge_dof]
    arm = np.array([any(k in n for k in ("Thorax", "Shoulder", "Elbow", "Wrist", "Hand")) for n in names])
    np.testing.assert_allclose(full[:, arm], arms[:, arm], atol=1e-12)
    legs = np.array([any(k in n for k in ("Hip", "Knee", "Ankle")) for n in names])
    assert np.abs(full - arms)[:, legs].max() > 0.01
