"""Pose uplift: fit the skeleton to each milestone's 2D keypoints by optimisation (torch).

The paper replaces the text-to-motion model's local motion by a pose estimator's per-image poses
and keeps the model's global trajectory (section 4.2). Here the root position of every milestone
stays the prior's; the root orientation and the 23 local joint rotations are fitted, as
axis-angle residuals on the prior's rotations, to minimise

    w_reproj * sum_j c_j |pi(FK(theta))_j - kp_j|^2 / f^2        (reprojection, normalised coords)
  + w_prior  * sum |residual|^2                                  (stay near the prior's pose)
  + w_limit  * sum relu(angle(local_j) - limit_j)^2              (joint-angle limits, never
                                                                   tighter than the prior's pose)
  + w_smooth * sum_k |residual_k - residual_{k-1}|^2              (temporal smoothness)

with Adam. ``c_j`` are the keypoint confidences (0 drops a joint). Import backend: keypoint JSON
of an external 2D estimator in the COCO-17 or OpenPose BODY_25 layout (mapped to our joints in
:data:`COCO17_TO_SMPL` / :data:`OPENPOSE25_TO_SMPL`), or our own ``smpl24`` layout.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from zerohoi_env import rotations as rot
from zerohoi_env.skeleton import NUM_BODIES
from zerohoi_env.skeleton_torch import axis_angle_to_matrix, forward_kinematics


class UpliftError(ValueError):
    """Keypoints that cannot be fitted or read."""


COCO17_TO_SMPL = {0: 15, 5: 16, 6: 17, 7: 18, 8: 19, 9: 20, 10: 21, 11: 1, 12: 2, 13: 4, 14: 5, 15: 7, 16: 8}
"""COCO-17 keypoint -> our joint. The nose stands in for the head joint (at reduced confidence)."""
OPENPOSE25_TO_SMPL = {0: 15, 1: 12, 2: 17, 3: 19, 4: 21, 5: 16, 6: 18, 7: 20, 8: 0, 9: 2, 10: 5, 11: 8, 12: 1, 13: 4, 14: 7, 19: 10, 22: 11}
"""OpenPose BODY_25 keypoint -> our joint (big toes stand in for the toe joints)."""
_APPROXIMATE = {15: 0.3, 10: 0.5, 11: 0.5}
"""Joints whose estimator keypoint is only near our joint (nose for head, big toe for toe)."""

JOINT_LIMITS_DEG = np.full(NUM_BODIES, 120.0)
JOINT_LIMITS_DEG[[4, 5]] = 150.0  # knees
JOINT_LIMITS_DEG[[18, 19]] = 180.0  # elbows: bend and forearm pronation together
JOINT_LIMITS_DEG[[16, 17]] = 170.0  # shoulders
JOINT_LIMITS_DEG[[3, 6, 9, 12]] = 45.0  # spine and neck segments
JOINT_LIMITS_DEG[[10, 11, 22, 23]] = 60.0
JOINT_LIMITS_DEG[0] = 180.0  # the root orientation is free


@dataclass(frozen=True)
class UpliftConfig:
    iterations: int = 300
    lr: float = 0.03
    w_reproj: float = 1.0
    w_prior: float = 2e-4
    w_limit: float = 1.0
    w_smooth: float = 1e-5
    seed: int = 0

    def as_dict(self) -> dict:
        return asdict(self)


def _layout_map(layout: str) -> dict[int, int]:
    if layout == "coco17":
        return COCO17_TO_SMPL
    if layout in ("openpose25", "body25"):
        return OPENPOSE25_TO_SMPL
    if layout == "smpl24":
        return {i: i for i in range(NUM_BODIES)}
    raise UpliftError(f"unknown keypoint layout {layout!r}; use coco17, openpose25 or smpl24")


def convert_keypoints(points: np.ndarray, layout: str) -> tuple[np.ndarray, np.ndarray]:
    """(N, 2 or 3) keypoints of ``layout`` -> our (24, 2) pixels and (24,) confidences."""
    points = np.asarray(points, dtype=np.float64)
    mapping = _layout_map(layout)
    need = max(mapping) + 1
    if points.ndim != 2 or points.shape[0] < need or points.shape[1] not in (2, 3):
        raise UpliftError(f"{layout} keypoints must have shape ({need}, 2 or 3), got {points.shape}")
    if not np.all(np.isfinite(points)):
        raise UpliftError(f"{layout} keypoints contain NaN or inf")
    kp = np.zeros((NUM_BODIES, 2))
    conf = np.zeros(NUM_BODIES)
    for src, dst in mapping.items():
        kp[dst] = points[src, :2]
        c = points[src, 2] if points.shape[1] == 3 else 1.0
        conf[dst] = float(np.clip(c, 0.0, 1.0)) * (_APPROXIMATE.get(dst, 1.0) if layout != "smpl24" else 1.0)
    return kp, conf


def load_keypoint_json(path: str | Path, expected: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Read ``{"layout": ..., "frames": [{"keypoints": [[x, y(, c)], ...]}, ...]}`` or a list of
    OpenPose per-image outputs (``{"people": [{"pose_keypoints_2d": [...]}]}``).

    Returns (F, 24, 2) pixels and (F, 24) confidences.
    """
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise UpliftError(f"--keypoints {path}: no such file") from None
    except json.JSONDecodeError as exc:
        raise UpliftError(f"--keypoints {path}: invalid JSON ({exc})") from None
    frames = []
    if isinstance(data, dict) and "frames" in data:
        layout = data.get("layout", "coco17")
        for i, f in enumerate(data["frames"]):
            try:
                frames.append(convert_keypoints(np.asarray(f["keypoints"], dtype=np.float64), layout))
            except (KeyError, TypeError, ValueError) as exc:
                raise UpliftError(f"--keypoints {path}: frame {i}: {exc}") from None
    elif isinstance(data, list) and all(isinstance(d, dict) and "people" in d for d in data):
        for i, d in enumerate(data):
            if not d["people"]:
                raise UpliftError(f"--keypoints {path}: image {i} has no detected person")
            flat = np.asarray(d["people"][0]["pose_keypoints_2d"], dtype=np.float64).reshape(-1, 3)
            frames.append(convert_keypoints(flat, "openpose25"))
    else:
        raise UpliftError(f"--keypoints {path}: expected {{'layout':..., 'frames': [...]}} or a list of OpenPose outputs")
    if expected is not None and len(frames) != expected:
        raise UpliftError(f"--keypoints {path}: {len(frames)} frames of keypoints for {expected} milestone images")
    return np.stack([f[0] for f in frames]), np.stack([f[1] for f in frames])


def _torch():
    import torch

    return torch


def _project(joints, R, t, intr):
    pc = joints @ R.transpose(-1, -2) + t[:, None]
    z = pc[..., 2:3].clamp_min(1e-3)
    uv = pc[..., :2] / z
    return uv * intr[:, None, :2] + intr[:, None, 2:]


@dataclass
class UpliftResult:
    local_rot: np.ndarray
    """(K, 24, 4) fitted local rotations (index 0: root orientation)."""
    reprojection_px: np.ndarray
    """(K,) confidence-weighted RMS reprojection error after the fit, pixels."""
    initial_reprojection_px: np.ndarray
    iterations: int


def uplift(
    keypoints: np.ndarray,
    confidence: np.ndarray,
    cameras: list,
    root_pos: np.ndarray,
    init_local_rot: np.ndarray,
    config: UpliftConfig = UpliftConfig(),
) -> UpliftResult:
    """Fit local rotations to (K, 24, 2) keypoints seen by ``cameras`` (K), roots fixed."""
    torch = _torch()
    keypoints = np.asarray(keypoints, dtype=np.float64)
    confidence = np.asarray(confidence, dtype=np.float64)
    k = len(cameras)
    if keypoints.shape != (k, NUM_BODIES, 2) or confidence.shape != (k, NUM_BODIES):
        raise UpliftError(f"keypoints must be ({k}, 24, 2) with confidences ({k}, 24), got {keypoints.shape} and {confidence.shape}")
    if np.asarray(root_pos).shape != (k, 3) or np.asarray(init_local_rot).shape != (k, NUM_BODIES, 4):
        raise UpliftError("root_pos must be (K, 3) and init_local_rot (K, 24, 4) for the K milestones")
    if not (np.all(np.isfinite(keypoints)) and np.all(np.isfinite(confidence))):
        raise UpliftError("keypoints or confidences contain NaN or inf")
    threads = torch.get_num_threads()
    # One thread: torch's parallel reductions are not bit-reproducible across thread counts, and
    # the same prompt and seed must give a byte-identical bundle.
    torch.set_num_threads(1)
    try:
        return _fit(torch, keypoints, confidence, cameras, root_pos, init_local_rot, config)
    finally:
        torch.set_num_threads(threads)


def _fit(torch, keypoints, confidence, cameras, root_pos, init_local_rot, config) -> UpliftResult:
    k = len(cameras)
    torch.manual_seed(config.seed)
    dt = torch.float64
    R = torch.as_tensor(np.stack([c.R_cw for c in cameras]), dtype=dt)
    t = torch.as_tensor(np.stack([c.t_cw for c in cameras]), dtype=dt)
    intr = torch.as_tensor([[c.fx, c.fy, c.cx, c.cy] for c in cameras], dtype=dt)
    focal = intr[:, :1]
    kp = torch.as_tensor(keypoints, dtype=dt)
    conf = torch.as_tensor(confidence, dtype=dt)
    root = torch.as_tensor(root_pos, dtype=dt)
    base = torch.as_tensor(rot.to_matrix(rot.normalize(init_local_rot)), dtype=dt)
    # A prior pose beyond a limit is trusted as given: the limit of that joint in that milestone is
    # raised to the prior's own angle, so limits bound the fit's departures, not the prior.
    init_angle = rot.angle_between(rot.normalize(init_local_rot), rot.identity((k, NUM_BODIES)))
    limits = torch.as_tensor(np.maximum(np.radians(JOINT_LIMITS_DEG)[None], init_angle + 1e-3), dtype=dt)
    residual = torch.zeros((k, NUM_BODIES, 3), dtype=dt, requires_grad=True)
    opt = torch.optim.Adam([residual], lr=config.lr)

    def losses():
        local = base @ axis_angle_to_matrix(residual)
        joints = forward_kinematics(root, local)
        uv = _project(joints, R, t, intr)
        err2 = (((uv - kp) / focal[:, None]) ** 2).sum(-1)
        reproj = (conf * err2).sum()
        cos = ((local.diagonal(dim1=-2, dim2=-1).sum(-1) - 1) / 2).clamp(-1 + 1e-7, 1 - 1e-7)
        limit = torch.relu(torch.arccos(cos) - limits).pow(2).sum()
        smooth = (residual[1:] - residual[:-1]).pow(2).sum() if k > 1 else residual.sum() * 0
        total = config.w_reproj * reproj + config.w_prior * residual.pow(2).sum() + config.w_limit * limit + config.w_smooth * smooth
        return total, uv

    def rms(uv):
        e2 = ((uv - kp) ** 2).sum(-1)
        return torch.sqrt((conf * e2).sum(-1) / conf.sum(-1).clamp_min(1e-9)).detach().numpy()

    with torch.no_grad():
        initial = rms(losses()[1])
    for _ in range(config.iterations):
        opt.zero_grad()
        total, _ = losses()
        total.backward()
        opt.step()
    with torch.no_grad():
        final_local = (base @ axis_angle_to_matrix(residual)).numpy()
        final = rms(losses()[1])
    q = rot.normalize(rot.from_matrix(final_local))
    q = np.where(np.sum(q * init_local_rot, axis=-1, keepdims=True) < 0, -q, q)
    return UpliftResult(local_rot=q, reprojection_px=final, initial_reprojection_px=initial, iterations=config.iterations)
