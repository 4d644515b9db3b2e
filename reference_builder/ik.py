"""Analytic two-bone inverse kinematics on the skeleton, batched over frames.

Used by the motion primitives (feet on footsteps, palms on the object) and by foot locking. A
chain is three bodies ``(a, b, c)`` (shoulder, elbow, wrist or hip, knee, ankle): the rotation of
body ``a`` swings the bone a->b, that of ``b`` the bone b->c. The solution keeps the parent of
``a`` fixed, bends the chain in the plane spanned by the target direction and a pole vector
(elbows back and out, knees forward), and sets the global rotation of ``c`` (the hand or foot)
to a requested orientation or keeps the one it had.
"""

from __future__ import annotations

import numpy as np

from zerohoi_env import rotations as rot
from zerohoi_env.skeleton import PARENTS, REST_OFFSETS, forward_kinematics

LEFT_ARM = (16, 18, 20)
RIGHT_ARM = (17, 19, 21)
LEFT_LEG = (1, 4, 7)
RIGHT_LEG = (2, 5, 8)


def _unit(v: np.ndarray, fallback: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    fb = np.broadcast_to(fallback, v.shape)
    return np.where(n > 1e-9, v / np.maximum(n, 1e-12), fb)


def frame_rotation(primary: np.ndarray, secondary: np.ndarray, primary0: np.ndarray, secondary0: np.ndarray) -> np.ndarray:
    """(T, 4) rotations taking the reference directions (primary0, secondary0) onto (primary,
    secondary); ``secondary`` is orthogonalised against ``primary`` first."""

    def basis(p, s):
        p = _unit(p, np.array([1.0, 0.0, 0.0]))
        s = s - np.sum(s * p, axis=-1, keepdims=True) * p
        s = _unit(s, np.array([0.0, 0.0, 1.0]))
        return np.stack([p, s, np.cross(p, s)], axis=-1)

    primary, secondary = np.broadcast_arrays(np.asarray(primary, float), np.asarray(secondary, float))
    b = basis(primary, secondary)
    b0 = basis(np.broadcast_to(primary0, primary.shape), np.broadcast_to(secondary0, secondary.shape))
    return rot.from_matrix(b @ np.swapaxes(b0, -1, -2))


def two_bone_ik(
    root_pos: np.ndarray,
    local_rot: np.ndarray,
    chain: tuple[int, int, int],
    target: np.ndarray,
    pole: np.ndarray,
    end_rot: np.ndarray | None = None,
) -> np.ndarray:
    """Local rotations (T, 24, 4) with the end joint of ``chain`` on ``target`` (T, 3) where it is
    reachable (else as close as the stretched chain allows, 0.1 % short of straight).

    Args:
        pole: (T, 3) or (3,) direction the middle joint bends towards.
        end_rot: (T, 4) desired global rotation of body ``c``; None keeps its current global one.
    """
    a, b, c = chain
    local = np.array(local_rot, dtype=np.float64, copy=True)
    joints, grot = forward_kinematics(root_pos, local)
    num = len(local)
    target = np.broadcast_to(np.asarray(target, dtype=np.float64), (num, 3))
    pole = np.broadcast_to(np.asarray(pole, dtype=np.float64), (num, 3))
    pa, pb, pc = joints[:, a], joints[:, b], joints[:, c]
    l1 = np.linalg.norm(pb - pa, axis=-1)
    l2 = np.linalg.norm(pc - pb, axis=-1)
    to_target = target - pa
    u = _unit(to_target, np.array([0.0, 0.0, -1.0]))
    d = np.clip(np.linalg.norm(to_target, axis=-1), np.abs(l1 - l2) + 1e-4, (l1 + l2) * 0.999)
    w = pole - np.sum(pole * u, axis=-1, keepdims=True) * u
    w = _unit(w, np.cross(u, np.array([0.0, 1.0, 0.0])))
    cos_alpha = np.clip((l1**2 + d**2 - l2**2) / (2 * l1 * d), -1.0, 1.0)
    alpha = np.arccos(cos_alpha)[:, None]
    pb_new = pa + l1[:, None] * (np.cos(alpha) * u + np.sin(alpha) * w)
    pc_new = pa + d[:, None] * u
    dq_a = rot.between_vectors(pb - pa, pb_new - pa)
    ga = rot.multiply(dq_a, grot[:, a])
    pc_mid = pb_new + rot.rotate(dq_a, pc - pb)
    dq_b = rot.between_vectors(pc_mid - pb_new, pc_new - pb_new)
    gb = rot.multiply(dq_b, rot.multiply(dq_a, grot[:, b]))
    gc = grot[:, c] if end_rot is None else np.broadcast_to(end_rot, (num, 4))
    local[:, a] = rot.relative(grot[:, PARENTS[a]], ga)
    local[:, b] = rot.relative(ga, gb)
    local[:, c] = rot.relative(gb, gc)
    return local


def swing_twist(q: np.ndarray, axis: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Split rotations ``q`` (..., 4) into ``swing * twist`` with ``twist`` about ``axis`` (3,)."""
    axis = np.asarray(axis, dtype=np.float64) / np.linalg.norm(axis)
    proj = np.sum(q[..., 1:] * axis, axis=-1, keepdims=True) * axis
    twist = np.concatenate([q[..., :1], proj], axis=-1)
    norm = np.linalg.norm(twist, axis=-1, keepdims=True)
    twist = np.where(norm > 1e-9, twist / np.maximum(norm, 1e-12), rot.identity(q.shape[:-1]))
    return rot.multiply(q, rot.conjugate(twist)), twist


def twist_to_parent(local_rot: np.ndarray, body: int) -> np.ndarray:
    """Move the twist of ``body``'s local rotation about its bone from the parent into the parent
    (a wrist's roll into forearm pronation). Every global rotation below and every joint position
    is unchanged: the parent turns about the very axis its child's offset lies on."""
    local = np.array(local_rot, dtype=np.float64, copy=True)
    parent = PARENTS[body]
    axis = REST_OFFSETS[body]
    _, twist = swing_twist(local[:, body], axis)
    local[:, parent] = rot.normalize(rot.multiply(local[:, parent], twist))
    local[:, body] = rot.normalize(rot.multiply(rot.conjugate(twist), local[:, body]))
    return local


def hold_relative_to_object(
    root_pos: np.ndarray,
    local_rot: np.ndarray,
    chain: tuple[int, int, int],
    wrist_rel_pos: np.ndarray,
    wrist_rel_rot: np.ndarray,
    object_pos: np.ndarray,
    object_rot: np.ndarray,
    weight: np.ndarray,
) -> np.ndarray:
    """Local rotations with the wrist of ``chain`` put back at a pose given in the object's frame
    (``wrist_rel_pos`` (T, 3), ``wrist_rel_rot`` (T, 4): typically the motion prior's grasp), blended
    by ``weight`` (T,) in [0, 1] from the current wrist pose; frames of zero weight are unchanged.

    This is how a held object stays in the hands of a reference whose arms were reconstructed from
    milestones: the elbow keeps the side it bends to (the pole is the current elbow direction)."""
    local = np.array(local_rot, dtype=np.float64, copy=True)
    on = np.flatnonzero(np.asarray(weight) > 0)
    if len(on) == 0:
        return local
    a, b, c = chain
    joints, grot = forward_kinematics(root_pos[on], local[on])
    w = np.asarray(weight, dtype=np.float64)[on, None]
    want_pos = object_pos[on] + rot.rotate(object_rot[on], wrist_rel_pos[on])
    want_rot = rot.multiply(object_rot[on], wrist_rel_rot[on])
    target = joints[:, c] + w * (want_pos - joints[:, c])
    end_rot = rot.slerp(grot[:, c], want_rot, w[:, 0])
    pole = joints[:, b] - joints[:, a]
    local[on] = twist_to_parent(two_bone_ik(root_pos[on], local[on], chain, target, pole, end_rot=end_rot), c)
    return local
