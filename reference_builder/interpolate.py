"""Milestones to a dense 30 fps reference: interpolation, object attachment and foot locking.

- Human: with a dense motion prior (the paper keeps the text-to-motion model's global path), the
  milestones' corrections to the prior (per-joint rotation residuals ``q_fit * q_prior^-1`` and
  root offsets) are interpolated, by piecewise slerp and a cubic spline, and applied to the prior;
  without a prior the milestones themselves are interpolated the same way. Either way every
  milestone frame is reproduced exactly, and frames outside the first/last milestone hold the
  nearest correction.
- Object: the object pose relative to the holding hand(s) (the Wrist body frame) is interpolated
  between milestones and composed with the dense hands, so a held object stays attached; a free
  object (no hand contact) is interpolated directly.
- Foot locking (:func:`lock_feet`): stance phases are detected from ankle height and speed; in
  each the ankle is pinned to where the phase began (position and orientation) by leg IK, with a
  short blend in and out, so the reference's own FS stays low.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.interpolate import CubicSpline

from reference_builder import ik
from zerohoi_env import rotations as rot
from zerohoi_env.motion import HOIMotion
from zerohoi_env.skeleton import ANKLE_HEIGHT_M, L_ANKLE, L_WRIST, R_ANKLE, R_WRIST, forward_kinematics


class InterpolationError(ValueError):
    """Milestones that cannot be interpolated (unsorted frames, mismatched lengths)."""


def _check_frames(frames: np.ndarray, num_frames: int, count: int) -> np.ndarray:
    frames = np.asarray(frames, dtype=np.int64)
    if frames.ndim != 1 or len(frames) != count:
        raise InterpolationError(f"milestone_frames: expected {count} frame indices, got shape {frames.shape}")
    if len(frames) < 1 or np.any(np.diff(frames) <= 0) or frames[0] < 0 or frames[-1] >= num_frames:
        raise InterpolationError(f"milestone_frames must increase within 0..{num_frames - 1}, got {frames.tolist()}")
    return frames


def slerp_keys(frames: np.ndarray, keys: np.ndarray, num_frames: int) -> np.ndarray:
    """Piecewise slerp of (K, ..., 4) key rotations at ``frames`` to (T, ..., 4); held outside."""
    t = np.arange(num_frames)
    if len(frames) == 1:
        return np.broadcast_to(keys[0], (num_frames,) + keys.shape[1:]).copy()
    seg = np.clip(np.searchsorted(frames, t, side="right") - 1, 0, len(frames) - 2)
    u = np.clip((t - frames[seg]) / (frames[seg + 1] - frames[seg]), 0.0, 1.0)
    u = u.reshape((num_frames,) + (1,) * (keys.ndim - 2))
    out = rot.slerp(keys[seg], keys[seg + 1], u)  # shortest arc
    # Keys are reproduced exactly (slerp's output may flip the sign of the key it lands on).
    hit = np.flatnonzero(np.isin(t, frames))
    out[hit] = keys[np.searchsorted(frames, t[hit])]
    return out


def spline_keys(frames: np.ndarray, keys: np.ndarray, num_frames: int) -> np.ndarray:
    """Cubic-spline interpolation (natural ends) of (K, ...) keys to (T, ...); held outside."""
    if len(frames) == 1:
        return np.broadcast_to(keys[0], (num_frames,) + keys.shape[1:]).copy()
    t = np.clip(np.arange(num_frames), frames[0], frames[-1])
    if len(frames) == 2:
        u = ((t - frames[0]) / (frames[1] - frames[0])).reshape((-1,) + (1,) * (keys.ndim - 1))
        out = keys[0] + u * (keys[1] - keys[0])
    else:
        out = CubicSpline(frames, keys, axis=0, bc_type="natural")(t)
    out[frames] = keys  # exactly, not to the spline's rounding
    return out


def interpolate_human(
    frames: np.ndarray, root_keys: np.ndarray, rot_keys: np.ndarray, num_frames: int, prior: HOIMotion | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Dense (root_pos (T,3), local_rot (T,24,4)) through the milestone keys (see module doc)."""
    frames = _check_frames(frames, num_frames, len(root_keys))
    if prior is None:
        return spline_keys(frames, root_keys, num_frames), slerp_keys(frames, rot.normalize(rot_keys), num_frames)
    if prior.num_frames != num_frames:
        raise InterpolationError(f"prior has {prior.num_frames} frames, the reference needs {num_frames}")
    d_root = root_keys - prior.root_pos[frames]
    d_rot = rot.multiply(rot.normalize(rot_keys), rot.conjugate(prior.local_rot[frames]))
    root = prior.root_pos + spline_keys(frames, d_root, num_frames)
    local = rot.normalize(rot.multiply(slerp_keys(frames, d_rot, num_frames), prior.local_rot))
    local[frames] = rot.normalize(rot_keys)
    root[frames] = root_keys
    return root, local


def _hand_frames(joints: np.ndarray, global_rot: np.ndarray, hand: int) -> tuple[np.ndarray, np.ndarray]:
    wrist = (L_WRIST, R_WRIST)[hand]
    return joints[:, wrist], global_rot[:, wrist]


def interpolate_object(
    frames: np.ndarray, pos_keys: np.ndarray, rot_keys: np.ndarray, joints: np.ndarray, global_rot: np.ndarray, hands: tuple[int, ...]
) -> tuple[np.ndarray, np.ndarray]:
    """Dense object poses: attached to the holding ``hands`` (0 left, 1 right) between milestones,
    or interpolated directly when ``hands`` is empty."""
    num_frames = len(joints)
    frames = _check_frames(frames, num_frames, len(pos_keys))
    rot_keys = rot.normalize(rot_keys)
    if not hands:
        return spline_keys(frames, pos_keys, num_frames), slerp_keys(frames, rot_keys, num_frames)
    positions, rotations = [], []
    for hand in hands:
        hp, hq = _hand_frames(joints, global_rot, hand)
        inv = rot.conjugate(hq[frames])
        rel_pos = rot.rotate(inv, pos_keys - hp[frames])
        rel_rot = rot.multiply(inv, rot_keys)
        dense_rel_pos = spline_keys(frames, rel_pos, num_frames)
        dense_rel_rot = slerp_keys(frames, rel_rot, num_frames)
        positions.append(hp + rot.rotate(hq, dense_rel_pos))
        rotations.append(rot.multiply(hq, dense_rel_rot))
    pos = np.mean(positions, axis=0)
    q = rotations[0]
    if len(rotations) == 2:
        q1 = np.where(np.sum(q * rotations[1], axis=-1, keepdims=True) < 0, -rotations[1], rotations[1])
        q = rot.slerp(q, q1, 0.5)
    q = rot.normalize(q)
    pos[frames] = pos_keys
    q[frames] = rot_keys
    return pos, q


# ------------------------------------------------------------------------------- foot locking


@dataclass(frozen=True)
class FootLockConfig:
    height_m: float = ANKLE_HEIGHT_M + 0.03
    """An ankle below this height (metres above the floor) may be in stance."""
    speed_m_s: float = 1.0
    """... and moving slower than this horizontally."""
    min_frames: int = 3
    blend_frames: int = 4


def stance_phases(ankle: np.ndarray, fps: float, config: FootLockConfig) -> list[tuple[int, int]]:
    """(start, end) inclusive frame ranges where one ankle (T, 3) is planted."""
    vel = np.zeros(len(ankle))
    vel[1:] = np.linalg.norm(np.diff(ankle[:, :2], axis=0), axis=-1) * fps
    vel[0] = vel[1] if len(vel) > 1 else 0.0
    planted = (ankle[:, 2] < config.height_m) & (vel < config.speed_m_s)
    phases = []
    start = None
    for t, p in enumerate(np.append(planted, False)):
        if p and start is None:
            start = t
        elif not p and start is not None:
            if t - start >= config.min_frames:
                phases.append((start, t - 1))
            start = None
    return phases


def _fill_between(values: np.ndarray, known: np.ndarray) -> np.ndarray:
    """Fill the unknown frames of ``values`` (T, ...) by min-jerk blends between the known
    neighbours (held before the first and after the last known frame)."""
    idx = np.flatnonzero(known)
    out = values.copy()
    t = np.arange(len(values))
    prev = np.clip(np.searchsorted(idx, t, side="right") - 1, 0, len(idx) - 1)
    nxt = np.clip(prev + 1, 0, len(idx) - 1)
    a, b = idx[prev], idx[nxt]
    u = np.where(b > a, (t - a) / np.maximum(b - a, 1), 0.0)
    u = np.clip(u, 0.0, 1.0)
    u = u**3 * (10 - 15 * u + 6 * u**2)
    u = u.reshape((-1,) + (1,) * (values.ndim - 1))
    fill = values[a] + u * (values[b] - values[a])
    fill[t < idx[0]] = values[idx[0]]
    out[~known] = fill[~known]
    return out


def lock_feet(
    root_pos: np.ndarray, local_rot: np.ndarray, fps: float, config: FootLockConfig = FootLockConfig()
) -> tuple[np.ndarray, dict]:
    """Local rotations with each stance phase's ankle pinned (see module doc), and a summary.

    In a stance phase the ankle is pinned to the phase's mean horizontal position and to its
    orientation at the phase's middle; the correction (pin minus original) is blended between
    phases over the whole swing, when the foot is off the floor, so no sliding is traded for a
    jump at the phase boundary.
    """
    local = np.array(local_rot, dtype=np.float64, copy=True)
    joints, grot = forward_kinematics(root_pos, local)
    summary = {}
    for side, (ankle_idx, chain) in enumerate(((L_ANKLE, ik.LEFT_LEG), (R_ANKLE, ik.RIGHT_LEG))):
        ankle = joints[:, ankle_idx]
        phases = stance_phases(ankle, fps, config)
        summary["left" if side == 0 else "right"] = {"stance_phases": len(phases), "locked_frames": int(sum(e - s + 1 for s, e in phases))}
        if not phases:
            continue
        known = np.zeros(len(ankle), dtype=bool)
        offset = np.zeros((len(ankle), 2))
        rot_fix = rot.identity((len(ankle),))
        for start, end in phases:
            pin = ankle[start : end + 1, :2].mean(axis=0)
            q_pin = grot[(start + end) // 2, ankle_idx]
            offset[start : end + 1] = pin - ankle[start : end + 1, :2]
            rot_fix[start : end + 1] = rot.multiply(q_pin, rot.conjugate(grot[start : end + 1, ankle_idx]))
            known[start : end + 1] = True
        offset = _fill_between(offset, known)
        rot_fix = rot.positive_w(rot_fix)
        rot_fix = rot.normalize(_fill_between(rot_fix, known))
        target = ankle.copy()
        target[:, :2] += offset
        foot_rot = rot.normalize(rot.multiply(rot_fix, grot[:, ankle_idx]))
        local = ik.two_bone_ik(root_pos, local, chain, target, np.array([1.0, 0.0, 0.0]), end_rot=foot_rot)
        joints, grot = forward_kinematics(root_pos, local)
    return local, summary
