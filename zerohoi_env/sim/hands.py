"""MJCF of the articulated hands of :mod:`zerohoi_env.hands`: finger bodies, PD actuators, exclusions.

Each finger joint is one MuJoCo body whose frame equals the joint's skeleton frame (no rest
rotation, origin at the joint), with one limited hinge per DoF in ``hands.DOF_NAMES`` order
(MuJoCo composes a body's hinges intrinsically, in the listed order, as ``hands.angles_to_hand_rot``
does), so the simulated ``xpos``/``xquat`` of the finger bodies are :func:`hands.finger_forward_kinematics`'s.
The hinge, body and actuator names are the DoF and joint names (``L_Index1_flex``, ``L_Index1``);
a site ``L_Index_tip`` marks each fingertip point.

The geoms are the table's capsules at ``hands.DENSITY_KG_M3``; friction, condim, contype and
conaffinity come from the model's ``<default>`` geom class, as the body's other geoms do.
"""

from __future__ import annotations

import numpy as np

from zerohoi_env import hands
from zerohoi_env import rotations as rot
from zerohoi_env.sim.model import SimConfig

_SIDE_INDEX = {"L": 0, "R": 1}


def _side(side: str) -> int:
    try:
        return _SIDE_INDEX[side]
    except KeyError:
        raise ValueError(f"side: expected 'L' or 'R', got {side!r}") from None


def _fmt(values) -> str:
    return " ".join(f"{float(v):.9g}" for v in np.ravel(values))


def finger_body_names(side: str) -> tuple[str, ...]:
    s = _side(side)
    return hands.FINGER_JOINT_NAMES[s * hands.JOINTS_PER_HAND : (s + 1) * hands.JOINTS_PER_HAND]


def finger_hinge_names(side: str) -> tuple[str, ...]:
    s = _side(side)
    return hands.DOF_NAMES[s * hands.DOFS_PER_HAND : (s + 1) * hands.DOFS_PER_HAND]


def palm_geom_xml(side: str, indent: str = "      ") -> list[str]:
    """The palm box geom, to go inside the wrist body (``body.py`` may own it instead)."""
    s = _side(side)
    center = hands.PALM_BOX_CENTER_LEFT_M @ (hands.MIRROR if s else np.eye(3))
    return [
        f'{indent}<geom name="{side}_palm" type="box" pos="{_fmt(center)}" size="{_fmt(hands.PALM_BOX_HALF_M)}" '
        f'density="{hands.DENSITY_KG_M3:g}"/>'
    ]


def finger_bodies_xml(side: str, indent: str = "      ", armature: float = hands.FINGER_ARMATURE_KG_M2) -> list[str]:
    """The nested finger bodies of one hand, to be inserted inside its wrist body."""
    s = _side(side)
    first = s * hands.JOINTS_PER_HAND
    pos, _, tips = hands.finger_forward_kinematics(
        np.zeros((2, 3)), np.tile([1.0, 0.0, 0.0, 0.0], (2, 1)), np.tile([1.0, 0.0, 0.0, 0.0], (hands.NUM_FINGER_JOINTS, 1))
    )
    lines: list[str] = []
    for f in range(len(hands.FINGERS)):
        depth = indent
        for k in range(hands.JOINTS_PER_FINGER):
            j = first + 3 * f + k
            name = hands.FINGER_JOINT_NAMES[j]
            lines.append(f'{depth}<body name="{name}" pos="{_fmt(hands.FINGER_REST_OFFSETS[j])}">')
            inner = depth + "  "
            for d in np.flatnonzero(hands.DOF_JOINT == j):
                lo, hi = hands.DOF_LOWER_RAD[d], hands.DOF_UPPER_RAD[d]
                lines.append(
                    f'{inner}<joint name="{hands.DOF_NAMES[d]}" type="hinge" axis="{_fmt(hands.DOF_AXIS[d])}" '
                    f'limited="true" range="{lo:.9g} {hi:.9g}" armature="{armature:g}"/>'
                )
            end = (tips[first // 3 + f] if k == 2 else pos[j + 1]) - pos[j]
            lines.append(
                f'{inner}<geom name="{name}_cap" type="capsule" fromto="0 0 0 {_fmt(end)}" '
                f'size="{hands.SEGMENT_RADIUS_M[j]:g}" density="{hands.DENSITY_KG_M3:g}"/>'
            )
            if k == 2:
                lines.append(f'{inner}<site name="{side}_{hands.FINGERS[f]}_tip" pos="{_fmt(end)}" size="0.003"/>')
            depth = inner
        for k in reversed(range(hands.JOINTS_PER_FINGER)):
            lines.append(f"{indent}{'  ' * k}</body>")
    return lines


def finger_actuators_xml(side: str, indent: str = "    ") -> list[str]:
    """One position actuator (MuJoCo's PD) per finger hinge, named as the hinge."""
    s = _side(side)
    lines = []
    for d in range(s * hands.DOFS_PER_HAND, (s + 1) * hands.DOFS_PER_HAND):
        limit = hands.DOF_FORCE_LIMIT_NM[d]
        lines.append(
            f'{indent}<position name="{hands.DOF_NAMES[d]}" joint="{hands.DOF_NAMES[d]}" kp="{hands.DOF_KP[d]:g}" '
            f'kv="{hands.DOF_KD[d]:g}" forcelimited="true" forcerange="{-limit:g} {limit:g}"/>'
        )
    return lines


def finger_exclusion_pairs(side: str, hand_body: str, forearm_body: str | None = None) -> list[tuple[str, str]]:
    """Body pairs of one hand kept out of self-collision.

    Every pair among the palm and the 15 phalanges: neighbouring fingers lie 0.5-2.5 mm apart and
    the thumb's base sits inside the palm, so any self-contact there is an artefact of the
    primitives, and a grasp is about the object. Parent-child pairs are listed too, as MuJoCo's
    ``filterparent`` does not apply once the wrist is welded to the world. Also the phalanges
    against the forearm, whose capsule reaches past the wrist.
    """
    bodies = (hand_body,) + finger_body_names(side)
    pairs = [(a, b) for i, a in enumerate(bodies) for b in bodies[i + 1 :]]
    if forearm_body is not None:
        pairs += [(forearm_body, b) for b in finger_body_names(side)]
    return pairs


def finger_excludes_xml(side: str, hand_body: str, forearm_body: str | None = None, indent: str = "    ") -> list[str]:
    return [f'{indent}<exclude body1="{a}" body2="{b}"/>' for a, b in finger_exclusion_pairs(side, hand_body, forearm_body)]


def hand_rot_to_finger_hinges(hand_rot: np.ndarray) -> np.ndarray:
    """(T, 30, 4) local finger rotations -> (T, 42) hinge angles, unwrapped over time."""
    return np.unwrap(hands.hand_rot_to_angles(hand_rot), axis=0)


def finger_hinges_to_hand_rot(hinges: np.ndarray) -> np.ndarray:
    """(T, 42) hinge angles -> (T, 30, 4) local finger rotations (w >= 0)."""
    return rot.positive_w(hands.angles_to_hand_rot(hinges))


def welded_hand_xml(
    side: str,
    wrist_pos: np.ndarray,
    wrist_quat: np.ndarray,
    cfg: SimConfig = SimConfig(),
    object_lines: list[str] = (),
    asset_lines: list[str] = (),
) -> str:
    """A stand-alone model: one hand on a wrist welded to the world (with its forearm stub), an
    optional object, and the task model's physics options and geom defaults. For grasp checks."""
    s = _side(side)
    name = f"{side}_Wrist"
    forearm = hands.forearm_capsules(side)[-1]
    elbow_offset = -hands.REST_OFFSETS[hands.WRIST_BODIES[s]]
    lines = [
        '<mujoco model="zerohoi_hand">',
        '  <compiler angle="radian" autolimits="true"/>',
        f'  <option timestep="{cfg.timestep_s:.12g}" integrator="{cfg.integrator}" cone="elliptic" impratio="{cfg.impratio:g}"/>',
        "  <default>",
        f'    <geom condim="3" friction="{cfg.friction:g} 0.005 0.0001" solref="0.02 1" density="{hands.DENSITY_KG_M3:g}" '
        'contype="2" conaffinity="3"/>',
        "  </default>",
        "  <asset>",
        *asset_lines,
        "  </asset>",
        "  <worldbody>",
        f'    <body name="{name}" pos="{_fmt(wrist_pos)}" quat="{_fmt(wrist_quat)}">',
        f'      <geom name="{side}_forearm" type="capsule" fromto="{_fmt(elbow_offset + forearm[0])} {_fmt(elbow_offset + forearm[1])}" '
        f'size="{forearm[2]:g}"/>',
        *palm_geom_xml(side),
        *finger_bodies_xml(side),
        "    </body>",
        *object_lines,
        "  </worldbody>",
        "  <actuator>",
        *finger_actuators_xml(side),
        "  </actuator>",
        "  <contact>",
        *finger_excludes_xml(side, name),
        "  </contact>",
        "</mujoco>",
    ]
    return "\n".join(lines)


def simulate_hold(
    side: str,
    wrist_pos: np.ndarray,
    wrist_quat: np.ndarray,
    object_mesh,
    object_mass_kg: float,
    start_angles: np.ndarray,
    target_angles: np.ndarray,
    seconds: float,
    cfg: SimConfig = SimConfig(),
) -> np.ndarray:
    """Hold an object with a welded hand under gravity; the object's centre-of-mass path (N, 3).

    The object (a watertight mesh at its world pose, colliding as its convex hull) starts at rest,
    the fingers at ``start_angles`` (42,) and PD-tracking ``target_angles`` (42,) throughout; one row
    per policy step (``cfg.policy_hz``), the first the initial position.
    """
    import mujoco

    s = _side(side)
    hull = object_mesh.convex_hull
    solid = object_mesh.copy()
    solid.density = object_mass_kg / object_mesh.volume
    inertia = solid.moment_inertia
    full = [inertia[0, 0], inertia[1, 1], inertia[2, 2], inertia[0, 1], inertia[0, 2], inertia[1, 2]]
    body = [
        '    <body name="object">',
        '      <freejoint name="object_root"/>',
        f'      <inertial pos="{_fmt(solid.center_mass)}" mass="{object_mass_kg:.9g}" fullinertia="{_fmt(full)}"/>',
        '      <geom name="object_hull" type="mesh" mesh="object_hull" contype="1" conaffinity="3"/>',
        "    </body>",
    ]
    model = mujoco.MjModel.from_xml_string(
        welded_hand_xml(side, wrist_pos, wrist_quat, cfg, body, [f'    <mesh name="object_hull" vertex="{_fmt(hull.vertices)}"/>'])
    )
    data = mujoco.MjData(model)
    hinge_qpos = np.array([model.jnt_qposadr[model.joint(n).id] for n in finger_hinge_names(side)])
    own = slice(s * hands.DOFS_PER_HAND, (s + 1) * hands.DOFS_PER_HAND)
    data.qpos[hinge_qpos] = np.asarray(start_angles)[own]
    data.ctrl[:] = np.asarray(target_angles)[own]
    mujoco.mj_forward(model, data)
    obj = model.body("object").id
    path = [data.xipos[obj].copy()]
    for _ in range(round(seconds * cfg.policy_hz)):
        for _ in range(cfg.substeps):
            mujoco.mj_step(model, data)
        path.append(data.xipos[obj].copy())
    return np.array(path)
