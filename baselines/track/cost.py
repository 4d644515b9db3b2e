"""The tracker's planning cost as pure numpy functions over batches of rolled-out steps.

Shapes: ``S`` candidates, ``H`` horizon steps, 25 entities (24 bodies in SMPL order, then the
object), 24 bodies for forces; SI units (m, m/s, rad, rad/s, N). Every term is per 30 Hz step and
read at the env's instants (the last physics substep of a step), from the sensors of
:func:`baselines.track.engine.tracking_model`.

The core is the task's own reward: ``-log R_body - log R_obj - log R_reg - log R_contact`` with
:mod:`zerohoi_env.rewards`' definitions (its ``squared_errors``, lambdas and part forces), so a
candidate that the cost prefers is one the env would reward more; the tracker's additions
(object position/velocity, grip and free hands, balance, pelvis height, fall) are weighted on top.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from baselines.track.config import CostWeights
from zerohoi_env import rewards as rw
from zerohoi_env.skeleton import FOOT_JOINTS, L_HAND, L_WRIST, NUM_BODIES, R_HAND, R_WRIST

OBJECT = NUM_BODIES
HAND_BODIES = np.array([[L_WRIST, L_HAND], [R_WRIST, R_HAND]])
FOOT_BODIES = np.array(FOOT_JOINTS)
NON_FOOT = np.setdiff1d(np.arange(NUM_BODIES), FOOT_BODIES)
FALL_HEIGHT_M = 0.3  # the env's termination height


@dataclass(frozen=True)
class Targets:
    """Reference values per frame (T frames) in the cost's layout."""

    pos: np.ndarray  # (T, 25, 3)
    quat: np.ndarray  # (T, 25, 4)
    vel: np.ndarray  # (T, 25, 3), backward differences like the env's
    angvel: np.ndarray  # (T, 25, 3)
    com: np.ndarray  # (T, 3) humanoid centre of mass
    hand_contact: np.ndarray  # (T, 2) bool: left/right hand should hold the object at frame t

    def window(self, frames: np.ndarray) -> Targets:
        return Targets(*(getattr(self, f)[frames] for f in ("pos", "quat", "vel", "angvel", "com", "hand_contact")))


def entity_velocities(pos: np.ndarray, prev_pos: np.ndarray, prev_vel: np.ndarray, fps: float) -> tuple[np.ndarray, np.ndarray]:
    """(velocity, velocity one step earlier), both (S, H, 25, 3) m/s, by the env's rule: the
    position difference across one policy step; ``prev_pos``/``prev_vel`` (25, 3) belong to the
    step before the horizon."""
    before = np.concatenate([np.broadcast_to(prev_pos, pos[:, :1].shape), pos[:, :-1]], axis=1)
    vel = (pos - before) * fps
    vel_before = np.concatenate([np.broadcast_to(prev_vel, vel[:, :1].shape), vel[:, :-1]], axis=1)
    return vel, vel_before


def _errors(pos, quat, vel, angvel, ref: Targets) -> np.ndarray:
    """(4, S, H, 25) squared errors by :func:`zerohoi_env.rewards.squared_errors`."""
    lead = pos.shape[:-1]
    tile = lambda x: np.broadcast_to(x, lead + x.shape[-1:]).reshape(-1, x.shape[-1])  # noqa: E731
    flat = rw.squared_errors(
        pos.reshape(-1, 3),
        tile(ref.pos),
        quat.reshape(-1, 4),
        tile(ref.quat),
        vel.reshape(-1, 3),
        tile(ref.vel),
        angvel.reshape(-1, 3),
        tile(ref.angvel),
    )
    return flat.reshape(4, *lead)


def reward_log_terms(
    pos, quat, angvel, vel, vel_before, force, action, ref: Targets, labels: rw.ContactLabels, w: rw.RewardWeights
) -> dict[str, np.ndarray]:
    """``log R_body``, ``log R_obj``, ``log R_reg``, ``log R_contact`` per step (S, H), and the
    (4, S, H, 25) squared errors they came from.

    ``action`` (S, H, 69) is the env's residual action (offset / residual scale), whose norm
    R_reg penalises.
    """
    err = _errors(pos, quat, vel, angvel, ref)
    log_body = np.tensordot(rw.body_lambdas(w), err[..., :NUM_BODIES].sum(axis=-1), axes=1)
    log_obj = np.tensordot(rw.object_lambdas(w), err[..., OBJECT], axes=1)
    dv = vel[..., :NUM_BODIES, :] - vel_before[..., :NUM_BODIES, :]
    acc = np.sqrt(np.einsum("...i,...i->...", dv, dv)).sum(axis=-1)
    log_reg = w.action * np.linalg.norm(action, axis=-1) + w.acc * acc
    if labels.parts.size:
        free = rw.labelled_part_forces(force, labels) < w.contact_threshold_n
        log_contact = w.contact * np.count_nonzero(free != (labels.separate > 0.5), axis=-1)
    else:
        log_contact = np.zeros(pos.shape[:2])
    return {"log_body": log_body, "log_obj": log_obj, "log_reg": log_reg, "log_contact": log_contact, "errors": err}


def hand_force_n(force: np.ndarray) -> np.ndarray:
    """(S, H, 2) magnitude of the object's force on the left/right hand (wrist + hand bodies)."""
    per_hand = force[..., HAND_BODIES[:, 0], :] + force[..., HAND_BODIES[:, 1], :]
    return np.linalg.norm(per_hand, axis=-1)


def support_offset_m(pos: np.ndarray, com: np.ndarray) -> np.ndarray:
    """(..., 2) horizontal offset of the centre of mass from the feet's mean position."""
    return com[..., :2] - pos[..., FOOT_BODIES, :2].mean(axis=-2)


def fallen(pos: np.ndarray, floor: np.ndarray) -> np.ndarray:
    """(S, H) bool: the env's fall rule (a non-foot body below 0.3 m while touching the floor)."""
    return ((pos[..., NON_FOOT, 2] < FALL_HEIGHT_M) & (floor[..., NON_FOOT] > 0.0)).any(axis=-1)


def step_costs(
    sensors: dict[str, np.ndarray],
    vel: np.ndarray,
    vel_before: np.ndarray,
    action: np.ndarray,
    ref: Targets,
    labels: rw.ContactLabels,
    reward_weights: rw.RewardWeights,
    cw: CostWeights,
) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Total cost (S, H) and its terms; ``sensors`` as :meth:`SensorLayout.split` gives them."""
    pos, com = sensors["pos"], sensors["com"]
    terms = reward_log_terms(
        pos, sensors["quat"], sensors["angvel"], vel, vel_before, sensors["force"], action, ref, labels, reward_weights
    )
    err = terms["errors"]
    grip = np.minimum(hand_force_n(sensors["force"]), cw.grip_cap_n) / cw.grip_cap_n
    balance = support_offset_m(pos, com) - support_offset_m(ref.pos, ref.com)
    extras = {
        "object": cw.object_pos_per_m2 * err[0, ..., OBJECT] + cw.object_vel_per_m2s2 * err[2, ..., OBJECT],
        "grip": -cw.grip * (grip * ref.hand_contact).sum(axis=-1),
        "free_hand": cw.free_hand * (grip * ~ref.hand_contact).sum(axis=-1),
        "balance": cw.balance_per_m2 * (balance**2).sum(axis=-1),
        "root_height": cw.root_height_per_m2 * (pos[..., 0, 2] - ref.pos[..., 0, 2]) ** 2,
        "fall": cw.fall * fallen(pos, sensors["floor"]),
    }
    total = -(cw.body * terms["log_body"] + cw.obj * terms["log_obj"] + cw.reg * terms["log_reg"] + cw.contact * terms["log_contact"])
    total = total + sum(extras.values())
    return total, {**terms, **extras}
