"""Reward terms of the HOI-tracking task, as pure numpy functions (the paper's section 4.5).

All positions in metres, velocities in m/s and rad/s, rotations as wxyz unit quaternions, forces
in newtons; arrays in the SMPL body order.

* ``R_body = exp(λ_p Σ_j ||p_j - p̂_j||² + λ_r Σ_j θ_j² + λ_v Σ_j ||v_j - v̂_j||² + λ_ω Σ_j ||ω_j - ω̂_j||²)``
  over all 24 bodies. The paper writes the rotation term as ``||q ⊗ q̂||²``, which is 1 for any
  unit quaternions; the evident intent, used here, is the geodesic angle
  ``θ_j = angle(q̂_j⁻¹ q_j)``.
* ``R_obj``: the same form over the object's position, orientation, linear and angular
  velocity. The paper gives no weights; ours (``RewardWeights.obj_*``) make a 10 cm position
  error, a 0.5 rad orientation error or a 1 m/s velocity error each cost about a factor e^-0.2 to
  e^-0.5.
* ``R_reg = exp(λ_a ||a|| + λ_acc Σ_j ||v_j,t - v_j,t-1||)`` (paper: λ_a = λ_acc = -0.01),
  ``a`` the policy action and ``v_j`` the body velocities of two consecutive policy steps.
* ``R_contact = exp(λ_c Σ_j |I(|F_j| < thr) - L_j|)`` (paper: λ_c = -3) over the labelled parts
  only, ``F_j`` the force between the object and the bodies of part j (floor contacts are not
  object forces), ``L_j = 1`` for parts labelled "separate", ``0`` for "contact"; ``thr`` is
  ``contact_threshold_n`` = 1 N (below the weight of a 0.2 kg object, above solver noise).
  A labelled part covers the bodies of ``zerohoi_env.skeleton.LABEL_PART_BODIES``.
* Combination: the paper multiplies R_body R_obj R_reg into its imitation reward and calls the
  contact reward "additional" without saying how it is combined. Our default ("product") is
  ``R_body * R_obj * R_reg * R_contact``; "sum" is the weighted sum with ``RewardWeights.w_*``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from zerohoi_env.skeleton import BODY_INDEX, LABEL_PART_BODIES, LABEL_PARTS, NUM_BODIES

REWARD_MODES = ("product", "sum")


@dataclass(frozen=True)
class RewardWeights:
    """Exponent weights (negative) and combination weights; defaults are the paper's table
    where it has one (body, regularisation, contact) and ours where it has none (object, sum)."""

    body_pos: float = -1.0  # per m^2, summed over bodies
    body_rot: float = -0.3  # per rad^2
    body_vel: float = -0.02  # per (m/s)^2
    body_angvel: float = -0.02  # per (rad/s)^2
    obj_pos: float = -20.0
    obj_rot: float = -2.0
    obj_vel: float = -0.2
    obj_angvel: float = -0.02
    action: float = -0.01
    acc: float = -0.01
    contact: float = -3.0
    contact_threshold_n: float = 1.0
    w_body: float = 0.4
    w_obj: float = 0.3
    w_reg: float = 0.1
    w_contact: float = 0.2


def geodesic_angle(q: np.ndarray, q_ref: np.ndarray) -> np.ndarray:
    """Rotation angle (rad, in [0, pi]) of ``q_ref^-1 q`` for unit quaternions (..., 4)."""
    dot = np.abs(np.sum(q * q_ref, axis=-1))
    return 2.0 * np.arccos(np.minimum(dot, 1.0))


def _row_dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.einsum("...i,...i->...", a, b)


def squared_errors(pos, pos_ref, quat, quat_ref, vel, vel_ref, angvel, angvel_ref) -> np.ndarray:
    """(4, N) per-entity squared errors of N bodies (arrays (N, 3), quaternions (N, 4)): rows
    ||Δp||² (m²), θ² (rad², geodesic), ||Δv||² ((m/s)²), ||Δω||² ((rad/s)²)."""
    out = np.empty((4, len(quat)))
    for row, (x, x_ref) in zip((0, 2, 3), ((pos, pos_ref), (vel, vel_ref), (angvel, angvel_ref))):
        diff = np.asarray(x, dtype=np.float64) - x_ref
        out[row] = _row_dot(diff, diff)
    out[1] = geodesic_angle(np.asarray(quat, dtype=np.float64), np.asarray(quat_ref, dtype=np.float64)) ** 2
    return out


def tracking_reward(errors: np.ndarray, lambdas: tuple[float, float, float, float]) -> float:
    """``exp(λ_p Σ||Δp||² + λ_r Σθ² + λ_v Σ||Δv||² + λ_ω Σ||Δω||²)`` from (4, N) ``squared_errors``."""
    return float(np.exp(np.dot(lambdas, errors.sum(axis=1))))


def body_lambdas(w: RewardWeights) -> tuple[float, float, float, float]:
    return (w.body_pos, w.body_rot, w.body_vel, w.body_angvel)


def object_lambdas(w: RewardWeights) -> tuple[float, float, float, float]:
    return (w.obj_pos, w.obj_rot, w.obj_vel, w.obj_angvel)


def body_reward(pos, pos_ref, quat, quat_ref, vel, vel_ref, angvel, angvel_ref, w: RewardWeights = RewardWeights()) -> float:
    """R_body over the 24 bodies: arrays (24, 3) and (24, 4)."""
    return tracking_reward(squared_errors(pos, pos_ref, quat, quat_ref, vel, vel_ref, angvel, angvel_ref), body_lambdas(w))


def object_reward(pos, pos_ref, quat, quat_ref, vel, vel_ref, angvel, angvel_ref, w: RewardWeights = RewardWeights()) -> float:
    """R_obj of the object: arrays (3,) and (4,)."""
    errors = squared_errors(
        *(np.asarray(x, dtype=np.float64)[None] for x in (pos, pos_ref, quat, quat_ref, vel, vel_ref, angvel, angvel_ref))
    )
    return tracking_reward(errors, object_lambdas(w))


def regularisation_reward(action: np.ndarray, vel: np.ndarray, prev_vel: np.ndarray, w: RewardWeights = RewardWeights()) -> float:
    """R_reg from the action (69,) and the body velocities (24, 3) of this and the previous step."""
    dv = vel - prev_vel
    acc = float(np.add.reduce(np.sqrt(_row_dot(dv, dv))))
    return math.exp(w.action * math.sqrt(float(np.dot(action, action))) + w.acc * acc)


def part_matrix() -> np.ndarray:
    """(17, 24) 0/1 matrix: row j sums the bodies of labelled part ``LABEL_PARTS[j]``."""
    mat = np.zeros((len(LABEL_PARTS), NUM_BODIES))
    for j, part in enumerate(LABEL_PARTS):
        mat[j, [BODY_INDEX[b] for b in LABEL_PART_BODIES[part]]] = 1.0
    return mat


@dataclass(frozen=True)
class ContactLabels:
    """The labelled parts of a task: which ``LABEL_PARTS`` rows, and ``L_j`` for each."""

    parts: np.ndarray  # (P,) indices into LABEL_PARTS
    separate: np.ndarray  # (P,) L_j: 1.0 for "separate", 0.0 for "contact"
    matrix: np.ndarray  # (P, 24) rows of part_matrix() for these parts

    @classmethod
    def from_lists(cls, contact: list[str], separate: list[str]) -> ContactLabels:
        unknown = [p for p in list(contact) + list(separate) if p not in LABEL_PARTS]
        if unknown:
            raise ValueError(f"contact/separate: unknown body parts {unknown}; labelled parts are {', '.join(LABEL_PARTS)}")
        parts = np.array([LABEL_PARTS.index(p) for p in list(contact) + list(separate)], dtype=np.int64)
        return cls(parts=parts, separate=np.array([0.0] * len(contact) + [1.0] * len(separate)), matrix=part_matrix()[parts])


def labelled_part_forces(body_forces: np.ndarray, labels: ContactLabels) -> np.ndarray:
    """(..., P) magnitude of the summed object force (N) on each labelled part from (..., 24, 3) body forces."""
    f = labels.matrix @ body_forces
    return np.sqrt(_row_dot(f, f))


def part_touches(part_forces_n: np.ndarray, w: RewardWeights = RewardWeights()) -> np.ndarray:
    """Whether each part touches the object: its summed object force reaches ``contact_threshold_n``.

    The project's one definition of contact in simulation: the contact reward, the kernel and the
    rollouts' ``label_agreement`` all use it.
    """
    return np.asarray(part_forces_n) >= w.contact_threshold_n


def contact_reward(part_forces_n: np.ndarray, labels: ContactLabels, w: RewardWeights = RewardWeights()) -> tuple[float, float]:
    """``(R_contact, label_match)`` from the (P,) labelled-part force magnitudes.

    ``label_match`` is the share of labelled parts whose simulated contact state agrees with the
    label (1.0 when no part is labelled).
    """
    if labels.parts.size == 0:
        return 1.0, 1.0
    mismatch = np.count_nonzero(part_touches(part_forces_n, w) == (labels.separate > 0.5))
    return math.exp(w.contact * mismatch), 1.0 - mismatch / int(labels.parts.size)


def combine(
    r_body: float, r_obj: float, r_reg: float, r_contact: float, mode: str = "product", w: RewardWeights = RewardWeights()
) -> float:
    """The step reward from its four terms (see the module docstring)."""
    if mode == "product":
        return r_body * r_obj * r_reg * r_contact
    if mode == "sum":
        return w.w_body * r_body + w.w_obj * r_obj + w.w_reg * r_reg + w.w_contact * r_contact
    raise ValueError(f"reward_mode: expected one of {REWARD_MODES}, got {mode!r}")
