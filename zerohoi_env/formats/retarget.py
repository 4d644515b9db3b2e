"""The one joints-to-rotations solver: joints-only motions (CHOIS, HOI-Diff, HumanML3D, any joint
file) retargeted to skeleton rotations.

A joints-only motion can be scored but not tracked: the simulator needs root positions and local
rotations. :func:`retarget` recovers them in three steps, all batched over frames:

1. **Swing** from bone directions: each body with one child takes the smallest rotation that
   turns its rest bone (parent-rotated) onto the observed bone; bodies with several children
   (pelvis: hips and torso; chest: neck and both clavicles) take the Kabsch rotation of all of
   them, which fixes their twist too.
2. **Twist** from the neighbouring bone: a limb bone is turned about its own axis so that the next
   bone bends the way its joint flexes: the thigh so that the knee bends the shin about the knee's
   lateral axis, the upper arm so that the elbow swings the forearm forwards from the T-pose, the
   shin so that the foot points forwards. The other bodies keep their parent's twist (swing
   only). The twist fades in between 10 and 20 degrees of bend, so a nearly straight limb keeps
   its parent's twist instead of flipping with noise.
3. **IK**: a few L-BFGS iterations (torch) on all rotations and the root, minimising the joint
   position error with a small pull towards the analytic solution. This absorbs bone-length
   differences between the source skeleton and ours.

On joints produced by our own skeleton the analytic steps are exact (bone lengths agree) and the
IK is skipped.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from zerohoi_env import rotations as rot
from zerohoi_env.motion import HOIMotion
from zerohoi_env.skeleton import BODY_NAMES, CHILDREN, NUM_BODIES, PARENTS, REST_OFFSETS, forward_kinematics, local_from_global
from zerohoi_env.skeleton_torch import axis_angle_to_matrix
from zerohoi_env.skeleton_torch import forward_kinematics as torch_fk

FLEX_AXES: dict[str, tuple[float, float, float]] = {
    "L_Hip": (0.0, 1.0, 0.0),
    "R_Hip": (0.0, 1.0, 0.0),
    "L_Shoulder": (0.0, 0.0, -1.0),
    "R_Shoulder": (0.0, 0.0, 1.0),
}
"""Flexion axis (child body frame, rest pose) of the straight-at-rest joints below these bodies:
the knee flexes the shin backwards about +y, the elbows swing the forearms forwards from the
T-pose. The bend direction of the next bone is then ``axis x rest bone``."""
TWIST_FROM_NEXT = ("L_Knee", "R_Knee")
"""Bodies twisted so that the next bone (the foot) points as it does at rest."""

TWIST_FADE_DEG = (10.0, 20.0)
"""Bend angles between which the twist from the neighbouring bone fades in."""


@dataclass(frozen=True)
class RetargetConfig:
    ik_iterations: int = 10
    """L-BFGS iterations of the IK refinement (0: analytic solution only)."""
    ik_prior_weight: float = 1e-3
    """Weight of the pull towards the analytic rotations (per squared axis-angle radian)."""
    ik_tolerance_m: float = 1e-4
    """The IK runs only when the analytic solution misses some joint by more than this."""


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)


def _perp(v: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """Component of ``v`` orthogonal to the unit ``axis`` (..., 3)."""
    return v - np.sum(v * axis, axis=-1, keepdims=True) * axis


def _twist_angle(q: np.ndarray, axis: np.ndarray, rest_dir: np.ndarray, observed: np.ndarray) -> np.ndarray:
    """Signed angle (T,) about ``axis`` turning ``rotate(q, rest_dir)``'s perpendicular part onto
    ``observed``'s, faded in with the observed bend; 0 where the bend is too small."""
    pred = _perp(rot.rotate(q, rest_dir), axis)
    obs = _perp(observed, axis)
    sin_bend = np.linalg.norm(obs, axis=-1) / np.maximum(np.linalg.norm(observed, axis=-1), 1e-12)
    lo, hi = np.sin(np.radians(TWIST_FADE_DEG))
    weight = np.clip((sin_bend - lo) / (hi - lo), 0.0, 1.0)
    angle = np.arctan2(np.sum(np.cross(pred, obs) * axis, axis=-1), np.sum(pred * obs, axis=-1))
    valid = np.linalg.norm(pred, axis=-1) > 1e-9
    return np.where(valid, weight * angle, 0.0)


def flexed_bone(axis, rest_bone: np.ndarray, rest_next: np.ndarray, bone: np.ndarray, observed_next: np.ndarray) -> np.ndarray:
    """(T, 3) direction of the next bone (parent frame) after a pure flexion about ``axis`` by the
    angle that reproduces the observed angle between ``bone`` and ``observed_next`` (T, 3)."""
    grid = np.radians(np.arange(0.0, 170.0, 1.0))
    flexed = rot.rotate(rot.from_axis_angle(np.outer(grid, axis)), rest_next)
    cos_grid = _unit(flexed) @ _unit(rest_bone)
    cos_obs = np.sum(_unit(bone) * _unit(observed_next), axis=-1)
    # cos_grid decreases with the flexion angle: interpolate on the reversed (increasing) grid.
    angle = np.interp(cos_obs, cos_grid[::-1], grid[::-1])
    return rot.rotate(rot.from_axis_angle(angle[:, None] * np.asarray(axis)), rest_next)


def analytic_rotations(joints: np.ndarray) -> np.ndarray:
    """Global body rotations (T, 24, 4) from joint positions (T, 24, 3): swing + twist."""
    num_frames = joints.shape[0]
    global_rot = rot.identity((num_frames, NUM_BODIES))
    for b in range(NUM_BODIES):
        children = CHILDREN[b]
        parent_rot = global_rot[:, PARENTS[b]] if b > 0 else rot.identity((num_frames,))
        if len(children) == 0:
            global_rot[:, b] = parent_rot
            continue
        if len(children) > 1:
            observed = joints[:, list(children)] - joints[:, b : b + 1]
            global_rot[:, b] = rot.from_matrix(rot.kabsch(REST_OFFSETS[list(children)], observed, translate=False)[0])
            continue
        c = children[0]
        bone = joints[:, c] - joints[:, b]
        axis = _unit(bone)
        q = rot.multiply(rot.between_vectors(rot.rotate(parent_rot, REST_OFFSETS[c]), bone), parent_rot)
        if len(CHILDREN[c]) == 1:
            g = CHILDREN[c][0]
            name = BODY_NAMES[b]
            rest_next = None
            if name in FLEX_AXES:
                rest_next = flexed_bone(FLEX_AXES[name], REST_OFFSETS[c], REST_OFFSETS[g], bone, joints[:, g] - joints[:, c])
            elif name in TWIST_FROM_NEXT:
                rest_next = REST_OFFSETS[g]
            if rest_next is not None:
                angle = _twist_angle(q, axis, rest_next, joints[:, g] - joints[:, c])
                q = rot.multiply(rot.from_axis_angle(axis * angle[:, None]), q)
        global_rot[:, b] = q
    return global_rot


def _ik_refine(joints: np.ndarray, root_pos: np.ndarray, local_rot: np.ndarray, config: RetargetConfig) -> tuple[np.ndarray, np.ndarray]:
    import torch

    target = torch.as_tensor(joints)
    base = torch.as_tensor(rot.to_matrix(local_rot))
    delta = torch.zeros(local_rot.shape[:2] + (3,), dtype=torch.float64, requires_grad=True)
    root = torch.as_tensor(root_pos.copy()).requires_grad_(True)
    opt = torch.optim.LBFGS([delta, root], lr=1.0, max_iter=config.ik_iterations, line_search_fn="strong_wolfe")

    def closure():
        opt.zero_grad()
        pos = torch_fk(root, axis_angle_to_matrix(delta) @ base)
        loss = ((pos - target) ** 2).sum() + config.ik_prior_weight * (delta**2).sum()
        loss.backward()
        return loss

    opt.step(closure)
    with torch.no_grad():
        local = rot.from_matrix((axis_angle_to_matrix(delta) @ base).numpy())
    return root.detach().numpy().copy(), rot.positive_w(rot.normalize(local))


def retarget(joints: np.ndarray, config: RetargetConfig = RetargetConfig()) -> tuple[np.ndarray, np.ndarray]:
    """Root positions (T, 3) and local rotations (T, 24, 4) whose forward kinematics reproduce
    ``joints`` (T, 24, 3) as closely as our skeleton's bone lengths allow."""
    joints = np.asarray(joints, dtype=np.float64)
    if joints.ndim != 3 or joints.shape[1:] != (NUM_BODIES, 3):
        raise ValueError(f"joints: expected shape (T, {NUM_BODIES}, 3), got {joints.shape}")
    if not np.isfinite(joints).all():
        raise ValueError("joints: contains NaN or inf")
    root_pos = joints[:, 0].copy()
    local_rot = rot.positive_w(local_from_global(analytic_rotations(joints)))
    if config.ik_iterations > 0:
        fitted, _ = forward_kinematics(root_pos, local_rot)
        if np.abs(fitted - joints).max() > config.ik_tolerance_m:
            root_pos, local_rot = _ik_refine(joints, root_pos, local_rot, config)
    return root_pos, local_rot


def retarget_motion(motion: HOIMotion, config: RetargetConfig = RetargetConfig()) -> HOIMotion:
    """The motion with skeleton rotations added; its given joints are kept (they are what the
    metrics score) and ``meta["retarget_mpjpe_m"]`` records the fit's mean joint error."""
    root_pos, local_rot = retarget(motion.joints, config)
    fitted, _ = forward_kinematics(root_pos, local_rot)
    meta = dict(motion.meta)
    meta["retarget_mpjpe_m"] = float(np.linalg.norm(fitted - motion.joints, axis=-1).mean())
    return motion.replace(root_pos=root_pos, local_rot=local_rot, joints=motion.joints, meta=meta)
