"""The ground's share of the inverse dynamics (sim.support): feet found, wrenches by statics, balance."""

import mujoco
import numpy as np
import pytest

from zerohoi_env.envs.registration import make_env
from zerohoi_env.sim.feedforward import FeedforwardConfig, feedforward_offsets
from zerohoi_env.sim.model import SimConfig, build_task_model
from zerohoi_env.sim.reference import prepare_reference
from zerohoi_env.sim.support import FOOT_BODIES, SEAT_BODIES, Support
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


def _static_root_wrench(sim, qpos) -> tuple[mujoco.MjData, np.ndarray]:
    """The data and root wrench of ``qpos`` held still (qvel = qacc = 0) with contacts off: what the
    root needs against gravity alone (the object is a separate body)."""
    m = sim.model
    d = mujoco.MjData(m)
    d.qpos[:] = qpos
    flags = m.opt.disableflags
    m.opt.disableflags = flags | mujoco.mjtDisableBit.mjDSBL_CONTACT
    try:
        mujoco.mj_inverse(m, d)
    finally:
        m.opt.disableflags = flags
    return d, d.qfrc_inverse[sim.root_dof].copy()


def test_both_feet_carry_a_standing_body_and_its_weight_goes_to_the_floor(standing):
    sim, _, data = standing
    support = Support(sim)
    names = sorted(sim.model.body(b).name for b, _ in support.contact_points(data))
    assert names == ["L_Ankle", "L_Toe", "R_Ankle", "R_Toe"]
    # A static body: the root needs exactly its weight, upward, and the moment of that weight.
    still, root = _static_root_wrench(sim, data.qpos)
    assert root[2] == pytest.approx(_body_mass(sim) * G, rel=1e-6)
    reaction = support.ground_reaction(still, root)
    # The feet's wrench gives the root what it needs: the root rows of tau = ID - J_c^T w vanish.
    np.testing.assert_allclose(reaction[sim.root_dof], root, atol=1e-6 * root[2])


def test_the_feet_transmit_the_root_wrench_by_virtual_work(standing):
    """Statics, checked by virtual work: for any motion that keeps the feet planted (J_c dq = 0),
    the generalized force of the contact wrenches does no work, so what the root receives
    (``root_wrench`` . dq_root) equals minus what the leg hinges receive."""
    sim, _, data = standing
    support = Support(sim)
    m = sim.model
    root_wrench = np.array([30.0, -20.0, 700.0, 4.0, 6.0, -3.0])
    reaction = support.ground_reaction(data, root_wrench)
    np.testing.assert_allclose(reaction[sim.root_dof], root_wrench, atol=1e-8)
    points = support.contact_points(data)
    jac = np.zeros((6 * len(points), m.nv))
    for k, (body, point) in enumerate(points):
        mujoco.mj_jac(m, data, jac[6 * k : 6 * k + 3], jac[6 * k + 3 : 6 * k + 6], point, body)
    dofs = np.concatenate([sim.root_dof, sim.hinge_dof])
    _, s, vt = np.linalg.svd(jac[:, dofs])
    null = vt[np.sum(s > 1e-9) :]
    assert len(null) > 6  # the planted feet leave the body many ways to move
    for dq in (null.T @ np.random.default_rng(0).standard_normal((len(null), 3))).T:
        assert reaction[sim.hinge_dof] @ dq[6:] == pytest.approx(-root_wrench @ dq[:6], rel=1e-6, abs=1e-9)


def test_no_foot_on_the_floor_means_no_ground_reaction(standing):
    sim, ref, _ = standing
    data = mujoco.MjData(sim.model)
    data.qpos[:] = ref.qpos[0]
    data.qpos[sim.root_qpos[2]] += 0.2  # 20 cm up: in flight
    mujoco.mj_forward(sim.model, data)
    support = Support(sim)
    assert support.contact_points(data) == []
    np.testing.assert_array_equal(support.ground_reaction(data, np.ones(6)), np.zeros(sim.model.nv))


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


@pytest.fixture(scope="module")
def chair():
    """ChairSit's body and chair (the v2 physics) with the reference's drive."""
    bundle = TaskBundle.load("ChairSit")
    sim = build_task_model(bundle.collision, bundle.object_mesh, bundle.reference.object_pos[0], SimConfig.v2())
    return sim, prepare_reference(bundle.reference, sim, bundle.finger_targets, bundle.drive)


def test_a_seat_carries_the_seated_body_with_its_feet_and_not_before_it_sits(chair):
    """Seated (the last frame): the thighs rest on the chair, which stands on the floor, so they join
    the four foot bodies as supports, and the supports together still give the root the body's
    weight (statics: what a static body needs is its weight, upward). Standing (frame 0) the seat
    option finds the feet alone and gives the same reaction to the last bit."""
    sim, ref = chair
    seated = Support(sim, seat=True)
    d, root = _static_root_wrench(sim, ref.qpos_drive[-1])
    names = sorted(sim.model.body(b).name for b, _ in seated.contact_points(d))
    assert set(names) - set(FOOT_BODIES) == {"L_Hip", "R_Hip"}
    assert set(names) <= set(SEAT_BODIES) | set(FOOT_BODIES)
    assert root[2] == pytest.approx(_body_mass(sim) * G, rel=1e-6)
    np.testing.assert_allclose(seated.ground_reaction(d, root)[sim.root_dof], root, atol=1e-6 * root[2])
    # The legs' share: with the seat the foot bodies pass less of the weight down the legs.
    feet_only = Support(sim).ground_reaction(d, root)
    knees = [sim.model.joint(f"{side}_Knee_{axis}").dofadr[0] for side in "LR" for axis in "xyz"]
    assert np.abs(seated.ground_reaction(d, root)[knees]).sum() < 0.5 * np.abs(feet_only[knees]).sum()
    d0, root0 = _static_root_wrench(sim, ref.qpos_drive[0])
    assert sorted(sim.model.body(b).name for b, _ in seated.contact_points(d0)) == sorted(FOOT_BODIES)
    np.testing.assert_array_equal(seated.ground_reaction(d0, root0), Support(sim).ground_reaction(d0, root0))


def test_a_held_object_is_no_seat(standing):
    """WoodenBoxRaise's box is in the hands, off the floor, on its last frame: no seat there."""
    sim, ref, _ = standing
    d, root = _static_root_wrench(sim, ref.qpos[-1])
    points = Support(sim, seat=True).contact_points(d)
    assert all(sim.model.body(b).name not in SEAT_BODIES for b, _ in points)
