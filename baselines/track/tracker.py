"""``track``: a training-free physics tracker by sampling-based model-predictive control.

At every 30 Hz control step the tracker chooses the humanoid's PD targets as the reference hinge
angles of the coming frames plus an *offset plan*, found by predictive sampling, the simplest
planner of MuJoCo MPC (Howell et al. 2022, google-deepmind/mujoco_mpc,
``mjpc/planners/sampling/planner.cc``): the nominal plan is a few knots of offsets spread over the
horizon (piecewise linear between them); ``num_samples - 2`` Gaussian perturbations of it plus the
nominal itself and the zero plan (reference plus hold offsets alone, so a poor plan found on a
short horizon is dropped again: BoxHold 107 -> 6.7 cm, ``test`` preset) are rolled out from the current state (:mod:`baselines.track.engine`), each is
scored by the cost of :mod:`baselines.track.cost` (the env's own reward terms plus object, grip
and balance terms), the best becomes the nominal, the first step of it is executed, and the plan
is shifted one step forward in time (the knots resampled at ``t + 1``, the last one held). Sampling
offline from a reference instead of learning a policy is SAMCON's idea (Liu et al., "Sampling-based
contact-rich motion control", SIGGRAPH 2010; "Guided learning of control graphs for physics-based
characters", TOG 2016); MJPC's humanoid tracking task scores its candidates on mocap the same way.

Two things the plain reference cannot give, added deterministically to the PD targets:

* *squeeze*: the reference palms sit on the object's surface, so PD playback holds it by friction
  only and drops it. In the frames where a labelled hand touches the object in the reference (its
  hand point within 5 cm of the surface), that hand's target is moved ``squeeze_m`` into the
  object along the inward surface normal, mapped to the arm's hinges by damped least squares on
  the hand Jacobian at the reference pose;
* *balance* is left to the cost (centre of mass over the feet, pelvis height, the env's fall rule).

With ``TrackerConfig(fingers=True)`` the simulated body is the articulated-hand one (the latest env's
``SimConfig.v4()``): the 42 finger PD targets are the bundle's finger targets plus, per
hand, a *grip* scalar times its closing direction (every flex hinge toward its upper limit), held
at ``grip_contact`` in the hand's reference contact frames and, with ``grip_noise``, sampled as one
extra plan column per hand (cheap: 2 columns next to the body's 69).

Determinism: one ``numpy`` generator seeded with ``seed`` draws the initial-state noise and every
candidate's noise; rollouts are per-candidate single-threaded C, so the output is bit-identical
for a seed. Resumability: every ``checkpoint_every`` steps the plan, the generator state, the
simulator's full integration state and the output so far are written atomically to the
checkpoint; a resumed run continues exactly where the uninterrupted one would be.
"""

from __future__ import annotations

import dataclasses
import json
import os
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
import trimesh

from baselines.track.config import TrackerConfig
from baselines.track.cost import OBJECT, Targets, entity_velocities, fallen, step_costs
from baselines.track.engine import STATE_SPEC, MujocoRolloutEngine, RolloutEngine, SensorLayout, tracking_model
from zerohoi_env import hands
from zerohoi_env import rewards as rw
from zerohoi_env.envs.registration import VERSION
from zerohoi_env.envs.track import TrackConfig, version_defaults
from zerohoi_env.motion import HOIMotion
from zerohoi_env.sim.feedforward import feedforward_offsets
from zerohoi_env.sim.model import HINGE_AXES, NUM_HINGES, SimConfig, bundle_model
from zerohoi_env.sim.reference import ReferenceArrays, hinges_to_local_rot, prepare_reference
from zerohoi_env.skeleton import BODY_INDEX, FOOT_JOINTS, L_HAND, NUM_BODIES, R_HAND
from zerohoi_env.tasks import TaskBundle

METHOD = "track"
RESIDUAL_SCALE_RAD = 0.5  # the env's residual action scale: offsets / this = the env's action
SUCCESS_OBJECT_ERR_M = 0.10
HAND_CONTACT_M = 0.05  # CP's threshold: a reference hand this close to the surface holds the object
SQUEEZE_DAMPING_M = 0.05
ARM_CHAINS = {side: [f"{side}_{part}" for part in ("Thorax", "Shoulder", "Elbow", "Wrist", "Hand")] for side in "LR"}
SPINE = ["Torso", "Spine", "Chest"]
UPPER_BODY = SPINE + ["Neck", "Head"] + ARM_CHAINS["L"] + ARM_CHAINS["R"]
TERMINATION = TrackConfig()
"""The env's termination distances (m), which ``TrackerConfig.terminate`` applies."""
CHECKPOINT_VERSION = 3  # 2: the squeeze scale column of the plan; 3: the env's termination

EngineFactory = Callable[[mujoco.MjModel, int], RolloutEngine]


@dataclass
class TrackResult:
    motion: HOIMotion  # the simulated frames so far (all of them when ``complete``)
    outcome: dict  # success, fell, unstable, frames, final object error, attempts, seconds, s_per_sim_s (this call's wall seconds per simulated second of the clip)
    complete: bool


# ---------------------------------------------------------------------- pure helpers
def foot_travel_m(joints: np.ndarray) -> float:
    """How far (m) any foot joint of a (T, 24, 3) joint path gets horizontally from its first frame."""
    feet = np.asarray(joints)[:, FOOT_JOINTS, :2]
    return float(np.linalg.norm(feet - feet[:1], axis=-1).max())


def knot_times(horizon_steps: int, num_knots: int) -> np.ndarray:
    """Knot positions (in steps) spread over the horizon; one knot is a constant plan."""
    return np.linspace(0.0, horizon_steps - 1, num_knots) if num_knots > 1 else np.zeros(1)


def interpolation_matrix(times: np.ndarray, knots: np.ndarray) -> np.ndarray:
    """(len(times), K) weights of the piecewise-linear plan through ``knots`` at ``times``,
    holding the end values outside them."""
    eye = np.eye(len(knots))
    return np.stack([np.interp(times, knots, eye[k]) for k in range(len(knots))], axis=1)


def arm_masks() -> np.ndarray:
    """(69,) bool: hinges of the thoraxes, shoulders, elbows, wrists and hands."""
    arm = {BODY_INDEX[n] for chain in ARM_CHAINS.values() for n in chain}
    return np.repeat([b in arm for b in range(1, NUM_BODIES)], len(HINGE_AXES))


def hand_contact_frames(ref: ReferenceArrays, mesh: trimesh.Trimesh, hands: tuple[bool, bool]) -> np.ndarray:
    """(T, 2) bool: the reference hand is within ``HAND_CONTACT_M`` of the object surface and the
    task labels that hand as holding the object."""
    from metrics.cp import hand_surface_signed_distance

    dist = hand_surface_signed_distance(ref.body_pos, mesh, ref.object_pos, ref.object_quat)
    return (dist < HAND_CONTACT_M) & np.asarray(hands)[None]


# ---------------------------------------------------------------------- problem set-up
@dataclass
class Problem:
    """Everything fixed for one task: models, reference, targets and the squeeze offsets."""

    bundle: TaskBundle
    sim: object
    model: mujoco.MjModel
    layout: SensorLayout
    ref: ReferenceArrays
    targets: Targets
    base: np.ndarray  # (T, 69) rad: the zero action's body targets (reference hinges + feedforward)
    squeeze: np.ndarray  # (T, 69) rad added to them by the hold offsets
    hold_grip: np.ndarray  # (T, 2) grip of the left/right hand in the zero plan (fingered body)
    labels: rw.ContactLabels
    reward_weights: rw.RewardWeights

    @property
    def last(self) -> int:
        return self.ref.num_frames - 1

    @property
    def fingered(self) -> bool:
        return bool(self.sim.finger_qpos.size)

    @property
    def actuated_qpos(self) -> np.ndarray:
        """qpos addresses of the PD hinges in actuator order (the body's 69, then the fingers')."""
        return np.concatenate([self.sim.hinge_qpos, self.sim.finger_qpos]).astype(np.int64)

    @property
    def actuated_dof(self) -> np.ndarray:
        return np.concatenate([self.sim.hinge_dof, self.sim.finger_dof]).astype(np.int64)


def grip_directions() -> np.ndarray:
    """(2, 42) finger-target change per unit grip of the left/right hand: every flex hinge of the
    hand from its relaxed angle to its upper limit (abduction and twist unchanged)."""
    flex = hands.DOF_KIND == "flex"
    side = np.arange(hands.NUM_FINGER_DOFS) // hands.DOFS_PER_HAND
    close = np.where(flex, hands.DOF_UPPER_RAD - hands.RELAXED_ANGLES_RAD, 0.0)
    return np.stack([close * (side == s) for s in range(2)])


def _reference_com(model: mujoco.MjModel, layout: SensorLayout, qpos: np.ndarray) -> np.ndarray:
    data = mujoco.MjData(model)
    out = np.empty((len(qpos), 3))
    for t, q in enumerate(qpos):
        data.qpos[:] = q
        mujoco.mj_forward(model, data)
        out[t] = layout.split(data.sensordata)["com"]
    return out


def squeeze_offsets(
    model: mujoco.MjModel, sim, ref: ReferenceArrays, mesh: trimesh.Trimesh, contact: np.ndarray, squeeze_m: float
) -> np.ndarray:
    """(T, 69) hinge offsets (rad) that move each contacting hand ``squeeze_m`` into the object
    along the inward normal of the nearest surface point, by damped least squares on the arm's
    Jacobian at the reference pose."""
    out = np.zeros((ref.num_frames, NUM_HINGES))
    if squeeze_m <= 0.0 or not contact.any():
        return out
    data = mujoco.MjData(model)
    jac = np.zeros((3, model.nv))
    hinge_of_dof = {int(dof): i for i, dof in enumerate(sim.hinge_dof)}
    dofs_of = lambda names: [int(model.jnt_dofadr[model.joint(f"{n}_{a}").id]) for n in names for a in HINGE_AXES]  # noqa: E731
    for t in np.flatnonzero(contact.any(axis=1)):
        data.qpos[:] = ref.qpos[t]
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        for k, (side, hand) in enumerate((("L", L_HAND), ("R", R_HAND))):
            if not contact[t, k]:
                continue
            body = sim.body_ids[hand]
            local = ref.object_rotmat[t].T @ (data.xpos[body] - ref.object_pos[t])
            _, _, face = trimesh.proximity.closest_point(mesh, local[None])
            inward = -(ref.object_rotmat[t] @ mesh.face_normals[face[0]])
            mujoco.mj_jacBody(model, data, jac, None, body)
            dofs = dofs_of(ARM_CHAINS[side])
            j = jac[:, dofs]
            dq = j.T @ np.linalg.solve(j @ j.T + SQUEEZE_DAMPING_M**2 * np.eye(3), squeeze_m * inward)
            out[t, [hinge_of_dof[d] for d in dofs]] += dq
    return out


def base_targets(sim, ref: ReferenceArrays, bundle: TaskBundle, config: TrackerConfig) -> np.ndarray:
    """(T, 69) the body's PD targets of the zero action: the reference hinges (the bundle's drive's,
    ``ReferenceArrays.hinge_target``), plus (with ``config.feedforward``) the offsets of
    :mod:`zerohoi_env.sim.feedforward` as the latest env's residual base has them (its grip rule),
    the legs' with ``config.support`` and a seat's share of the ground reaction with
    ``config.seat_support``."""
    if not config.feedforward:
        return ref.hinge_target
    verts = bundle.reference.object_vertices(bundle.object_mesh.vertices)
    sides = (bool(bundle.hand_contact.get("left")), bool(bundle.hand_contact.get("right")))
    ff = dataclasses.replace(version_defaults(VERSION)[1], support=config.support, seat=config.seat_support)
    return ref.hinge_target + feedforward_offsets(sim, ref, verts, sides, ff)


def build_problem(
    bundle: TaskBundle, config: TrackerConfig, reward_weights: rw.RewardWeights | None = None, sim_config: SimConfig | None = None
) -> Problem:
    """The task's models and targets; ``sim_config`` defaults to the env's body: the latest env's
    (``SimConfig.v4()``) with fingers, ``SimConfig()`` (v0's) without."""
    sim_config = sim_config or (version_defaults(VERSION)[0] if config.fingers else SimConfig())
    if sim_config.fingers != config.fingers:
        raise ValueError(f"sim_config: fingers={sim_config.fingers} but the tracker's config has fingers={config.fingers}")
    sim = bundle_model(bundle, sim_config)
    model, layout = tracking_model(sim)
    ref = prepare_reference(bundle.reference, sim, bundle.finger_targets if sim_config.fingers else None, bundle.drive)
    contact = hand_contact_frames(ref, bundle.object_mesh, (bool(bundle.hand_contact.get("left")), bool(bundle.hand_contact.get("right"))))
    cat = lambda body, obj: np.concatenate([body, obj[:, None]], axis=1)  # noqa: E731
    targets = Targets(
        pos=cat(ref.body_pos, ref.object_pos),
        quat=cat(ref.body_quat, ref.object_quat),
        vel=cat(ref.body_vel, ref.object_vel),
        angvel=cat(ref.body_angvel, ref.object_angvel),
        com=_reference_com(model, layout, ref.qpos),
        hand_contact=contact,
    )
    return Problem(
        bundle=bundle,
        sim=sim,
        model=model,
        layout=layout,
        ref=ref,
        targets=targets,
        base=base_targets(sim, ref, bundle, config),
        squeeze=squeeze_offsets(model, sim, ref, bundle.object_mesh, contact, config.squeeze_m),
        hold_grip=config.grip_contact * contact.astype(np.float64),
        labels=rw.ContactLabels.from_lists(bundle.contact, bundle.separate),
        reward_weights=reward_weights or rw.RewardWeights(),
    )


# ---------------------------------------------------------------------- the loop's state
@dataclass
class TrackState:
    """What the control loop carries from one step to the next (and what a checkpoint holds)."""

    t: int
    knots: np.ndarray  # (K, 70) offset plan: 69 hinge offsets (rad), then the squeeze scale (K, 72
    # with fingers: the two grips before the squeeze column)
    rng: np.random.Generator
    sim_state: np.ndarray  # mjSTATE_INTEGRATION of the simulated humanoid
    prev_pos: np.ndarray  # (25, 3) entity positions at the last step
    prev_vel: np.ndarray  # (25, 3)
    qpos_log: list
    force_log: list
    mpjpe_log: list
    fell: bool = False
    unstable: bool = False
    termination: str = ""  # where the env's episode would have ended: "fall", "body_deviation", "object_deviation"

    @property
    def stopped(self) -> bool:
        return self.unstable or bool(self.termination)


def _get_state(model, data) -> np.ndarray:
    out = np.empty(mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_INTEGRATION))
    mujoco.mj_getState(model, data, out, mujoco.mjtState.mjSTATE_INTEGRATION)
    return out


def initial_state(problem: Problem, config: TrackerConfig, seed: int, init_noise: float) -> TrackState:
    """The reference's first frame (root, hinges at their PD targets, ``ReferenceArrays.qpos_drive``;
    finite-difference velocities, object), with
    seeded Gaussian noise of std ``init_noise`` (rad, rad/s) on the hinges, as the env does."""
    m, ref = problem.model, problem.ref
    rng = np.random.default_rng(seed)
    data = mujoco.MjData(m)
    data.qpos[:] = ref.qpos_drive[0]
    data.qvel[:] = ref.qvel_drive[0]
    qadr, dadr = problem.actuated_qpos, problem.actuated_dof
    if init_noise > 0:  # as the env: every PD hinge (the fingers' too)
        data.qpos[qadr] += rng.normal(0.0, init_noise, len(qadr))
        data.qvel[dadr] += rng.normal(0.0, init_noise, len(dadr))
    data.ctrl[:] = data.qpos[qadr]
    mujoco.mj_forward(m, data)
    sensors = problem.layout.split(data.sensordata)
    return TrackState(
        t=0,
        knots=np.zeros((config.num_knots, NUM_HINGES + 2 * problem.fingered + 1)),
        rng=rng,
        sim_state=_get_state(m, data),
        prev_pos=sensors["pos"].copy(),
        prev_vel=problem.targets.vel[0].copy(),
        qpos_log=[data.qpos.copy()],
        force_log=[sensors["force"].copy()],
        mpjpe_log=[],
    )


def save_checkpoint(path: Path, state: TrackState, stamp: dict) -> None:
    """Write ``state`` atomically (temp file in the same folder, then rename)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    arrays = {
        "t": np.int64(state.t),
        "knots": state.knots,
        "sim_state": state.sim_state,
        "prev_pos": state.prev_pos,
        "prev_vel": state.prev_vel,
        "qpos_log": np.asarray(state.qpos_log),
        "force_log": np.asarray(state.force_log),
        "mpjpe_log": np.asarray(state.mpjpe_log, dtype=np.float64),
        "flags": np.array([state.fell, state.unstable]),
        "termination": np.array(state.termination),
        "rng": np.array(json.dumps(state.rng.bit_generator.state)),
        "stamp": np.array(json.dumps(stamp, sort_keys=True)),
    }
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            np.savez(f, **arrays)
        os.replace(tmp, path)
    except BaseException:
        os.unlink(tmp)
        raise


def load_checkpoint(path: Path, stamp: dict) -> TrackState:
    with np.load(path, allow_pickle=False) as z:
        found = json.loads(str(z["stamp"]))
        if found != stamp:
            raise ValueError(f"checkpoint {path}: made for {found}, not for {stamp}; delete it or pass another path")
        rng = np.random.default_rng()
        rng.bit_generator.state = json.loads(str(z["rng"]))
        fell, unstable = (bool(x) for x in z["flags"])
        return TrackState(
            t=int(z["t"]),
            knots=z["knots"].copy(),
            rng=rng,
            sim_state=z["sim_state"].copy(),
            prev_pos=z["prev_pos"].copy(),
            prev_vel=z["prev_vel"].copy(),
            qpos_log=list(z["qpos_log"]),
            force_log=list(z["force_log"]),
            mpjpe_log=list(z["mpjpe_log"]),
            fell=fell,
            unstable=unstable,
            termination=str(z["termination"]),
        )


# ---------------------------------------------------------------------- one control step
class Planner:
    """Predictive sampling over the offset plan; holds the engine and the fixed matrices."""

    def __init__(self, problem: Problem, config: TrackerConfig, engine: RolloutEngine):
        self.p, self.c, self.engine = problem, config, engine
        self.nsub = problem.sim.substeps
        self.fps = problem.ref.fps
        times = knot_times(config.horizon_steps, config.num_knots)
        self.interp = interpolation_matrix(np.arange(config.horizon_steps, dtype=float), times)  # (H, K)
        self.shift = interpolation_matrix(np.minimum(times + 1.0, config.horizon_steps - 1), times)  # (K, K)
        self.times = times
        self._interp = {config.horizon_steps: self.interp}
        self.noise_std = np.where(arm_masks(), config.arm_noise_std_rad, config.body_noise_std_rad)
        self.body_cols = ~arm_masks()
        ref = problem.ref
        # The plan's last column scales the hold offsets (squeeze, hold grip): offset 0 is the
        # zero plan (scale 1), -1 the PD playback plan (the env's zero action).
        self.hinge, self.squeeze, self.hold = problem.base, problem.squeeze, problem.hold_grip
        self.grip = None
        if problem.fingered:
            self.noise_std = np.append(self.noise_std, [config.grip_noise, config.grip_noise])
            self.body_cols = np.append(self.body_cols, [False, False])
            self.grip = grip_directions()
            self.finger_lo, self.finger_hi = hands.DOF_LOWER_RAD, hands.DOF_UPPER_RAD
            self.finger_target = ref.finger_target
        self.ncols = len(self.noise_std) + 1
        self.safeguard = config.lookahead_steps > 0
        m, sim = problem.model, problem.sim
        hinge_of_dof = {int(dof): i for i, dof in enumerate(sim.hinge_dof)}
        self.arm_dofs = [[int(m.jnt_dofadr[m.joint(f"{n}_{a}").id]) for n in ARM_CHAINS[side] for a in HINGE_AXES] for side in "LR"]
        self.arm_hinges = [[hinge_of_dof[d] for d in dofs] for dofs in self.arm_dofs]

    def window(self, t: int, horizon: int | None = None) -> np.ndarray:
        return np.minimum(np.arange(t + 1, t + 1 + (horizon or self.c.horizon_steps)), self.p.last)

    def interpolation(self, horizon: int) -> np.ndarray:
        """(horizon, K) plan weights; past the planning horizon the last knot is held."""
        if horizon not in self._interp:
            self._interp[horizon] = interpolation_matrix(np.arange(horizon, dtype=float), self.times)
        return self._interp[horizon]

    def pd_plan(self) -> np.ndarray:
        """(K, ncols) the PD playback plan: no offsets, hold offsets scaled to zero."""
        out = np.zeros((self.c.num_knots, self.ncols))
        out[:, -1] = -1.0
        return out

    def controls(self, frames: np.ndarray, offsets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """PD targets (..., H, nu) of plan offsets (..., H, 70 or 72) over ``frames``, and the env's
        residual action (the targets' offset from the env's base, divided by its scale) for the
        body's hinges (the plan's hinge offsets: the squeeze is not counted) and the fingers'."""
        scale = 1.0 + offsets[..., -1:]
        body = self.hinge[frames] + scale * self.squeeze[frames] + offsets[..., :NUM_HINGES]
        if self.grip is None:
            return body, offsets[..., :NUM_HINGES] / RESIDUAL_SCALE_RAD
        grip = scale * self.hold[frames] + offsets[..., NUM_HINGES:-1]
        fingers = np.clip(self.finger_target[frames] + grip @ self.grip, self.finger_lo, self.finger_hi)
        action = np.concatenate([offsets[..., :NUM_HINGES], fingers - self.finger_target[frames]], axis=-1) / RESIDUAL_SCALE_RAD
        return np.concatenate([body, fingers], axis=-1), action

    def evaluate(
        self, state: TrackState, candidates: np.ndarray, full_state: np.ndarray, warmstart: np.ndarray, horizon: int | None = None
    ) -> np.ndarray:
        """(S,) cost of candidate plans (S, K, 70 or 72) from the current state over ``horizon``
        steps (default: the planning horizon)."""
        horizon = horizon or self.c.horizon_steps
        frames = self.window(state.t, horizon)
        offsets = np.einsum("hk,skj->shj", self.interpolation(horizon), candidates)
        ctrl, action = self.controls(frames, offsets)
        _, sens = self.engine.rollout(full_state, np.repeat(ctrl, self.nsub, axis=1), warmstart)
        sensors = self.p.layout.split(sens[:, self.nsub - 1 :: self.nsub])
        vel, vel_before = entity_velocities(sensors["pos"], state.prev_pos, state.prev_vel, self.fps)
        cost, _ = step_costs(
            sensors,
            vel,
            vel_before,
            action,
            self.p.targets.window(frames),
            self.p.labels,
            self.p.reward_weights,
            self.c.weights,
        )
        return cost.sum(axis=1)

    def hand_noise_map(self, data: mujoco.MjData) -> np.ndarray:
        """(6, 69) hinge offsets per metre of left/right hand displacement (x, y, z), by damped
        least squares on each arm's Jacobian at the current state."""
        m = self.p.model
        out = np.zeros((6, len(self.noise_std)))
        jac = np.zeros((3, m.nv))
        for k, hand in enumerate((L_HAND, R_HAND)):
            mujoco.mj_jacBody(m, data, jac, None, self.p.sim.body_ids[hand])
            j = jac[:, self.arm_dofs[k]]
            out[3 * k : 3 * k + 3, self.arm_hinges[k]] = np.linalg.solve(j @ j.T + SQUEEZE_DAMPING_M**2 * np.eye(3), j)
        return out

    def body_noise_scale(self, state: TrackState) -> float:
        """The factor on the body's (non-arm) noise: the last step's MPJPE over
        ``body_noise_full_mpjpe_m``, clipped to ``[body_noise_min_fraction, 1]`` (1 before the
        first step). A planted foot that nothing asked to move slides under the legs' noise, but
        that noise is also what recovers a push."""
        if not state.mpjpe_log:
            return 1.0
        return float(np.clip(state.mpjpe_log[-1] / self.c.body_noise_full_mpjpe_m, self.c.body_noise_min_fraction, 1.0))

    def sample_noise(self, state: TrackState, num: int, data: mujoco.MjData) -> np.ndarray:
        """(num, K, ncols) knot noise; the squeeze column's is drawn last (none at std 0)."""
        knots = self.c.num_knots
        std = np.where(self.body_cols, self.body_noise_scale(state) * self.noise_std, self.noise_std)
        noise = state.rng.standard_normal((num, knots, len(self.noise_std))) * std
        if self.c.hand_noise_m > 0.0:
            hand = state.rng.standard_normal((num, knots, 6)) * self.c.hand_noise_m
            noise = noise + hand @ self.hand_noise_map(data)
        column = np.zeros((num, knots, 1))
        if self.c.squeeze_noise > 0.0:
            column = state.rng.standard_normal((num, knots, 1)) * self.c.squeeze_noise
        return np.concatenate([noise, column], axis=-1)

    def plan(self, state: TrackState, data: mujoco.MjData) -> np.ndarray:
        """The best plan (K, ncols) found around ``state.knots``; the nominal and the zero plan (the
        reference plus the hold offsets alone) are always candidates, so the chosen plan is never
        worse than either over the horizon. With the safeguard the PD plan is one too, and the
        choice is made over the longer horizon among the best few, the zero and the PD plan."""
        m = self.p.model
        full = np.empty(mujoco.mj_stateSize(m, STATE_SPEC))
        mujoco.mj_getState(m, data, full, STATE_SPEC)
        warm = data.qacc_warmstart.copy()
        nominal = state.knots
        fixed = [nominal, np.zeros_like(nominal)] + ([self.pd_plan()] if self.safeguard else [])
        for _ in range(self.c.iterations):
            noise = self.sample_noise(state, self.c.num_samples - len(fixed), data)
            candidates = np.concatenate([np.stack(fixed), nominal[None] + noise])
            costs = self.evaluate(state, candidates, full, warm)
            if not self.safeguard:
                nominal = candidates[int(np.argmin(costs))]
            else:
                best = np.argsort(costs, kind="stable")[: self.c.lookahead_top]
                pick = np.concatenate([best, [i for i in (1, 2) if i not in best]]).astype(np.int64)
                longer = self.evaluate(state, candidates[pick], full, warm, self.c.horizon_steps + self.c.lookahead_steps)
                nominal = candidates[pick[int(np.argmin(longer))]]
            fixed[0] = nominal
        return nominal

    def step(self, state: TrackState, data: mujoco.MjData) -> None:
        """Plan, execute one 30 Hz step on ``data`` and advance ``state`` in place."""
        self.execute(state, data, self.plan(state, data))

    def execute(self, state: TrackState, data: mujoco.MjData, best: np.ndarray) -> None:
        """Execute the first 30 Hz step of the plan ``best`` (K, ncols) on ``data``; advance ``state``."""
        m = self.p.model
        frames = self.window(state.t)
        data.ctrl[:] = self.controls(frames[:1], (self.interp[0] @ best)[None])[0][0]
        mujoco.mj_step(m, data, nstep=self.nsub)
        state.t += 1
        if not (np.isfinite(data.qpos).all() and np.isfinite(data.qvel).all()):
            state.unstable = True
        sensors = self.p.layout.split(data.sensordata)
        pos = sensors["pos"].copy()
        state.prev_vel = (pos - state.prev_pos) * self.fps
        state.prev_pos = pos
        state.fell |= bool(fallen(pos[None, None], sensors["floor"][None, None])[0, 0])
        if self.c.terminate and not state.termination:
            # The env's rules (HOITrackEnv), in its order: a fall, then a body, then the object off its reference.
            target = self.p.targets.pos[state.t]
            if state.fell:
                state.termination = "fall"
            elif np.linalg.norm(pos[:NUM_BODIES] - target[:NUM_BODIES], axis=-1).max() > TERMINATION.termination_distance_m:
                state.termination = "body_deviation"
            elif np.linalg.norm(pos[OBJECT] - target[OBJECT]) > TERMINATION.object_termination_distance_m:
                state.termination = "object_deviation"
        state.knots = self.shift @ best
        state.sim_state = _get_state(m, data)
        state.qpos_log.append(data.qpos.copy())
        state.force_log.append(sensors["force"].copy())
        state.mpjpe_log.append(float(np.linalg.norm(pos[:NUM_BODIES] - self.p.targets.pos[state.t, :NUM_BODIES], axis=-1).mean()))


# ---------------------------------------------------------------------- output
def to_motion(problem: Problem, state: TrackState, meta: dict) -> HOIMotion:
    """The simulated frames as an ``HOIMotion`` in ``HOITrackEnv.rollout_motion()``'s form."""
    sim = problem.sim
    q = np.asarray(state.qpos_log)
    obj_q = q[:, sim.object_qpos[3:]]
    hand_rot = None
    if problem.fingered:
        from zerohoi_env.sim.hands import finger_hinges_to_hand_rot

        hand_rot = finger_hinges_to_hand_rot(q[:, sim.finger_qpos])
    return HOIMotion(
        fps=problem.ref.fps,
        root_pos=q[:, sim.root_qpos[:3]].copy(),
        local_rot=hinges_to_local_rot(q[:, sim.root_qpos[3:]], q[:, sim.hinge_qpos]),
        object_pos=q[:, sim.object_qpos[:3]].copy(),
        object_rot=obj_q / np.linalg.norm(obj_q, axis=1, keepdims=True),
        contact_forces=np.asarray(state.force_log),
        hand_rot=hand_rot,
        meta=meta,
    )


def outcome(problem: Problem, state: TrackState) -> dict:
    q = np.asarray(state.qpos_log)
    err = float(np.linalg.norm(q[-1, problem.sim.object_qpos[:3]] - problem.ref.object_pos[len(q) - 1]))
    return {
        "success": bool(not state.fell and not state.stopped and err < SUCCESS_OBJECT_ERR_M),
        "fell": state.fell,
        "unstable": state.unstable,
        "termination": state.termination,
        "frames": len(q),
        "object_err_final_m": err,
        "mpjpe_sim_mm": 1000.0 * float(np.mean(state.mpjpe_log)) if state.mpjpe_log else 0.0,
    }


def episode_error_m(problem: Problem, state: TrackState) -> float:
    """The whole episode's tracking error: mean object position error plus mean MPJPE (m) over
    the simulated frames; infinite after a fall or a blow-up."""
    if state.fell or state.stopped:
        return float("inf")
    q = np.asarray(state.qpos_log)
    obj = np.linalg.norm(q[:, problem.sim.object_qpos[:3]] - problem.ref.object_pos[: len(q)], axis=-1).mean()
    return float(obj + (np.mean(state.mpjpe_log) if state.mpjpe_log else 0.0))


def pd_episode(problem: Problem, config: TrackerConfig, planner: Planner, seed: int, init_noise: float, end: int) -> TrackState:
    """PD playback (the PD safeguard's plan at every step) from the tracker's own initial state."""
    state = initial_state(problem, config, seed, init_noise)
    data = mujoco.MjData(problem.model)
    mujoco.mj_setState(problem.model, data, state.sim_state, mujoco.mjtState.mjSTATE_INTEGRATION)
    plan = planner.pd_plan()
    while state.t < end and not state.stopped:
        planner.execute(state, data, plan)
    return state


def attempt_path(path: Path, attempt: int) -> Path:
    """The checkpoint of retry ``attempt`` (0: ``path`` itself)."""
    return path if attempt == 0 else path.with_name(f"{path.stem}.attempt{attempt}{path.suffix}")


def _run_episode(
    problem: Problem,
    config: TrackerConfig,
    planner: Planner,
    state: TrackState,
    end: int,
    path: Path | None,
    stamp: dict,
    budget: int | None,
    desc: str | None,
) -> int:
    """Plan and simulate ``state`` on to frame ``end`` (or an early stop, or ``budget`` control
    steps), writing the checkpoint at ``path``; returns the control steps taken."""
    data = mujoco.MjData(problem.model)
    mujoco.mj_setState(problem.model, data, state.sim_state, mujoco.mjtState.mjSTATE_INTEGRATION)
    bar = None
    if desc is not None:
        from tqdm.auto import tqdm

        bar = tqdm(total=end, initial=state.t, desc=desc, unit="step")
    steps = 0
    try:
        while state.t < end and not state.stopped and (budget is None or steps < budget):
            planner.step(state, data)
            steps += 1
            if path is not None and (state.t % config.checkpoint_every == 0 or state.t == end):
                save_checkpoint(path, state, stamp)
            if bar is not None:
                obj_err = np.linalg.norm(state.prev_pos[OBJECT] - problem.targets.pos[state.t, OBJECT])
                bar.set_postfix(mpjpe_mm=f"{1000 * state.mpjpe_log[-1]:.0f}", obj_cm=f"{100 * obj_err:.1f}", refresh=False)
                bar.update(1)
    finally:
        if bar is not None:
            bar.close()
    if path is not None and steps:
        save_checkpoint(path, state, stamp)
    return steps


# ---------------------------------------------------------------------- the public entry point
def track(
    task: str | Path | TaskBundle,
    config: TrackerConfig | None = None,
    seed: int = 0,
    *,
    init_noise: float = 0.0,
    num_frames: int | None = None,
    checkpoint: str | Path | None = None,
    stop_after: int | None = None,
    progress: bool = True,
    engine_factory: EngineFactory = MujocoRolloutEngine,
    reward_weights: rw.RewardWeights | None = None,
) -> TrackResult:
    """Track ``task``'s reference in simulation; the ``track`` baseline.

    Args:
        task: a registered task name, a bundle folder, or a loaded ``TaskBundle``.
        config: planner settings (default ``TrackerConfig.cpu()``; on a reference that takes steps,
            ``config.for_reference``'s: its ``stepping`` settings).
        seed: seeds the initial-state noise and the sampling; same seed, same output (bit for bit).
        init_noise: std (rad, rad/s) of Gaussian noise on the initial hinge angles and velocities.
        num_frames: simulate only the first ``num_frames`` frames (default: the whole reference).
        checkpoint: a ``.npz`` path; resumed from when it exists (it must come from the same task,
            settings and seed), written every ``config.checkpoint_every`` steps and at the end.
        stop_after: return after this many control steps of this call (``complete`` False when
            frames remain), leaving the checkpoint to resume from.
        progress: show a tqdm bar with the current tracking error.
        engine_factory: ``(model, nthread) -> RolloutEngine`` for the candidates' rollouts.
        reward_weights: the env's reward weights (default ``RewardWeights()``).

    Returns:
        ``TrackResult(motion, outcome, complete)``; ``motion.contact_forces`` is the object's
        force on each body (N), ``motion.meta["method"]`` is ``"track"``.
    """
    bundle = task if isinstance(task, TaskBundle) else TaskBundle.load(task)
    config = (config or TrackerConfig.cpu()).for_reference(foot_travel_m(bundle.reference.joints))
    problem = build_problem(bundle, config, reward_weights)
    end = problem.last if num_frames is None else min(int(num_frames), problem.ref.num_frames) - 1
    if end < 1:
        raise ValueError(f"num_frames: expected at least 2, got {num_frames}")
    stamp = {
        "version": CHECKPOINT_VERSION,
        "task": bundle.name,
        "config": config.digest(),
        "seed": int(seed),
        "init_noise": float(init_noise),
        "end": int(end),
    }
    path = Path(checkpoint) if checkpoint is not None else None
    engine = engine_factory(problem.model, config.nthread)
    planner = Planner(problem, config, engine)
    started, steps = time.perf_counter(), 0
    episodes: dict[str, TrackState] = {}
    complete = True
    try:
        for k in range(config.attempts):
            sub = None if path is None else attempt_path(path, k)
            sub_stamp = {**stamp, "attempt": k} if k else stamp
            if sub is not None and sub.exists():
                state = load_checkpoint(sub, sub_stamp)
            else:
                state = initial_state(problem, config, seed, init_noise)
                if k:  # the same start, another sampling stream
                    state.rng = np.random.default_rng([int(seed), k])
            budget = None if stop_after is None else stop_after - steps
            desc = f"track {bundle.name}" + (f" (attempt {k + 1} of {config.attempts})" if k else "")
            steps += _run_episode(problem, config, planner, state, end, sub, sub_stamp, budget, desc if progress else None)
            name = "track" if k == 0 else f"track#{k}"
            episodes[name] = state
            if state.t < end and not state.stopped:
                complete = False
                break
            if config.keep_best and "pd" not in episodes:
                episodes["pd"] = pd_episode(problem, config, planner, seed, init_noise, end)
            if any(outcome(problem, e)["success"] for e in episodes.values()):
                break
    finally:
        if hasattr(engine, "close"):
            engine.close()
    meta = {
        "method": METHOD,
        "task": bundle.name,
        "seed": int(seed),
        "init_noise": float(init_noise),
        "config": dataclasses.asdict(config),
        "simulator": f"mujoco {mujoco.__version__}",
    }
    selected = {}
    if complete and len(episodes) > 1:
        errors = {name: episode_error_m(problem, e) for name, e in episodes.items()}
        # A success first, then the smaller tracking error; both stopped early: the one that went further.
        rank = {name: (not outcome(problem, e)["success"], errors[name], -len(e.qpos_log)) for name, e in episodes.items()}
        chosen = min(rank, key=rank.get)
        state = episodes[chosen]
        selected = {
            "selected": chosen,
            "episode_error_m": errors,
            "episode_frames": {name: len(e.qpos_log) for name, e in episodes.items()},
        }
    seconds = time.perf_counter() - started
    out = outcome(problem, state)
    out.update(selected, attempts=sum(name != "pd" for name in episodes), seconds=seconds)
    # Per simulated second of the clip, every attempt counted (a task tried 3 times costs 3x).
    out["s_per_sim_s"] = seconds / (min(steps, end) / problem.ref.fps) if steps else 0.0
    return TrackResult(motion=to_motion(problem, state, meta), outcome=out, complete=complete)
