"""``HOITrackEnv``: a PD-controlled MuJoCo humanoid tracks a TaskBundle's human and object reference.

The paper's physics stage on MuJoCo. Make it with ``gymnasium.make("ZeroHOI/Track-v5", task=...)``
or ``gymnasium.make("ZeroHOI/<Name>-v5")`` after ``import zerohoi_env`` (which registers the ids;
``-v0`` is the rigid-hand first release, kept for the policies trained on it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import gymnasium as gym
import mujoco
import numpy as np

from zerohoi_env import rewards as rw
from zerohoi_env.envs import kernel
from zerohoi_env.envs.constants import (
    ACTION_MODES,
    HAND_BODIES,
    KEY_BODIES,
    NON_FOOT_BODIES,
    RUNNING,
    TERMINATIONS,
    UNSTABLE,
    obs_layout,
)
from zerohoi_env.envs.registration import ENV_VERSIONS, VERSION
from zerohoi_env.motion import HOIMotion
from zerohoi_env.sim.contacts import object_forces
from zerohoi_env.sim.feedforward import FeedforwardConfig, feedforward_offsets
from zerohoi_env.sim.grip import GripConfig
from zerohoi_env.sim.model import SimConfig, bundle_model
from zerohoi_env.sim.reference import hinges_to_local_rot, prepare_reference
from zerohoi_env.skeleton import NUM_BODIES
from zerohoi_env.tasks import TaskBundle


def version_defaults(version: int) -> tuple[SimConfig, FeedforwardConfig | None]:
    """The physics and the residual base's feedforward of env version ``version``."""
    if version == 0:
        return SimConfig(), None
    if version == 1:
        return SimConfig.v1(), FeedforwardConfig()
    if version == 2:
        return SimConfig.v2(), FeedforwardConfig(support=True)
    if version == 3:
        return SimConfig.v3(), FeedforwardConfig(support=True, seat=True)
    if version == 4:
        return SimConfig.v4(), FeedforwardConfig(support=True, seat=True)
    if version == 5:
        return SimConfig.v4(), FeedforwardConfig(support=True, seat=True, grip=GripConfig(safety=8.0, line_facing=True))
    raise ValueError(f"version: expected one of {ENV_VERSIONS}, got {version!r}")


@dataclass(frozen=True)
class TrackConfig:
    """Action scales and episode rules: the paper's termination distance (0.5 m) and height
    (0.3 m); ours for the residual scale (0.5 rad per hinge), the object's termination distance
    and the |qacc| bound (rad/s^2 or m/s^2) that declares the simulation unstable."""

    residual_scale_rad: float = 0.5
    absolute_scale_rad: float = math.pi
    termination_distance_m: float = 0.5
    termination_height_m: float = 0.3
    object_termination_distance_m: float = 0.5
    max_abs_qacc: float = 1e6


class HOITrackEnv(gym.Env):
    """Track the human and object reference of a TaskBundle with a PD-controlled humanoid.

    **Action** ``Box(-1, 1, (69,))``: one value per hinge, bodies 1..23 (SMPL order) x (x, y, z)
    intrinsic Euler axes, mapped to the position actuators' targets each 30 Hz step:

    * ``action_mode="residual"`` (default): target = the body's PD-target hinge angles of the next
      frame (the reference's, or a bundle's ``drive``: :attr:`~zerohoi_env.tasks.TaskBundle.drive_or_reference`)
      (v1: plus the feedforward offsets of :mod:`zerohoi_env.sim.feedforward`, ``feedforward``)
      + ``residual_scale_rad`` (0.5) * a. The zero action plays the reference back through the
      PD controllers (the ``pd-playback`` baseline), which gives PPO a sensible starting policy;
      that is why it is the default.
    * ``action_mode="absolute"`` (the paper's): target = ``absolute_scale_rad`` (pi) * a, i.e.
      offset 0 (the zero pose) and scale pi, so any hinge angle is reachable.

    Values are clipped to [-1, 1]; an action of another shape, or with a NaN, is a ``ValueError``.

    **Observation** ``Box(-inf, inf, (344,), float32)``, SI units, vectors expressed in the
    heading frame of the root (world z up, x along the root's horizontal facing direction); "6D"
    is the first two columns of a rotation matrix; "target" values come from the reference's next
    frame (the frame the current action aims at):

    =======  ===================  ======================================================
    index    name                 content
    =======  ===================  ======================================================
    0        root_height          pelvis height above the floor (m)
    1-6      root_rot6d           root orientation in the heading frame (6D)
    7-12     object_rot6d         object orientation in the heading frame (6D)
    13-15    root_linvel          pelvis linear velocity (m/s)
    16-18    object_linvel        object linear velocity (m/s)
    19-21    root_angvel          pelvis angular velocity (rad/s)
    22-24    object_angvel        object angular velocity (rad/s)
    25-39    key_body_pos         L_Hand, R_Hand, L_Ankle, R_Ankle, Head minus pelvis (m)
    40-42    object_pos           object position minus pelvis (m)
    43-48    hand_contact_force   force of the object on the left, right hand (wrist + hand bodies, N)
    49-120   target_body_pos      reference body positions minus current ones, 24 x 3 (m)
    121-123  target_object_pos    reference object position minus current (m)
    124-192  joint_angles         the 69 hinge angles (rad), action order
    193-261  joint_vel            the 69 hinge velocities (rad/s)
    262-330  target_joint_angles  reference hinge angles minus current ones (rad)
    331-336  target_root_rot6d    reference root orientation relative to the current one (6D)
    337-342  target_object_rot6d  reference object orientation relative to the current one (6D)
    343      progress             current frame / last reference frame, in [0, 1]
    =======  ===================  ======================================================

    ``zerohoi_env.envs.constants.OBS_SLICES`` maps each name to its slice.

    **Articulated hands** (v1; ``SimConfig.v1()``):
    the action and the three joint blocks of the observation gain the 42 finger hinges after the
    body's 69 (``Box(-1, 1, (111,))``, 470 values; ``env.obs_layout``), whose residual base is the
    bundle's finger PD targets (:attr:`~zerohoi_env.tasks.TaskBundle.finger_targets`: the squeezed
    grip on contact frames), while the observation's ``target_joint_angles`` hold the reference's own
    finger pose (``hand_rot``). The reward is unchanged (the paper tracks the body skeleton only);
    ``rollout_motion()`` carries ``hand_rot``.

    Body positions, rotations, angular velocities and contact forces are MuJoCo's values at the
    last physics substep (1/150 s before the end of the step, as Gymnasium's MuJoCo envs read
    ``cvel``); linear velocities (bodies, root, object) are differences of positions across the
    policy step, the same rule as the reference's.

    **Reward**: :mod:`zerohoi_env.rewards` (``reward_mode`` "product", the default, or "sum").
    ``info`` holds every term (``r_body``, ``r_obj``, ``r_reg``, ``r_contact``), the tracking
    errors (``mpjpe_m``, ``object_pos_err_m``, ``object_rot_err_rad``), ``label_match``,
    ``frame``, ``sim_unstable`` and ``termination``.

    **Episode**: starts at the reference's first frame (root, hinge angles, finite-difference
    velocities, object pose), as the paper does, with the hinges and fingers as a bundle's
    ``drive`` has them (``ReferenceArrays.qpos_drive``: on the object, where the shown reference
    keeps the hands clear); ``random_start=True`` starts at a uniformly drawn frame instead. ``init_noise`` > 0 adds seeded Gaussian noise (std ``init_noise`` in rad and
    rad/s) to the initial hinge angles and velocities. It terminates when

    * ``unstable``: MuJoCo flags a bad position, velocity or acceleration, or |qacc| > 1e6 (``info["sim_unstable"]``);
    * ``fall``: a body other than the feet (ankles, toes) is below 0.3 m while touching the floor
      (the paper's termination height, read as physics-humanoid trackers apply it);
    * ``body_deviation``: a body is more than 0.5 m from its reference (the paper's distance);
    * ``object_deviation`` (our addition): the object is more than 0.5 m from its reference;

    and truncates at the reference's last frame.

    **Speed**: after ``mj_step``, reading the state, the reward terms, the termination rules and
    the observation are one numba-compiled call (:mod:`zerohoi_env.envs.kernel`), which keeps
    the Python overhead per step at about Humanoid-v5's (``benchmarks/env_step.py``).

    **Version history** (the id's ``-vN``; :data:`zerohoi_env.envs.registration.VERSION`):

    * v0: the first release: 24-body capsule humanoid with rigid hands, 69 hinges, the 344-value
      observation above, the paper's product reward, ``implicit`` 1/150 s x 5 substeps.
    * v1: the articulated hands (111 actions, 470 observations), their physics
      (:meth:`SimConfig.v1`: ``implicitfast`` with the PD damping in the joints, about v0's cost
      per step although the body has 42 more hinges) and the feedforward residual base
      (``FeedforwardConfig()``: velocity lead, arm inverse dynamics, the grip's carry and
      squeeze forces), so that the zero action holds the object. Reward and termination unchanged. v0 stays registered for the PPO policies
      trained on it; :data:`zerohoi_env.envs.registration.ENV_VERSIONS` holds each version's settings.
    * v2: the same body, observation, action and reward on physics at half v0's cost
      (:meth:`SimConfig.v2`: 1/120 s x 4 substeps, PGS capped at 20 iterations, the hands colliding
      with the object and the floor only), and a residual base whose inverse dynamics covers the
      legs and the trunk with the ground reaction carried by the reference's supporting feet
      (``FeedforwardConfig(support=True)``, :mod:`zerohoi_env.sim.support`): the zero action
      stands under a heavy held object (YogaBallHold) instead of toppling. v1 stays registered for
      comparisons with results measured on it.
    * v3: v2's body, observation, action and reward, with two physics changes
      (:meth:`SimConfig.v3`, ``version_defaults(3)``): a mop glides on the floor (the object's floor
      contacts at its category's friction, :data:`zerohoi_env.objects.FLOOR_FRICTION`: 0.2 for a
      mop, the paper's 1.0 for the rest), and a seat carries its share of the seated body in the
      residual base (``FeedforwardConfig(seat=True)``). Zero action against v2's: MopFloor's mop
      ends 3.2 cm off its reference instead of 6.5, ChairSit's MPJPE is 43.2 mm instead of 49.1;
      root-held PD playback keeps the mop all clip long (``benchmarks/grip.py``). v2 stays
      registered for the PPO policies trained on it.
    * v4: v3 with each task's finger gains following the load on the hand
      (:meth:`SimConfig.v4`, :func:`zerohoi_env.sim.grip.bundle_finger_gains`): a hand's finger
      kp is the hand table's times the gravity moment the held object puts on its grasp over
      0.15 N m, clipped to 1-6 (FlagWave's right hand 6x, GuitarPlay's hands 3.06x, YogaBallHold's
      6x, BoxHold's 4.6x, BarbellLift's and WoodenBoxRaise's about 1.4x, the rest 1x). The zero
      action keeps GuitarPlay's guitar (1.5 cm off at the end instead of 7.9); root-held PD
      playback holds the flag and the guitar all clip long (``benchmarks/grip.py``).
    * v5: v4's physics with a residual base whose two-palm squeeze pushes only as far as the
      palms face along the line between them (``GripConfig.line_facing``) and carries the
      tangential load 8 times over instead of 6 (``GripConfig.safety``). A pole or a guitar neck
      held by two hands, one along from the other, is no longer sheared along its length, and
      the 4.7 kg box of WoodenBoxRaise is squeezed harder: root-held PD playback keeps all 11
      paper tasks' objects within 5 cm (4.4 cm at most; v4: 10, the box 5.3 cm).

    Args:
        task: a registered task name, a bundle folder, or a loaded ``TaskBundle``.
        action_mode, init_noise, random_start, reward_mode: as above.
        render_mode: None, "rgb_array" or "depth_array" (``width`` x ``height`` pixels).
        reward_weights, sim_config, track_config: override the defaults of
            :class:`zerohoi_env.rewards.RewardWeights`, :class:`zerohoi_env.sim.model.SimConfig`
            and :class:`TrackConfig`.
        feedforward: added to the residual base (None: the version's; v0 has none).
        version: the env version whose settings fill ``sim_config`` and ``feedforward`` when
            they are not given (:func:`version_defaults`; the registered ids pass theirs).
    """

    metadata = {"render_modes": ["rgb_array", "depth_array"], "render_fps": 30}

    def __init__(
        self,
        task: str = "BoxHold",
        action_mode: str = "residual",
        init_noise: float = 0.0,
        random_start: bool = False,
        render_mode: str | None = None,
        reward_mode: str = "product",
        reward_weights: rw.RewardWeights | None = None,
        sim_config: SimConfig | None = None,
        track_config: TrackConfig | None = None,
        feedforward: FeedforwardConfig | None = None,
        version: int = VERSION,
        width: int = 480,
        height: int = 360,
    ):
        if action_mode not in ACTION_MODES:
            raise ValueError(f"action_mode: expected one of {ACTION_MODES}, got {action_mode!r}")
        if reward_mode not in rw.REWARD_MODES:
            raise ValueError(f"reward_mode: expected one of {rw.REWARD_MODES}, got {reward_mode!r}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode: expected None or one of {self.metadata['render_modes']}, got {render_mode!r}")
        if not (np.isfinite(init_noise) and init_noise >= 0):
            raise ValueError(f"init_noise: expected a non-negative number, got {init_noise!r}")
        self.bundle = task if isinstance(task, TaskBundle) else TaskBundle.load(task)
        self.reference: HOIMotion = self.bundle.reference
        if self.reference.num_frames < 2:
            raise ValueError("task: the reference needs at least 2 frames")
        self.action_mode = action_mode
        self.init_noise = float(init_noise)
        self.random_start = bool(random_start)
        self.render_mode = render_mode
        self.reward_mode = reward_mode
        self.weights = reward_weights or rw.RewardWeights()
        default_sim, default_feedforward = version_defaults(version)
        self.version = version
        self.sim_config = sim_config or default_sim
        feedforward = feedforward or default_feedforward
        self.track_config = track_config or TrackConfig()
        self.width, self.height = int(width), int(height)

        self.sim = bundle_model(self.bundle, self.sim_config)
        self.model = self.sim.model
        self.data = mujoco.MjData(self.model)
        self.ref = prepare_reference(
            self.reference, self.sim, self.bundle.finger_targets if self.sim_config.fingers else None, self.bundle.drive
        )
        self.labels = rw.ContactLabels.from_lists(self.bundle.contact, self.bundle.separate)
        self.metadata = dict(self.metadata, render_fps=self.ref.fps)

        s = self.sim
        # The PD hinges the action drives: the body's 69, then (articulated hands) the 42 fingers'.
        self._hinge_qpos = np.concatenate([s.hinge_qpos, s.finger_qpos]).astype(np.int64)
        self._hinge_dof = np.concatenate([s.hinge_dof, s.finger_dof]).astype(np.int64)
        self.num_actuated = len(self._hinge_qpos)
        self.obs_layout = obs_layout(self.num_actuated)
        self.obs_size = sum(size for _, size in self.obs_layout)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (self.num_actuated,), np.float32)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (self.obs_size,), np.float32)

        self._body_ids = s.body_ids
        self._obj_qpos = s.object_qpos
        self._nsub = s.substeps
        self._fps = self.ref.fps
        self._last = self.ref.num_frames - 1
        # Bodies and object as 25 entities (24 bodies, then the object), so that one pass scores
        # R_body and R_obj and the termination distances (see zerohoi_env.envs.kernel).
        self._ids = np.append(s.body_ids, s.object_body)
        ref = self.ref
        self._ref = kernel.Reference(
            state=np.concatenate(
                [
                    ref.body_pos,
                    ref.object_pos[:, None],
                    ref.body_vel,
                    ref.object_vel[:, None],
                    ref.body_angvel,
                    ref.object_angvel[:, None],
                ],
                axis=1,
            ),
            quat=np.concatenate([ref.body_quat, ref.object_quat[:, None]], axis=1),
            mats=np.stack([ref.body_rotmat[:, 0], ref.object_rotmat], axis=1),
            hinge=np.concatenate([ref.hinge, ref.finger], axis=1),
        )
        w, tc = self.weights, self.track_config
        self._consts = kernel.StepConstants(
            ids=self._ids.astype(np.int64),
            key_rows=np.append(KEY_BODIES, NUM_BODIES).astype(np.int64),
            hand_bodies=HAND_BODIES.astype(np.int64),
            non_foot=NON_FOOT_BODIES.astype(np.int64),
            hinge_qpos=self._hinge_qpos,
            hinge_dof=self._hinge_dof,
            part_matrix=self.labels.matrix,
            part_separate=self.labels.separate,
            lambdas=np.array([rw.body_lambdas(w), rw.object_lambdas(w)], dtype=np.float64),
            force_adr=int(s.object_force_adr),
            floor_adr=int(s.floor_found_adr),
            fps=float(self._fps),
            last_frame=int(self._last),
            action_weight=w.action,
            acc_weight=w.acc,
            contact_weight=w.contact,
            contact_threshold_n=w.contact_threshold_n,
            termination_d2_m2=tc.termination_distance_m**2,
            termination_height_m=tc.termination_height_m,
            object_termination_d2_m2=tc.object_termination_distance_m**2,
            max_abs_qacc=tc.max_abs_qacc,
        )
        self._scale = tc.residual_scale_rad if action_mode == "residual" else tc.absolute_scale_rad
        self.feedforward = feedforward
        # The observation's targets are the reference pose; the residual base holds the PD
        # targets: the fingers' squeezed grip (the bundle's finger targets), the body's feedforward.
        base = np.concatenate([ref.hinge_target, ref.finger_target], axis=1)
        if feedforward is not None:
            hand_contact = (self.bundle.hand_contact["left"], self.bundle.hand_contact["right"])
            verts = self.reference.object_vertices(self.bundle.object_mesh.vertices)
            base[:, : s.hinge_qpos.size] += feedforward_offsets(s, ref, verts, hand_contact, feedforward)
        self._base = base if action_mode == "residual" else np.zeros_like(base)
        self._prev_pos = np.zeros((NUM_BODIES + 1, 3))
        self._prev_vel = np.zeros((NUM_BODIES + 1, 3))
        self._forces = object_forces(self.sim, self.data)  # a view: always the latest sensor values
        warn = mujoco.mjtWarning
        self._bad_state = tuple(self.data.warning[k] for k in (warn.mjWARN_BADQPOS, warn.mjWARN_BADQVEL, warn.mjWARN_BADQACC))
        self._qpos_log = np.zeros((self.ref.num_frames, self.model.nq))
        self._force_log = np.zeros((self.ref.num_frames, NUM_BODIES, 3))
        self._renderer = None
        self._ghost = None
        self._seed: int | None = None
        self._t = 0
        self._n_log = 0
        self._needs_reset = True

    # ------------------------------------------------------------------ episode
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self._seed = int(seed)
        m, d, ref = self.model, self.data, self.ref
        start = int(self.np_random.integers(0, self._last)) if self.random_start else 0
        mujoco.mj_resetData(m, d)
        d.qpos[:] = ref.qpos_drive[start]
        d.qvel[:] = ref.qvel_drive[start]
        if self.init_noise > 0:
            d.qpos[self._hinge_qpos] += self.np_random.normal(0.0, self.init_noise, self.num_actuated)
            d.qvel[self._hinge_dof] += self.np_random.normal(0.0, self.init_noise, self.num_actuated)
        d.ctrl[:] = d.qpos[self._hinge_qpos]
        mujoco.mj_forward(m, d)
        self._t = start
        self._start = start
        self._warn0 = self._bad_state_count()
        self._prev_pos[:] = d.xpos[self._ids]
        self._prev_vel[:] = self._ref.state[start, NUM_BODIES + 1 : 2 * (NUM_BODIES + 1)]
        self._qpos_log[0] = d.qpos
        self._force_log[0] = self._forces
        self._n_log = 1
        self._needs_reset = False
        self._termination = ""
        obs = np.empty(self.obs_size, np.float32)
        kernel.observe(obs, self._consts, self._ref, start, self._prev_pos, self._prev_vel, d.xmat, d.cvel, d.qpos, d.qvel, d.sensordata)
        self._last_obs = obs
        return obs, {"frame": start, "termination": "", "sim_unstable": False}

    def step(self, action):
        if self._needs_reset:
            raise gym.error.ResetNeeded("step() called before reset() or after the episode ended; call reset()")
        action = np.asarray(action)
        if action.shape != (self.num_actuated,):
            raise ValueError(f"action: expected shape ({self.num_actuated},), got {action.shape}")
        if action.dtype != np.float32 and action.dtype != np.float64:
            action = action.astype(np.float64)
        m, d = self.model, self.data
        t = self._t + 1
        action_norm = kernel.set_targets(d.ctrl, action, self._base[t], self._scale)
        if math.isnan(action_norm):
            # MuJoCo would zero the whole ctrl vector and go on (mjWARN_BADCTRL): a silent
            # limp humanoid instead of the diverged policy's error.
            bad = np.flatnonzero(np.isnan(action)).tolist()
            raise ValueError(f"action: NaN at indices {bad}; a policy that outputs NaN has usually diverged")
        mujoco.mj_step(m, d, nstep=self._nsub)
        self._t = t
        if self._bad_state_count() > self._warn0:
            return self._unstable(t)
        obs = np.empty(self.obs_size, np.float32)
        status, r_body, r_obj, r_reg, r_contact, label_match, mpjpe, obj_pos_err, obj_rot_err = kernel.post_step(
            obs,
            self._consts,
            self._ref,
            t,
            action_norm,
            self._prev_pos,
            self._prev_vel,
            d.xpos,
            d.xquat,
            d.xmat,
            d.cvel,
            d.qpos,
            d.qvel,
            d.qacc,
            d.sensordata,
            self._qpos_log,
            self._force_log,
            self._n_log,
        )
        if status == UNSTABLE:
            return self._unstable(t)
        self._n_log += 1
        reward = rw.combine(r_body, r_obj, r_reg, r_contact, self.reward_mode, self.weights)
        terminated = status != RUNNING
        termination = TERMINATIONS[status] if terminated else ""
        truncated = not terminated and t >= self._last
        self._needs_reset = terminated or truncated
        self._termination = termination
        self._last_obs = obs
        info = {
            "r_body": r_body,
            "r_obj": r_obj,
            "r_reg": r_reg,
            "r_contact": r_contact,
            "mpjpe_m": mpjpe,
            "object_pos_err_m": obj_pos_err,
            "object_rot_err_rad": obj_rot_err,
            "label_match": label_match,
            "frame": t,
            "sim_unstable": False,
            "termination": termination,
        }
        return obs, reward, terminated, truncated, info

    def _bad_state_count(self) -> int:
        """How often MuJoCo has flagged a bad qpos, qvel or qacc (it then resets the state itself)."""
        a, b, c = self._bad_state
        return a.number + b.number + c.number

    def _unstable(self, t: int):
        """End the episode after a simulator blow-up: zero reward, the last good observation."""
        self._needs_reset = True
        self._termination = TERMINATIONS[UNSTABLE]
        info = {
            "r_body": 0.0,
            "r_obj": 0.0,
            "r_reg": 0.0,
            "r_contact": 0.0,
            "mpjpe_m": float("nan"),
            "object_pos_err_m": float("nan"),
            "object_rot_err_rad": float("nan"),
            "label_match": 0.0,
            "frame": t,
            "sim_unstable": True,
            "termination": TERMINATIONS[UNSTABLE],
        }
        return self._last_obs.copy(), 0.0, True, False, info

    # ------------------------------------------------------------------ rollout
    def rollout_motion(self) -> HOIMotion:
        """The episode so far (the reset state and every step) as an HOIMotion at the policy rate,
        with the object's contact force on each body, ``contact_forces`` (T, 24, 3) in newtons."""
        n = self._n_log
        if n < 2:
            raise ValueError("rollout_motion: the episode has fewer than 2 frames; call reset() and step() first")
        q = self._qpos_log[:n]
        rq = self.sim.root_qpos
        local = hinges_to_local_rot(q[:, rq[3:]], q[:, self.sim.hinge_qpos])
        hand_rot = None
        if self.sim.finger_qpos.size:
            from zerohoi_env.sim.hands import finger_hinges_to_hand_rot

            hand_rot = finger_hinges_to_hand_rot(q[:, self.sim.finger_qpos])
        return HOIMotion(
            fps=self._fps,
            root_pos=q[:, rq[:3]].copy(),
            local_rot=local,
            object_pos=q[:, self._obj_qpos[:3]].copy(),
            object_rot=q[:, self._obj_qpos[3:]] / np.linalg.norm(q[:, self._obj_qpos[3:]], axis=1, keepdims=True),
            contact_forces=self._force_log[:n].copy(),
            hand_rot=hand_rot,
            meta={
                "method": "simulation",
                "task": self.bundle.name,
                "seed": self._seed,
                "init_noise": self.init_noise,
                "action_mode": self.action_mode,
                "start_frame": self._start,
                "termination": self._termination,
                "simulator": f"mujoco {mujoco.__version__}",
            },
        )

    # ------------------------------------------------------------------ rendering
    def render(self):
        """An RGB (H, W, 3) uint8 or depth (H, W) float32 metres image of the current state, with
        the reference pose of the current frame as a translucent ghost. Needs an offscreen GL:
        set ``MUJOCO_GL=egl`` (or ``osmesa``) before MuJoCo is first imported."""
        if self.render_mode is None:
            gym.logger.warn("render() called with render_mode=None; pass render_mode='rgb_array' or 'depth_array' to make()")
            return None
        if self._renderer is None:
            self._renderer = mujoco.Renderer(self.model, self.height, self.width)
            self._ghost = mujoco.MjData(self.model)
            self._camera = mujoco.MjvCamera()
            self._camera.type = mujoco.mjtCamera.mjCAMERA_TRACKING
            self._camera.trackbodyid = int(self._body_ids[0])
            self._camera.distance, self._camera.azimuth, self._camera.elevation = 3.5, 120.0, -15.0
        r = self._renderer
        r.update_scene(self.data, self._camera)
        if self.render_mode == "rgb_array":
            self._ghost.qpos[:] = self.ref.qpos[self._t]
            mujoco.mj_kinematics(self.model, self._ghost)
            first = r.scene.ngeom
            mujoco.mjv_addGeoms(self.model, self._ghost, mujoco.MjvOption(), mujoco.MjvPerturb(), mujoco.mjtCatBit.mjCAT_DYNAMIC, r.scene)
            for i in range(first, r.scene.ngeom):
                r.scene.geoms[i].rgba = (0.3, 0.8, 0.4, 0.3)
            return r.render()
        r.enable_depth_rendering()
        try:
            return r.render()
        finally:
            r.disable_depth_rendering()

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        super().close()
