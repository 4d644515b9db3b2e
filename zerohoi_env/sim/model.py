"""The MuJoCo model of a task: the PD-controlled 24-body humanoid, the floor and the object.

The humanoid is built from :mod:`zerohoi_env.skeleton` (bodies, parents, rest offsets) and
:mod:`zerohoi_env.body` (the same capsules and boxes the metrics use, at 1000 kg/m^3, about
70.8 kg). Every MuJoCo body frame equals the skeleton's body frame, so a body's local rotation is
``q_x(a) * q_y(b) * q_z(c)`` of its three hinges (intrinsic x-y-z Euler angles), and the
simulated ``xpos``/``xquat`` are directly the skeleton's joint positions and global rotations.

Model choices (``SimConfig``) and why:

* Free root, 3 hinges per non-root body (23 x 3 = 69 DoF), no joint limits: reference poses
  come from generators whose angles we do not want to clip, and the PD targets keep joints near
  the reference anyway.
* One position actuator per hinge (MuJoCo's native PD: ``kp`` and ``kv``), gains per body group
  from ``KP_KD`` (the physics-humanoid trackers' values), force limits ``kp * FORCE_LIMIT_FRACTION_RAD``.
* ``implicit`` integration (velocity derivatives of the actuator damping, the joint forces and
  the Coriolis terms taken implicitly) at 1/150 s, 5 substeps per 30 Hz policy step, with a
  joint armature of 0.1 kg m^2: the cheapest setting that kept every random-action episode stable
  in both action modes, with a margin in step size. ``implicitfast`` halves the cost per step but
  lets the free root spin up in absolute mode, so it is only an opt-in for residual-mode training
  (``SimConfig(integrator="implicitfast")``). The measurements behind this choice are in
  ``benchmarks/README.md``; ``tests/zerohoi_env/sim/test_model.py`` repeats a short version.
* ``SimConfig.v1()``, the articulated-hands body's physics (issue 18; the defaults above stay v0's):
  ``implicitfast`` at 1/150 s x 5 with each hinge's PD damping ``kd`` as the joint's passive
  ``damping`` instead of the actuator's ``kv`` (``pd_damping="joint"``; the force limit then bounds
  the ``kp`` term alone). What spun the free root up under ``implicitfast`` is the force limit: a
  saturated actuator's force does not depend on the velocity (MuJoCo also leaves its derivative out
  of the implicit step), so a saturated PD joint has no damping at all. With random +-pi targets
  about 60 % of the actuators are saturated; the limbs whip at up to hundreds of rad/s and the
  Coriolis terms, explicit in ``implicitfast``, spin the root up (|w| 10-50 rad/s, then NaN within
  100 steps; 3-10 rad/s with joint damping). Joint damping acts always and is always in the
  implicit step; with it ``implicitfast`` kept 80 of 80 random-action episodes stable (both modes,
  BoxHold and WoodenBoxRaise, 300 steps), 80 of 80 at 1/90 s and 79 of 80 at 1/60 s. The fingered
  body then costs about v0's step (0.9-1.2x, against 2.3-2.7x with ``implicit``); root-held PD
  playback of the built-in references moves its object and body errors by +6 % and +3 % (halving
  the step of the ``implicit`` reference moves them by -5 % and +5 %). Code that reads ``kd`` from
  ``actuator_biasprm`` must read ``dof_damping`` (or :func:`gains`) under this setting.
  Fewer substeps are cheaper and stay stable (3: 0.55-0.70x v0, 2: 0.43-0.51x) but change the
  simulation: +13 % and +27 % object error, WoodenBoxRaise's two-handed box dropping at frame ~24
  instead of ~88; pyramidal cones drop it at once. Where the time goes: the Newton solve with
  elliptic cones is about 60 % of a substep, the position stage (kinematics, collision, inertia)
  25 %, ``implicitfast`` itself under 10 %.
* ``SimConfig.v2()``, the fingered body at half v0's cost (issue 18): v1 at 1/120 s x 4 substeps,
  the ``PGS`` solver capped at 20 iterations (``solver``, ``solver_iterations``), and the palms and
  phalanges colliding with the object and the floor only (``hand_self_collision=False``). Newton's
  cost is nearly fixed per substep for the 123-DoF tree (the Hessian's sparse Cholesky and its
  rank-one updates for the elliptic cones), so it reaches 0.5x v0 only at 2 substeps, which drop
  CameraPhoto and MicrophoneSpeak root-held at frames 18-22; 3 substeps (0.58x with the pruning)
  let CameraPhoto out of its 5 cm band at frame 87 and lose WoodenBoxRaise's free-root pd-playback
  (the arms lag 47 cm instead of 26 under the box); 4 keep every grip and pd-playback success but cost 0.79x. PGS
  solves the few constraints of random-action states for a fraction of one Newton iteration, but
  with a box squeezed between the palms it never reaches the 1e-8 tolerance (100 iterations every
  substep: 2.4x v1's cost there), so it is capped: 20 iterations cost 0.85x v1 in pd-playback
  states (0.70x over the 12 tasks) and keep the grips, 15 lose WoodenBoxRaise's pd-playback. The
  pruning removes contacts no grasp uses (fingers against the trunk, the thighs, each other) and
  changes no playback. Measured (``benchmarks/env_step.py --sim v2 --full``): 0.47x v0 under
  random actions, 80 of 80 episodes stable, the same 5 root-held grips and 7 free-root
  pd-playback successes as v1; root-held PD playback's object error +12 % (+5.5 % over the 7
  tasks whose reference keeps the object: the rest is how far three dropped objects roll, which
  any step under 1/150 s moves by 10-13 %) and body error +5 %.
* Ankle gains are 2000/200 rather than the trackers' 800/80: a 70 kg body leaning about its
  ankles has a toppling stiffness m g h of about 650 N m/rad, so with 800 the zero-residual PD
  playback of a standing hold with the arms forward tipped over within 2 s; 1500 was the least
  that stood, 2000 leaves a margin.
* Self-collision on, except between parent and child (MuJoCo's ``filterparent``) and the body
  pairs of :func:`excluded_body_pairs` (trunk against upper arms, and the thighs). All geoms use
  condim 3 and friction 1.0, no restitution (the paper's table). Friction cones are elliptic with ``impratio`` 10 (MuJoCo's
  recommendation against slip): with the default pyramidal cones and impratio 1 a box clamped
  between the palms slid out and fell within half a second of PD playback; with these it stays
  between the arms (BoxHold's reference puts the forearms 8 mm inside the box, so the box is
  squeezed back along them and settles about 0.2 m from its reference).
* The object is a free body whose collision geoms are the bundle's convex hulls (at most 12),
  with its mass, centre of mass and inertia set explicitly from
  :func:`zerohoi_env.objects.mass_properties` of the watertight visual mesh at 100 kg/m^3
  (overlapping hulls would count their shared volume twice). The visual mesh is a separate geom
  that does not collide.
"""

from __future__ import annotations

import io
import re
from dataclasses import dataclass, replace
from functools import lru_cache

import mujoco
import numpy as np
import trimesh

from zerohoi_env import body as body_geom
from zerohoi_env.objects import FLOOR_FRICTION, OBJECT_DENSITY_KG_M3, mass_properties, mesh_texture
from zerohoi_env.skeleton import BODY_NAMES, CHILDREN, NUM_BODIES, REST_OFFSETS, rest_joints

HINGE_AXES = ("x", "y", "z")
NUM_HINGES = 3 * (NUM_BODIES - 1)

KP_KD: dict[str, tuple[float, float]] = {
    "Hip": (800.0, 80.0),
    "Knee": (800.0, 80.0),
    "Ankle": (2000.0, 200.0),
    "Toe": (500.0, 50.0),
    "Torso": (1000.0, 100.0),
    "Spine": (1000.0, 100.0),
    "Chest": (1000.0, 100.0),
    "Neck": (500.0, 50.0),
    "Head": (500.0, 50.0),
    "Thorax": (500.0, 50.0),
    "Shoulder": (500.0, 50.0),
    "Elbow": (500.0, 50.0),
    "Wrist": (300.0, 30.0),
    "Hand": (300.0, 30.0),
}
"""(kp N m/rad, kd N m s/rad) per body group (``../shared/anchors/skeleton_offsets.md``)."""

FORCE_LIMIT_FRACTION_RAD = 0.5
"""Each actuator's torque limit is ``kp`` times this angle (e.g. 400 N m at the hips, 150 N m at
the wrists): saturation starts at half a radian of tracking error."""

PD_DAMPING = ("actuator", "joint")
"""``SimConfig.pd_damping`` values."""

FLOOR_SLOT = NUM_BODIES + 1
OBJECT_SLOT = NUM_BODIES
"""``geom_slot`` values: 0..23 humanoid bodies in SMPL order, 24 the object, 25 the floor."""


def body_group(name: str) -> str:
    return name.split("_", 1)[-1]


def gains(name: str) -> tuple[float, float]:
    return KP_KD[body_group(name)]


@dataclass(frozen=True)
class SimConfig:
    """Physics settings of the tracking model (see the module docstring for the reasons)."""

    timestep_s: float = 1.0 / 150.0
    policy_hz: float = 30.0
    integrator: str = "implicit"
    armature: float = 0.1
    friction: float = 1.0
    self_collision: bool = True
    impratio: float = 10.0
    fingers: bool = False
    """Articulated hands (:mod:`zerohoi_env.hands`): 15 finger joints per hand (42 PD hinges after
    the body's 69), a palm box and a tapered forearm instead of the rigid hand blocks (the v1 env's
    body, :meth:`v1`)."""

    pd_damping: str = "actuator"
    """Where the PD damping ``kd`` lives: ``"actuator"`` (v0) in the position actuator (``kv``),
    inside its force limit; ``"joint"`` as the hinge's passive ``damping`` of the same ``kd``,
    outside the force limit (see the module docstring: what lets ``implicitfast`` stay stable)."""

    hand_self_collision: bool = True
    """Whether a fingered hand's palm and phalanges collide with the rest of the body; ``False``
    (:meth:`v2`) leaves them touching the object and the floor only (the forearm still collides)."""
    solver: str = "Newton"
    """MuJoCo's constraint solver (``opt.solver``): ``"Newton"`` (v0, v1) or ``"PGS"`` (:meth:`v2`)."""
    solver_iterations: int = 100
    """The most constraint-solver iterations per substep (``opt.iterations``, MuJoCo's default 100)."""
    object_floor_friction: bool = False
    """Whether the object's contacts with the floor and the static supports take its category's
    friction (:data:`zerohoi_env.objects.FLOOR_FRICTION`, a mop's 0.2; :meth:`v3`) instead of
    ``friction``; contacts with the body keep ``friction``."""
    finger_gain_from_load: bool = False
    """Whether a task's fingers are stiffened by the gravity moment its object puts on each hand
    (:func:`zerohoi_env.sim.grip.bundle_finger_gains`: kp times 1-6, the damping by the square
    root; :meth:`v4`); without it every task has the hand table's gains."""

    @classmethod
    def v1(cls) -> SimConfig:
        """The articulated-hands body's physics (issue 18): ``implicitfast``, the PD damping in the
        joints, 1/150 s x 5 substeps. Stable in both action modes and faithful to the fingered body
        under v0's settings at about 0.4x its cost (module docstring, ``benchmarks/README.md``)."""
        return cls(integrator="implicitfast", fingers=True, pd_damping="joint")

    @classmethod
    def v2(cls) -> SimConfig:
        """The articulated-hands body at half v0's cost (issue 18): :meth:`v1` at 1/120 s x 4
        substeps, the PGS solver capped at 20 iterations, the hands' palms and phalanges colliding
        with the object and the floor only (module docstring, ``benchmarks/README.md``)."""
        return replace(cls.v1(), timestep_s=1.0 / 120.0, solver="PGS", solver_iterations=20, hand_self_collision=False)

    @classmethod
    def v3(cls) -> SimConfig:
        """:meth:`v2` with the object's contacts with the floor at its category's friction
        (``object_floor_friction``: a mop glides)."""
        return replace(cls.v2(), object_floor_friction=True)

    @classmethod
    def v4(cls) -> SimConfig:
        """:meth:`v3` with each task's finger gains following the load on the hand
        (``finger_gain_from_load``: a flag or a guitar neck is gripped harder than a ball on a palm)."""
        return replace(cls.v3(), finger_gain_from_load=True)

    @property
    def substeps(self) -> int:
        n = round(1.0 / (self.policy_hz * self.timestep_s))
        if n < 1 or abs(n * self.timestep_s * self.policy_hz - 1.0) > 1e-6:
            raise ValueError(f"timestep_s: 1/policy_hz must be a whole multiple of it, got {self.timestep_s} at {self.policy_hz} Hz")
        return n


def _fmt(values) -> str:
    return " ".join(f"{float(v):.9g}" for v in np.ravel(values))


TRUNK_BODIES = ("Pelvis", "Torso", "Spine", "Chest")
ARM_ROOT_BODIES = ("L_Thorax", "R_Thorax", "L_Shoulder", "R_Shoulder")


@lru_cache(maxsize=1)
def excluded_body_pairs() -> tuple[tuple[str, str], ...]:
    """Non-parent-child body pairs kept out of self-collision.

    Two kinds: every trunk body against the thoraxes and upper arms (our trunk capsules are wider
    than a real torso's clearance, so an arm hanging at the side or reaching forward would
    otherwise sit 3-4 cm inside the spine capsule and be pushed out at every step), and every pair
    whose primitives already intersect in the zero pose (the two thighs).
    """
    model = mujoco.MjModel.from_xml_string(humanoid_xml(SimConfig(self_collision=True), exclude=False))
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    pairs = {tuple(sorted((t, a))) for t in TRUNK_BODIES for a in ARM_ROOT_BODIES}
    for g1, g2 in data.contact.geom[: data.ncon]:
        b1, b2 = model.geom_bodyid[g1], model.geom_bodyid[g2]
        if b1 and b2:
            pairs.add(tuple(sorted((model.body(b1).name, model.body(b2).name))))
    return tuple(sorted(pairs))


def _body_xml(b: int, cfg: SimConfig, indent: str) -> list[str]:
    name = BODY_NAMES[b]
    pos = _fmt(REST_OFFSETS[b]) if b else _fmt([0.0, 0.0, rest_joints()[0, 2]])
    lines = [f'{indent}<body name="{name}" pos="{pos}">']
    inner = indent + "  "
    if b == 0:
        lines.append(f'{inner}<freejoint name="root"/>')
    else:
        for axis, vec in zip(HINGE_AXES, np.eye(3)):
            damping = f' damping="{gains(name)[1]:g}"' if cfg.pd_damping == "joint" else ""
            lines.append(f'{inner}<joint name="{name}_{axis}" type="hinge" axis="{_fmt(vec)}" armature="{cfg.armature:g}"{damping}/>')
    hand_part = cfg.fingers and body_group(name) in ("Elbow", "Wrist", "Hand")
    if hand_part:
        lines += _fingered_hand_xml(name, inner, cfg)
    for k, cap in enumerate(body_geom.CAPSULES):
        if cap.body == b and not hand_part:
            lines.append(f'{inner}<geom name="{name}_cap{k}" type="capsule" fromto="{_fmt(cap.a + cap.b)}" size="{cap.radius_m:g}"/>')
    for k, box in enumerate(body_geom.BOXES):
        if box.body == b and not hand_part:
            lines.append(f'{inner}<geom name="{name}_box{k}" type="box" pos="{_fmt(box.center)}" size="{_fmt(box.half_m)}"/>')
    for child in CHILDREN[b]:
        lines += _body_xml(child, cfg, inner)
    lines.append(f"{indent}</body>")
    return lines


HAND_POINT_INERTIAL = '<inertial pos="0 0 0" mass="0.01" diaginertia="1e-6 1e-6 1e-6"/>'
"""The ``L_Hand``/``R_Hand`` body of a fingered model: its geometry is the fingers' (on the wrist),
but it keeps its three PD hinges so that the 69-hinge layout stays; the hinges' armature, not this
token mass, sets their dynamics."""


def _fingered_hand_xml(name: str, indent: str, cfg: SimConfig) -> list[str]:
    """Geoms (and finger bodies) of the forearm, wrist and hand-point bodies of a fingered model."""
    from zerohoi_env import hands
    from zerohoi_env.sim import hands as sim_hands

    side, group = name.split("_", 1)
    if group == "Elbow":
        return [
            f'{indent}<geom name="{name}_forearm{k}" type="capsule" fromto="{_fmt(a)} {_fmt(b)}" size="{r:g}"/>'
            for k, (a, b, r) in enumerate(hands.forearm_capsules(side))
        ]
    if group == "Wrist":
        fingers = sim_hands.finger_bodies_xml(side, indent)
        if cfg.pd_damping == "joint":
            fingers = _finger_kd_in_joints(fingers)
        lines = sim_hands.palm_geom_xml(side, indent) + fingers
        if not cfg.hand_self_collision:
            # contype 0, conaffinity 1: touched by the object and the floor (contype 1), not by
            # the body's geoms (contype 2) nor by each other.
            lines = [line.replace("<geom ", '<geom contype="0" conaffinity="1" ', 1) for line in lines]
        return lines
    return [indent + HAND_POINT_INERTIAL]


_NAME_ATTR = re.compile(r'<(joint|position) name="([^"]+)"')
_KV_ATTR = re.compile(r' kv="[^"]*"')


def _finger_kd_in_joints(lines: list[str]) -> list[str]:
    """Finger MJCF lines (``sim/hands.py``'s) with each hinge's ``kd`` moved from its position
    actuator's ``kv`` to the hinge's ``damping`` (``SimConfig.pd_damping="joint"``)."""
    from zerohoi_env import hands

    kd = dict(zip(hands.DOF_NAMES, hands.DOF_KD))
    out = []
    for line in lines:
        match = _NAME_ATTR.search(line)
        if match and match.group(2) in kd:
            if match.group(1) == "joint":
                line = line.replace("/>", f' damping="{kd[match.group(2)]:g}"/>', 1)
            else:
                line = _KV_ATTR.sub(' kv="0"', line, count=1)
        out.append(line)
    return out


_GAIN_ATTR = re.compile(r' (kp|kv|damping)="([^"]*)"')


def _scaled_finger_gains(lines: list[str], gain: tuple[float, float]) -> list[str]:
    """MJCF lines with each finger hinge's ``kp`` times its hand's ``gain`` (left, right) and its
    damping (``kv`` or the joint's ``damping``) times the square root."""
    from zerohoi_env import hands

    side_of = {name: hands.SIDES.index(name.split("_", 1)[0]) for name in hands.DOF_NAMES}
    out = []
    for line in lines:
        match = _NAME_ATTR.search(line)
        if match and match.group(2) in side_of:
            k = float(gain[side_of[match.group(2)]])
            factor = {"kp": k, "kv": np.sqrt(k), "damping": np.sqrt(k)}
            line = _GAIN_ATTR.sub(lambda a, f=factor: f' {a.group(1)}="{float(a.group(2)) * f[a.group(1)]:.9g}"', line)
        out.append(line)
    return out


def _actuators_xml(cfg: SimConfig) -> list[str]:
    lines = []
    for b in range(1, NUM_BODIES):
        name = BODY_NAMES[b]
        kp, kd = gains(name)
        if cfg.pd_damping == "joint":
            kd = 0.0
        limit = kp * FORCE_LIMIT_FRACTION_RAD
        for axis in HINGE_AXES:
            lines.append(
                f'    <position name="{name}_{axis}" joint="{name}_{axis}" kp="{kp:g}" kv="{kd:g}" '
                f'forcelimited="true" forcerange="{-limit:g} {limit:g}"/>'
            )
    if cfg.fingers:
        from zerohoi_env.sim import hands as sim_hands

        fingers = sim_hands.finger_actuators_xml("L") + sim_hands.finger_actuators_xml("R")
        lines += _finger_kd_in_joints(fingers) if cfg.pd_damping == "joint" else fingers
    return lines


def _contact_sensors_xml(cfg: SimConfig) -> list[str]:
    """Per body: the net force the object exerts on it (world frame, N) and whether it touches the floor.

    MuJoCo's contact sensors reduce the matching contacts in C after each constraint solve
    (``reduce="netforce"`` sums them in the world frame; the force is the one body1 exerts on
    body2), so the env reads all 24 forces as one slice of ``sensordata``.
    """
    # A fingered wrist counts its fingers' contacts too (its subtree: palm, phalanges, hand point).
    lines = [
        f'    <contact name="object_on_{n}" body1="object" {"subtree2" if cfg.fingers and n.endswith("_Wrist") else "body2"}="{n}" '
        'data="force" reduce="netforce" num="1"/>'
        for n in BODY_NAMES
    ]
    lines += [f'    <contact name="floor_{n}" body1="{n}" geom2="floor" data="found" reduce="netforce" num="1"/>' for n in BODY_NAMES]
    return lines


def _solver_xml(cfg: SimConfig) -> str:
    """``<option>`` attributes of the solver settings that differ from MuJoCo's defaults (so that the
    v0 and v1 models stay as they were)."""
    out = f' solver="{cfg.solver}"' if cfg.solver != "Newton" else ""
    return out + (f' iterations="{cfg.solver_iterations}"' if cfg.solver_iterations != 100 else "")


def support_xml(supports) -> list[str]:
    """Static box geoms of a task's :class:`~zerohoi_env.tasks.Support` s (a table), which collide
    with everything as the floor does."""
    return [
        f'    <geom name="support_{b.name}" type="box" pos="{" ".join(f"{x:.9g}" for x in b.center_m)}" '
        f'size="{" ".join(f"{x:.9g}" for x in b.half_size_m)}" rgba="0.55 0.45 0.35 1" contype="1" conaffinity="3"/>'
        for b in supports
    ]


def world_friction_xml(num_hulls: int, supports, friction: float) -> list[str]:
    """``<contact>`` lines that give the object's hulls' contacts with the world (the floor and the
    static supports) their own ``friction``: the world-object pairs are excluded from the automatic
    collision and added back as explicit pairs (condim 3, the geoms' solref)."""
    world = ["floor", *(f"support_{b.name}" for b in supports)]
    mu = f"{friction:g} {friction:g} 0.005 0.0001 0.0001"
    return ['    <exclude body1="world" body2="object"/>'] + [
        f'    <pair geom1="{w}" geom2="object_hull{i}" condim="3" friction="{mu}" solref="0.02 1"/>'
        for w in world
        for i in range(num_hulls)
    ]


def humanoid_xml(
    cfg: SimConfig,
    object_xml: list[str] | None = None,
    assets_xml: list[str] | None = None,
    exclude: bool = True,
    supports=(),
    contact_xml: list[str] | None = None,
    finger_gain: tuple[float, float] = (1.0, 1.0),
) -> str:
    """MJCF text of the humanoid on a floor, optionally with an object body and its mesh assets,
    static supports (:func:`support_xml`) and extra ``<contact>`` lines; a fingered body's finger
    gains scaled per hand by ``finger_gain`` (left, right; :func:`_scaled_finger_gains`)."""
    if cfg.pd_damping not in PD_DAMPING:
        raise ValueError(f"pd_damping: expected one of {PD_DAMPING}, got {cfg.pd_damping!r}")
    # Humanoid geoms: contype 2, conaffinity 1|2 (self-collision when enabled); floor and object
    # collide with everything.
    body_affinity = 3 if cfg.self_collision else 1
    excludes = []
    if exclude and cfg.self_collision:
        excludes = [f'    <exclude body1="{a}" body2="{b}"/>' for a, b in excluded_body_pairs()]
    if cfg.fingers:
        from zerohoi_env.sim import hands as sim_hands

        for side in ("L", "R"):
            excludes += sim_hands.finger_excludes_xml(side, f"{side}_Wrist", forearm_body=f"{side}_Elbow")
    lines = [
        '<mujoco model="zerohoi_humanoid">',
        '  <compiler angle="radian" autolimits="true"/>',
        f'  <option timestep="{cfg.timestep_s:.12g}" integrator="{cfg.integrator}" cone="elliptic" impratio="{cfg.impratio:g}"{_solver_xml(cfg)}/>',
        '  <visual><global offwidth="640" offheight="480"/><quality shadowsize="2048"/></visual>',
        "  <default>",
        f'    <geom condim="3" friction="{cfg.friction:g} 0.005 0.0001" solref="0.02 1" density="{body_geom.DENSITY_KG_M3:g}" '
        f'contype="2" conaffinity="{body_affinity}" rgba="0.75 0.6 0.5 1"/>',
        "  </default>",
        "  <asset>",
        '    <texture name="grid" type="2d" builtin="checker" rgb1="0.35 0.4 0.45" rgb2="0.25 0.3 0.35" width="256" height="256"/>',
        '    <material name="grid" texture="grid" texrepeat="8 8" reflectance="0.1"/>',
        *(assets_xml or []),
        "  </asset>",
        "  <worldbody>",
        '    <light name="key" pos="2 -2 4" dir="-0.5 0.5 -1" directional="true"/>',
        '    <geom name="floor" type="plane" size="0 0 0.05" material="grid" contype="1" conaffinity="3"/>',
        *support_xml(supports),
        '    <camera name="side" mode="targetbody" target="Pelvis" pos="0.5 -3.2 1.4"/>',
        *_body_xml(0, cfg, "    "),
        *(object_xml or []),
        "  </worldbody>",
        "  <actuator>",
        *_actuators_xml(cfg),
        "  </actuator>",
        "  <contact>",
        *excludes,
        *(contact_xml or []),
        "  </contact>",
        *(["  <sensor>", *_contact_sensors_xml(cfg), "  </sensor>"] if object_xml else []),
        "</mujoco>",
    ]
    if cfg.fingers and tuple(finger_gain) != (1.0, 1.0):
        lines = _scaled_finger_gains(lines, finger_gain)
    return "\n".join(lines)


OBJECT_TEXTURE_FILE = "object_texture.png"
"""Name of a textured object's image among the model's assets (``SimModel.assets``)."""


def _png(image: np.ndarray) -> bytes:
    from PIL import Image

    out = io.BytesIO()
    Image.fromarray(image).save(out, format="PNG")
    return out.getvalue()


def visual_mesh_xml(visual: trimesh.Trimesh) -> tuple[list[str], dict[str, bytes]]:
    """(asset lines, asset files) of the object's visual mesh: with a UV texture
    (:func:`zerohoi_env.objects.mesh_texture`), one vertex per distinct (vertex, UV) corner (MuJoCo's
    ``texcoord`` is per vertex, a seam vertex has a UV on each side), v counted from the image's
    top row as MuJoCo's inline ``texcoord`` reads it, and the image as a texture and material;
    otherwise the plain mesh (coloured by the geom's rgba)."""
    faces = np.asarray(visual.faces)
    texture = mesh_texture(visual)
    if texture is None:
        face = " ".join(str(int(i)) for i in np.ravel(faces))
        return [f'    <mesh name="object_visual" vertex="{_fmt(visual.vertices)}" face="{face}"/>'], {}
    corners = np.column_stack([faces.reshape(-1), texture.face_uv.reshape(-1, 2)])
    unique, inverse = np.unique(corners, axis=0, return_inverse=True)
    vertices = np.asarray(visual.vertices)[unique[:, 0].astype(np.int64)]
    uv = np.column_stack([unique[:, 1], 1.0 - unique[:, 2]])
    face = " ".join(str(int(i)) for i in np.ravel(inverse))
    lines = [
        f'    <mesh name="object_visual" vertex="{_fmt(vertices)}" texcoord="{_fmt(uv)}" face="{face}"/>',
        f'    <texture name="object_texture" type="2d" file="{OBJECT_TEXTURE_FILE}"/>',
        '    <material name="object_texture" texture="object_texture"/>',
    ]
    return lines, {OBJECT_TEXTURE_FILE: _png(texture.image)}


def object_xml(
    collision: list[trimesh.Trimesh], visual: trimesh.Trimesh, initial_pos: np.ndarray
) -> tuple[list[str], list[str], dict[str, bytes]]:
    """(worldbody lines, asset lines, asset files) of the object as a free body with explicit inertia."""
    if not 1 <= len(collision) <= 12:
        raise ValueError(f"collision: expected 1 to 12 convex hulls, got {len(collision)}")
    props = mass_properties(visual, OBJECT_DENSITY_KG_M3)
    inertia = props.inertia
    full = [inertia[0, 0], inertia[1, 1], inertia[2, 2], inertia[0, 1], inertia[0, 2], inertia[1, 2]]
    assets = [f'    <mesh name="hull{i}" vertex="{_fmt(h.vertices)}"/>' for i, h in enumerate(collision)]
    visual_lines, files = visual_mesh_xml(visual)
    assets += visual_lines
    lines = [
        f'    <body name="object" pos="{_fmt(initial_pos)}">',
        '      <freejoint name="object_root"/>',
        f'      <inertial pos="{_fmt(props.com)}" mass="{props.mass_kg:.9g}" fullinertia="{_fmt(full)}"/>',
    ]
    lines += [
        f'      <geom name="object_hull{i}" type="mesh" mesh="hull{i}" contype="1" conaffinity="3" group="3" rgba="0.2 0.6 0.9 0.4"/>'
        for i in range(len(collision))
    ]
    # A material's texture is tinted by the geom's rgba, so a textured geom has none.
    look = 'material="object_texture"' if files else 'rgba="0.72 0.52 0.3 1"'
    lines.append(f'      <geom name="object_visual" type="mesh" mesh="object_visual" contype="0" conaffinity="0" {look}/>')
    lines.append("    </body>")
    return lines, assets, files


class SimModel:
    """A compiled task model and the index arrays the env's hot path needs.

    Attributes (all in SMPL body order unless noted):
        model: the compiled ``mujoco.MjModel``.
        body_ids (24,): MuJoCo body id of each skeleton body; ``object_body`` the object's.
        hinge_qpos (69,), hinge_dof (69,): qpos / qvel addresses of the hinges, body 1..23 x (x, y, z);
            the actuators are in the same order, so ``ctrl[i]`` drives hinge ``i``.
        root_qpos (7,), root_dof (6,), object_qpos (7,), object_dof (6,): free-joint addresses.
        geom_slot (ngeom,): 0..23 the geom's SMPL body, ``OBJECT_SLOT`` the object, ``FLOOR_SLOT``
            the floor, -1 a support.
        object_force_adr, floor_found_adr: ``sensordata`` offsets of the 24 x 3 object forces and
            the 24 floor-contact counts (models with an object).
        finger_qpos (42,), finger_dof (42,): the finger hinges in ``hands.DOF_NAMES`` order (empty
            without fingers); their actuators follow the body's 69, so ``ctrl[69 + i]`` drives
            finger hinge ``i``.
        xml, assets: the MJCF text and the files it names (a textured object's image), what
            recompiling the model (``MjSpec.from_string(xml, assets=assets)``) needs.
    """

    def __init__(self, xml: str, cfg: SimConfig, has_object: bool, assets: dict[str, bytes] | None = None):
        self.xml = xml
        self.assets = dict(assets or {})
        self.config = cfg
        self.model = mujoco.MjModel.from_xml_string(xml, self.assets)
        m = self.model
        self.substeps = cfg.substeps
        self.body_ids = np.array([m.body(name).id for name in BODY_NAMES])
        hinge_joints = [m.joint(f"{BODY_NAMES[b]}_{a}").id for b in range(1, NUM_BODIES) for a in HINGE_AXES]
        self.hinge_qpos = m.jnt_qposadr[hinge_joints].copy()
        self.hinge_dof = m.jnt_dofadr[hinge_joints].copy()
        root = m.joint("root").id
        self.root_qpos = m.jnt_qposadr[root] + np.arange(7)
        self.root_dof = m.jnt_dofadr[root] + np.arange(6)
        self.has_object = has_object
        slot_of_body = np.full(m.nbody, -1)
        slot_of_body[self.body_ids] = np.arange(NUM_BODIES)
        if has_object:
            self.object_body = m.body("object").id
            obj = m.joint("object_root").id
            self.object_qpos = m.jnt_qposadr[obj] + np.arange(7)
            self.object_dof = m.jnt_dofadr[obj] + np.arange(6)
            slot_of_body[self.object_body] = OBJECT_SLOT
            self.object_force_adr = int(m.sensor_adr[m.sensor(f"object_on_{BODY_NAMES[0]}").id])
            self.floor_found_adr = int(m.sensor_adr[m.sensor(f"floor_{BODY_NAMES[0]}").id])
        finger_hinges = []
        if cfg.fingers:
            from zerohoi_env import hands

            finger_hinges = [m.joint(n).id for n in hands.DOF_NAMES]
            for j, name in enumerate(hands.FINGER_JOINT_NAMES):
                slot_of_body[m.body(name).id] = hands.WRIST_BODIES[j // hands.JOINTS_PER_HAND]
        self.finger_qpos = m.jnt_qposadr[finger_hinges].astype(np.int64)
        self.finger_dof = m.jnt_dofadr[finger_hinges].astype(np.int64)
        self.geom_slot = slot_of_body[m.geom_bodyid]
        self.geom_slot[m.geom("floor").id] = FLOOR_SLOT
        self.kp = m.actuator_gainprm[:, 0].copy()

    @property
    def object_mass_kg(self) -> float:
        return float(self.model.body_mass[self.object_body]) if self.has_object else 0.0


def build_humanoid(cfg: SimConfig = SimConfig()) -> SimModel:
    """The humanoid and floor alone (no object)."""
    return SimModel(humanoid_xml(cfg), cfg, has_object=False)


def build_task_model(
    collision: list[trimesh.Trimesh],
    visual: trimesh.Trimesh,
    object_pos: np.ndarray,
    cfg: SimConfig = SimConfig(),
    supports=(),
    category: str | None = None,
    finger_gain: tuple[float, float] = (1.0, 1.0),
) -> SimModel:
    """The humanoid, the floor and the object of a task (hulls for collision, visual mesh apart),
    and the task's static ``supports`` (``TaskBundle.supports``: a table); ``category`` picks the
    object's floor friction where ``cfg.object_floor_friction`` asks for it; ``finger_gain`` scales
    each hand's finger gains (:func:`humanoid_xml`)."""
    body_lines, assets, files = object_xml(collision, visual, object_pos)
    contact = []
    if cfg.object_floor_friction and category in FLOOR_FRICTION:
        contact = world_friction_xml(len(collision), supports, FLOOR_FRICTION[category])
    xml = humanoid_xml(cfg, body_lines, assets, supports=supports, contact_xml=contact, finger_gain=finger_gain)
    return SimModel(xml, cfg, has_object=True, assets=files)


def bundle_model(bundle, cfg: SimConfig = SimConfig()) -> SimModel:
    """The task model of a :class:`~zerohoi_env.tasks.TaskBundle`: its hulls and visual mesh, the
    object at its reference's first position, its supports, its category's floor friction and
    (``cfg.finger_gain_from_load``) its hands' load-following finger gains."""
    gain = (1.0, 1.0)
    if cfg.fingers and cfg.finger_gain_from_load:
        from zerohoi_env.sim.grip import bundle_finger_gains

        gain = tuple(bundle_finger_gains(bundle))
    return build_task_model(
        bundle.collision, bundle.object_mesh, bundle.reference.object_pos[0], cfg, bundle.supports, bundle.object_category, gain
    )
