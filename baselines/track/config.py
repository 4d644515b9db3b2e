"""Settings of the ``track`` baseline: one typed, frozen dataclass with presets.

Cost on this machine (one core of a 2-core box shared with other jobs, mujoco 4.0.1): one control
step rolls out ``num_samples x horizon_steps x substeps`` physics steps (the rigid v0 body: the
``cpu`` preset, 64 x 8, 20-50 s of wall time per simulated second under load; ``test``, 12 x 4,
1.5-3.7 s, ``benchmarks/track_suite.py --preset test``, 12 tasks: 2.3 on average). The
default body is the latest env's (``fingers=True``: ``SimConfig.v4()``, about half the rigid body's cost
per physics step): on the 12 tasks ``cpu`` takes 37 s per simulated second on average (15-55 on
the tasks that succeed at once; WoodenBoxRaise's 4 s clip 3.7 minutes) and ``test`` about 2-5,
with the feedforward and the episode-level PD check; UmbrellaWalk, the walk, with the
``stepping`` settings, about 65 (4.4 minutes for its 4 s clip, held on the first attempt since
its swing became one the legs can follow; 116 and three attempts before; ``benchmarks/README.md``).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from dataclasses import dataclass, field

STEP_TRAVEL_M = 0.10
"""A reference takes steps when a foot (ankle or toe joint) travels more than this horizontally
from its first frame's position: on the built-in suite UmbrellaWalk's feet travel 2.47 m, every
other task's 0."""


@dataclass(frozen=True)
class CostWeights:
    """Weights of the planning cost (per 30 Hz step, summed over the horizon).

    The first four scale the negative log of the env's own reward terms (``-log R_body`` etc.,
    :mod:`zerohoi_env.rewards`), so 1.0 means "exactly the task's reward" (the body term gets 20:
    at 1 the planner traded the whole pose for centimetres of object error; on a 40-frame BoxHold
    clip with the ``test`` preset MPJPE went 71 -> 24 mm and the final object error 22 -> 6 cm
    with 20 and the small noise below, PD playback: 46 mm, 15 cm). The rest are the
    tracker's additions: the object's reward alone is too flat to keep a 0.2 kg box between two
    rigid palms, and the body reward alone does not see a fall coming. ``free_hand`` is the grip
    term's mirror image: the reference's contact labels say a hand that does not hold the object
    keeps off it, and IV counts a touch (ChairSit, ``cpu``: the right wrist brushed the chair on
    frames 54-60, IV 0.027 cm^3 against the reference's 0; 0.005 with weight 2, 0 with 10).
    """

    body: float = 20.0  # the body reward alone is ~0.05 per step, too flat next to the object's
    obj: float = 1.0
    reg: float = 1.0
    contact: float = 1.0
    object_pos_per_m2: float = 200.0  # on ||p_obj - p̂_obj||^2
    object_vel_per_m2s2: float = 2.0  # on ||v_obj - v̂_obj||^2
    grip: float = 2.0  # reward per hand for the object force on it, saturating at grip_cap_n
    grip_cap_n: float = 20.0
    free_hand: float = 10.0  # cost per hand for the object force on it (same cap) where the reference's hand is free
    balance_per_m2: float = 100.0  # on the CoM-over-support offset error (horizontal, m^2)
    root_height_per_m2: float = 50.0  # on the pelvis height error
    fall: float = 100.0  # a non-foot body below 0.3 m touching the floor (the env's fall rule)


@dataclass(frozen=True)
class SteppingOverrides:
    """The planner settings that replace ``TrackerConfig``'s on a reference that takes steps.

    A foot placement shows its consequence about a step later (0.4-0.5 s), past an 8-step (0.27 s)
    horizon, and hinge noise of 0.01 rad on the legs cannot move a foot far enough to catch the
    body. UmbrellaWalk (``cpu``, seed 0): the walk falls at frame 36-45 with 8 steps, 3 knots and
    0.01 rad (and with 128 samples at 0.05 rad), at 45 with 16 steps and 0.01, 84 with 16 steps
    and 0.03, 51 with 24 steps and 0.01; with 24 steps, 4 knots and 0.03 rad it walks to the end
    and keeps the umbrella (7.5 cm; on another machine it reaches the end 12-17 cm off or stops at
    frame 83, by seed: the walk is chaotic, ``benchmarks/README.md``; those figures predate the
    walk's trackable swing, which all three seeds hold at once with these settings). Standing tasks keep the
    shorter horizon: 24 steps held WoodenBoxRaise at 2.0 cm instead of 4.0 but at 3x the cost
    (past 10 minutes for its 4 s clip).
    """

    horizon_steps: int = 24
    num_knots: int = 4
    body_noise_std_rad: float = 0.03
    body_noise_min_fraction: float = 1.0  # a walk's legs place the feet: full noise throughout


@dataclass(frozen=True)
class TrackerConfig:
    """Predictive sampling (MJPC) over PD-target offsets from the reference hinge angles.

    Attributes:
        num_samples: candidates per iteration, the nominal plan and the zero plan included.
        horizon_steps: 30 Hz steps each candidate is rolled out for.
        num_knots: knots of the piecewise-linear offset plan over the horizon (1 = constant).
        iterations: sample-and-select rounds per control step (each around the previous best).
        arm_noise_std_rad, body_noise_std_rad: std of the knot noise on the arm hinges (thorax
            to hand) and on all others; legs and trunk get less because noise there tips the
            body over. Small on purpose: with 0.15 / 0.03 rad on 69 hinges no candidate beat the
            nominal plan once the body term had its weight. The body's noise is scaled down
            while the body tracks (below): a constant 0.003 slides a standing reference's planted
            feet less (``cpu``, seed 0: MopFloor's FS 0.191 -> 0.066, GuitarPlay's 0.275 -> 0.110,
            the suite's mean 0.288 -> 0.263), and the legs' noise was kept for a pushed start:
            BoxHold pushed by 0.1 rad (seed 1, v3) kept its box with 0.01 (4.3 cm) and lost it
            with 0.003 (11.3) or 0.005. That was one seed's luck: on v5 seeds 1-3 all lose the
            box with 0.01 too (12.6, 11.8, 36.8 cm), while none falls (``benchmarks/README.md``).
        body_noise_min_fraction, body_noise_full_mpjpe_m: the body's (non-arm) noise follows the
            state: ``body_noise_std_rad`` times the last step's MPJPE over
            ``body_noise_full_mpjpe_m``, clipped to ``[body_noise_min_fraction, 1]`` (full noise
            after a push, 0.003 rad while the body tracks within 9 mm; 1.0: constant, as a walk
            has it). On the suite (``cpu``, seed 0, the v5 env) FS mean 0.264 mm/frame, MPJPE
            13.7 mm, success 12 of 12 (``benchmarks/README.md``).
        squeeze_m: how far (m) the PD targets of a hand in reference contact are moved into the
            object (along the inward surface normal, by damped least squares on the arm's
            Jacobian): the reference puts palms *on* the surface, which makes no squeeze.
        feedforward: the zero action's body targets are the reference hinges plus the feedforward
            of :mod:`zerohoi_env.sim.feedforward` (velocity lead, arm inverse dynamics,
            the grip's carry and squeeze forces: the latest env's residual base); the sampled offsets
            and the PD safeguard's plan are relative to it. (It replaces the earlier static
            ``grip_force_n``/``support``/``gravity_comp`` offsets, which held 4 of 12 instead of 5.)
        support: the feedforward's inverse dynamics covers every hinge, the legs' with the ground
            reaction carried by the reference's supporting feet (``FeedforwardConfig.support``).
        seat_support: with ``support``, a seat the reference sits on (the pelvis or thighs touching
            an object that stands on the floor) carries its share too (``FeedforwardConfig.seat``);
            without it the seated body's legs are given the torques that would hold it up, and
            push it back across the seat. ChairSit (``cpu``, seeds 0 and 1): FS 0.571 -> 0.559
            mm/frame, MPJPE 49.1 -> 43.2 mm. The v3 env's residual base has it too (v2's the feet alone).
        hand_noise_m: std (m) of extra candidate noise in hand space (x, y, z per hand), mapped to
            the arm hinges by damped least squares on the arm Jacobian at the current state (0:
            off; 0.02 with no hinge noise: 2 of 5 two-handed/holding tasks, as with hinge noise).
        fingers: simulate the articulated-hand body (``SimConfig.v4()``, the latest env's; the
            default): the 42 finger PD targets are the bundle's finger targets
            (``TaskBundle.finger_targets``) plus ``grip`` times each hand's closing direction.
            ``fingers=False, feedforward=False`` is the v0 env's rigid body and residual base.
        grip_contact: the grip (0: the finger targets, 1: every flex hinge at its upper limit)
            added in the frames where a labelled hand touches the object in the reference, as a
            hold offset (part of the zero plan).
        grip_noise: std of the knot noise on one extra plan column per hand, the grip offset
            (0: the grip is not sampled); the finger targets are clipped to the hinge ranges.
            Both off by default: on the 12 tasks (``test``, fingered) ``grip_contact=0.3`` held 2
            of 12 instead of 5 (closing fingers push the objects, placed for the rigid palm, away)
            and ``grip_noise=0.2`` 4 of 12 (MopFloor's mop ended 11 cm off instead of 9).
        lookahead_steps: the PD safeguard (0: off). The candidates also include the exact PD
            playback plan (zero offsets, no squeeze, no grip: the env's zero action); the
            ``lookahead_top`` best by the horizon cost, the zero plan and the PD plan are rolled out
            again for ``horizon_steps + lookahead_steps`` steps (each plan's last knot held), and
            the cheapest over that longer horizon is kept, so a short-horizon choice that loses
            the object a little later than the horizon sees gives way to playback. 12 (with
            ``lookahead_top`` 2) on the 12 tasks (``test``, seed 0): rigid 6 of 12 (off: 5;
            GuitarPlay added), fingered 7 of 12 (off: 5; VolleyballHold, WoodenBoxRaise and
            YogaBallHold added, MopFloor lost at 13 cm), no task that PD playback holds lost on
            either body, about 1.6x the cost (3.7 and 8.6 s per simulated second, off: 2.4, 5.3).
        lookahead_top: how many of the best short-horizon candidates the safeguard re-rolls.
        squeeze_noise: std of the knot noise on the squeeze scale column (0: not sampled; the
            zero plan squeezes fully, the PD plan not at all).
        keep_best: the PD safeguard at the episode level (SAMCON keeps the best of its sampled
            trajectories): once the whole clip is tracked, PD playback from the same initial state
            is simulated too, and of the episodes a success is returned first, then the one with
            the smaller tracking error (mean object error plus MPJPE, a fall or blow-up infinite;
            ``outcome["selected"]``: "track" or "pd"). Costs one PD episode (about 0.1 s per
            simulated second). The per-step safeguard alone still lost WoodenBoxRaise, which
            v1's PD playback holds: sampled offsets that look better over 16 steps tip the body
            over later.
        attempts: how many episodes at most: while neither the tracked episode nor PD playback
            succeeds (the object within 10 cm of its reference at the end, no fall, no early
            stop), the clip is tracked again from the same start with another sampling stream
            (``default_rng([seed, k])``), and of all the episodes a success is returned first,
            then the smallest tracking error (``keep_best``'s; ``outcome["selected"]``:
            "track", "track#1", ..., "pd"). SAMCON keeps the best of many sampled trajectories;
            the walk and the flag are chaotic enough that the sampling stream decides them
            (FlagWave, ``cpu``, seeds 0-2: 12.1, 16.6, 6.6 cm at the end). A task that succeeds
            at once costs no more; one that fails costs up to ``attempts`` times as much.
        terminate: stop where the env's episode would terminate (a fall, a body or the object
            more than 0.5 m off its reference: ``HOITrackEnv``'s rules), so that the output is
            scored like every env rollout (pd-playback's, PPO's) and no time goes on a lost episode.
        stepping: the settings used instead on a reference that takes steps (a foot travels more
            than ``STEP_TRAVEL_M`` over the clip; :meth:`for_reference`); None: the same everywhere.
        checkpoint_every: control steps between checkpoint writes (when a checkpoint is given).
        nthread: rollout threads (0: the calling thread).
    """

    num_samples: int = 64
    horizon_steps: int = 8
    num_knots: int = 3
    iterations: int = 1
    arm_noise_std_rad: float = 0.03
    body_noise_std_rad: float = 0.01
    body_noise_min_fraction: float = 0.3
    body_noise_full_mpjpe_m: float = 0.03
    squeeze_m: float = 0.03
    feedforward: bool = True
    support: bool = True
    seat_support: bool = True
    hand_noise_m: float = 0.0
    fingers: bool = True
    grip_contact: float = 0.0
    grip_noise: float = 0.0
    lookahead_steps: int = 12
    lookahead_top: int = 2
    squeeze_noise: float = 0.0
    keep_best: bool = True
    attempts: int = 3
    terminate: bool = True
    stepping: SteppingOverrides | None = field(default_factory=SteppingOverrides)
    checkpoint_every: int = 10
    nthread: int = 1
    weights: CostWeights = field(default_factory=CostWeights)

    def __post_init__(self):
        fixed = 2 + (self.lookahead_steps > 0)
        if self.num_samples < fixed:
            raise ValueError(f"num_samples: expected >= {fixed} (the nominal, the zero and the PD plan), got {self.num_samples}")
        for name in ("lookahead_steps", "squeeze_noise"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name}: expected >= 0, got {getattr(self, name)}")
        if not 0.0 <= self.body_noise_min_fraction <= 1.0:
            raise ValueError(f"body_noise_min_fraction: expected in [0, 1], got {self.body_noise_min_fraction}")
        if self.body_noise_full_mpjpe_m <= 0.0:
            raise ValueError(f"body_noise_full_mpjpe_m: expected > 0 (m), got {self.body_noise_full_mpjpe_m}")
        if self.lookahead_top < 1:
            raise ValueError(f"lookahead_top: expected >= 1, got {self.lookahead_top}")
        for name in ("num_samples", "horizon_steps", "num_knots", "iterations", "attempts", "checkpoint_every"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name}: expected >= 1, got {getattr(self, name)}")
        for name in ("grip_contact", "grip_noise"):
            if getattr(self, name) and not self.fingers:
                raise ValueError(f"{name}: needs fingers=True (it moves the finger targets), got {getattr(self, name)}")
        if self.num_knots > self.horizon_steps:
            raise ValueError(f"num_knots: at most horizon_steps ({self.horizon_steps}), got {self.num_knots}")
        if self.stepping is not None:
            self._stepped()  # the stepping settings pass the same checks

    def _stepped(self) -> TrackerConfig:
        return dataclasses.replace(self, stepping=None, **dataclasses.asdict(self.stepping))

    def for_reference(self, foot_travel_m: float) -> TrackerConfig:
        """The settings for a reference whose feet travel at most ``foot_travel_m`` (m) horizontally
        from where they start: ``stepping``'s on one that takes steps."""
        if self.stepping is None or foot_travel_m <= STEP_TRAVEL_M:
            return self
        return self._stepped()

    @classmethod
    def cpu(cls, **overrides) -> TrackerConfig:
        """The default: 64 samples x 8 steps, up to 3 attempts, 15-55 s per simulated second on one core for a task that succeeds at once."""
        return cls(**overrides)

    @classmethod
    def test(cls, **overrides) -> TrackerConfig:
        """Small and fast (12 samples x 4 steps, one attempt), for tests and smoke runs. No ``stepping``: with 12
        samples UmbrellaWalk's walk falls at frame 37 with a 12- or a 24-step horizon alike."""
        return dataclasses.replace(cls(num_samples=12, horizon_steps=4, num_knots=2, attempts=1, stepping=None), **overrides)

    def digest(self) -> str:
        """A content hash of the settings (what a checkpoint must have been made with)."""
        text = json.dumps(dataclasses.asdict(self), sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]
