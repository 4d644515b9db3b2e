"""The refinement losses of the paper's object 6-DoF fit (appendix "Object 6-DoF Pose Estimation").

Each is a small torch function; weights live in :class:`~reference_builder.pose6d.config.Pose6DConfig`.
- silhouette: ``|S - S_hat| + lambda_obj |S_o - S_o_hat|`` (means over pixels), S the human-object
  union mask, S_o the object mask, lambda_obj the object mask's confidence;
- relative depth: ``|E*(D) - E*(D_hat)|`` with the scale-shift invariant normalisation
  ``E*(D) = (D - median D) / mean|D - median D|``;
- human depth prior: ``|mean(D_o_hat) - D_h|``;
- hand contact: palm points within ``theta`` of the object pulled onto its surface;
- penetration: object points inside the human body pushed out (signed distance < 0).
The body's signed distance is the torch twin of :func:`zerohoi_env.body.body_signed_distance`
(capsules and boxes of the one project body), so that its gradient reaches the object pose.
"""

from __future__ import annotations

import numpy as np
import torch

from zerohoi_env import body


def normalize_relative_depth(d: torch.Tensor) -> torch.Tensor:
    """E*(D) = (D - median D) / mean|D - median D| over the given values (1-D)."""
    if d.numel() == 0:
        raise ValueError("normalize_relative_depth: no depth values")
    med = d.median()
    dev = (d - med).abs().mean()
    return (d - med) / dev.clamp_min(1e-9)


def relative_depth_loss(d_obs: torch.Tensor, d_pred: torch.Tensor) -> torch.Tensor:
    """mean |E*(D) - E*(D_hat)| over matching pixel values (1-D each)."""
    if d_obs.numel() < 2:
        return d_pred.sum() * 0.0
    return (normalize_relative_depth(d_obs) - normalize_relative_depth(d_pred)).abs().mean()


def silhouette_loss(
    union_obs: torch.Tensor, human_obs: torch.Tensor, obj_obs: torch.Tensor, obj_pred: torch.Tensor, lambda_obj: float
) -> torch.Tensor:
    """|S - S_hat| + lambda_obj |S_o - S_o_hat|; S_hat = 1 - (1 - S_h)(1 - S_o_hat) (visible object)."""
    union_pred = 1.0 - (1.0 - human_obs) * (1.0 - obj_pred)
    return (union_obs - union_pred).abs().mean() + lambda_obj * (obj_obs - obj_pred).abs().mean()


def human_depth_prior_loss(obj_depth_pred: torch.Tensor, human_depth_m: float) -> torch.Tensor:
    """|mean(D_o_hat) - D_h| in metres."""
    return (obj_depth_pred.mean() - human_depth_m).abs()


def nearest_distance(points: torch.Tensor, surface: torch.Tensor) -> torch.Tensor:
    """(N,) distance from each point (N,3) to the nearest surface sample (M,3)."""
    return torch.cdist(points, surface).min(dim=1).values


def contact_loss(palm: torch.Tensor, surface: torch.Tensor, hand_contact: tuple[bool, bool], theta_m: float = 0.1) -> torch.Tensor:
    """Mean distance to the object of the palm points already within ``theta_m`` of it.

    ``palm`` (2,P,3) world palm points (left, right), ``surface`` (M,3) world object surface samples;
    hands whose contact flag is False are ignored. No point within reach gives zero.
    """
    terms = []
    for side in (0, 1):
        if not hand_contact[side]:
            continue
        d = nearest_distance(palm[side], surface)
        near = d < theta_m
        if bool(near.any()):
            terms.append(d[near])
    if not terms:
        return surface.sum() * 0.0
    return torch.cat(terms).mean()


class BodySDF:
    """Differentiable signed distance (metres, < 0 inside) to the posed project body of one frame."""

    def __init__(self, joints: np.ndarray, global_rot: np.ndarray, dtype=torch.float64):
        a, b, radius, _ = body.posed_capsules(joints, global_rot)
        centers, rotations, half, _ = body.posed_boxes(joints, global_rot)
        self.a = torch.as_tensor(a[0], dtype=dtype)
        self.b = torch.as_tensor(b[0], dtype=dtype)
        self.r = torch.as_tensor(radius, dtype=dtype)
        self.c = torch.as_tensor(centers[0], dtype=dtype)
        self.R = torch.as_tensor(rotations[0], dtype=dtype)
        self.h = torch.as_tensor(half, dtype=dtype)

    def __call__(self, points: torch.Tensor) -> torch.Tensor:
        ab = self.b - self.a  # (C,3)
        ap = points[:, None] - self.a[None]  # (N,C,3)
        t = ((ap * ab).sum(-1) / (ab * ab).sum(-1).clamp_min(1e-12)).clamp(0.0, 1.0)
        closest = self.a[None] + t[..., None] * ab[None]
        d_cap = (points[:, None] - closest).norm(dim=-1) - self.r[None]
        local = torch.einsum("bji,nbj->nbi", self.R, points[:, None] - self.c[None]).abs() - self.h[None]
        d_box = local.clamp_min(0.0).norm(dim=-1) + local.max(dim=-1).values.clamp_max(0.0)
        return torch.minimum(d_cap.min(dim=1).values, d_box.min(dim=1).values)


def penetration_loss(points: torch.Tensor, sdf: BodySDF) -> torch.Tensor:
    """Mean over object points of max(-sd, 0): the depth (metres) of the points inside the body."""
    return (-sdf(points)).clamp_min(0.0).mean()
