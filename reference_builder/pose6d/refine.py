"""Differentiable render-and-compare refinement of one pose hypothesis (the paper's third step).

Parameters: a rotation increment ``omega`` (axis-angle, camera frame) on the start rotation, a
translation increment in units of the template's radius, and a log-scale. Adam over three
stages: silhouettes; + depth; + hand contact and penetration. The rendered object is occluded by
the fitted human (its hard depth in the crop), softly: ``S_vis = S * sigmoid((D_h - D_o) / tau)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from reference_builder.pose6d import losses
from reference_builder.pose6d.geometry import CamPose, CropObs
from reference_builder.pose6d.softras import SoftRasterizer

_OCCLUSION_TAU_M = 0.01


def rodrigues(omega: torch.Tensor) -> torch.Tensor:
    """(3,) axis-angle to a (3,3) rotation matrix, smooth at zero."""
    theta2 = (omega * omega).sum()
    theta = torch.sqrt(theta2 + 1e-24)
    K = torch.zeros(3, 3, dtype=omega.dtype)
    K = K.index_put(
        (torch.tensor([0, 0, 1, 1, 2, 2]), torch.tensor([1, 2, 0, 2, 0, 1])),
        torch.stack([-omega[2], omega[1], omega[2], -omega[0], -omega[1], omega[0]]),
    )
    small = theta2 < 1e-12
    a = torch.where(small, 1.0 - theta2 / 6.0, torch.sin(theta) / theta)
    b = torch.where(small, 0.5 - theta2 / 24.0, (1.0 - torch.cos(theta)) / (theta2 + 1e-24))
    return torch.eye(3, dtype=omega.dtype) + a * K + b * (K @ K)


class _Adam:
    """Adam (Kingma and Ba 2015) on a few tensors; torch.optim's first use imports torch._dynamo,
    which costs seconds per process here."""

    def __init__(self, params: list[torch.Tensor], lr: float, betas=(0.9, 0.999), eps: float = 1e-8):
        self.params, self.lr, self.b1, self.b2, self.eps = params, lr, betas[0], betas[1], eps
        self.m = [torch.zeros_like(p) for p in params]
        self.v = [torch.zeros_like(p) for p in params]
        self.k = 0

    def zero_grad(self) -> None:
        for p in self.params:
            p.grad = None

    @torch.no_grad()
    def step(self) -> None:
        self.k += 1
        c1, c2 = 1.0 - self.b1**self.k, 1.0 - self.b2**self.k
        for p, m, v in zip(self.params, self.m, self.v):
            if p.grad is None:
                continue
            m.mul_(self.b1).add_(p.grad, alpha=1.0 - self.b1)
            v.mul_(self.b2).addcmul_(p.grad, p.grad, value=1.0 - self.b2)
            p.sub_(self.lr * (m / c1) / ((v / c2).sqrt() + self.eps))


@dataclass
class RefineContext:
    """Everything fixed during the refinement of one frame."""

    co: CropObs
    verts: np.ndarray  # (V,3) decimated template, template frame
    faces: np.ndarray  # (F,3)
    radius_m: float  # template radius: the translation unit
    metric_depth: bool
    human_depth_m: float  # D_h for the human depth prior
    palm_cam: np.ndarray | None  # (2,P,3) palm points in the camera frame
    hand_contact: tuple[bool, bool]
    sdf_cam: losses.BodySDF | None  # body signed distance, camera frame
    lambda_obj: float


@dataclass
class RefineResult:
    pose: CamPose
    loss: float
    iterations: int


def refine_pose(ctx: RefineContext, start: CamPose, cfg, silhouette_only: bool = False) -> RefineResult:
    # small tensors: one thread is several times faster than two contending on a loaded machine
    threads = torch.get_num_threads()
    torch.set_num_threads(max(1, int(cfg.torch_threads)))
    try:
        return _refine(ctx, start, cfg, silhouette_only)
    finally:
        torch.set_num_threads(threads)


def _refine(ctx: RefineContext, start: CamPose, cfg, silhouette_only: bool) -> RefineResult:
    dt = torch.float32
    co = ctx.co
    cam = co.camera
    N = cam.width
    raster = SoftRasterizer(N, N, sigma_px2=cfg.sigma_px2, gamma_m=cfg.gamma_m)
    V = torch.as_tensor(ctx.verts, dtype=dt)
    F = torch.as_tensor(ctx.faces, dtype=torch.int64)
    obj_obs = torch.as_tensor(co.obj, dtype=dt)
    human_obs = torch.as_tensor(co.human, dtype=dt)
    union_obs = 1.0 - (1.0 - obj_obs) * (1.0 - human_obs)
    hd = torch.as_tensor(np.minimum(co.human_depth, 1e3), dtype=dt)
    depth_obs = None if co.depth is None else torch.as_tensor(co.depth, dtype=dt)
    valid_depth = None if co.depth is None else torch.as_tensor(co.obj_hard & (co.depth > 0))
    palm = None if ctx.palm_cam is None else torch.as_tensor(ctx.palm_cam, dtype=dt)
    sub = np.random.default_rng(0).choice(len(ctx.verts), size=min(400, len(ctx.verts)), replace=False)
    V_sub = V[torch.as_tensor(sub)]

    R0 = torch.as_tensor(start.R, dtype=dt)
    t0 = torch.as_tensor(start.t, dtype=dt)
    omega = torch.zeros(3, dtype=dt, requires_grad=True)
    tau = torch.zeros(3, dtype=dt, requires_grad=True)
    log_s = torch.zeros(1, dtype=dt, requires_grad=cfg.optimize_scale)
    params = [omega, tau] + ([log_s] if cfg.optimize_scale else [])
    opt = _Adam(params, lr=cfg.lr)
    lo, hi = np.log(cfg.scale_bounds[0] / start.s), np.log(cfg.scale_bounds[1] / start.s)

    def pose_of():
        R = rodrigues(omega) @ R0
        s = start.s * torch.exp(log_s.clamp(lo, hi))
        t = t0 + tau * ctx.radius_m
        return R, t, s

    def loss_at(stage: int) -> torch.Tensor:
        R, t, s = pose_of()
        vc = (s * V) @ R.T + t
        out = raster(vc, F, cam.fx, cam.fy, cam.cx, cam.cy)
        vis = out.silhouette * torch.sigmoid((hd - out.depth) / _OCCLUSION_TAU_M)
        loss = cfg.w_sil * losses.silhouette_loss(union_obs, human_obs, obj_obs, vis, ctx.lambda_obj)
        if silhouette_only or stage == 0:
            return loss
        if depth_obs is not None:
            m = valid_depth & (out.silhouette.detach() > 0.5) & (out.depth.detach() < hd)
            if int(m.sum()) >= 8:
                loss = loss + cfg.w_depth * ctx.lambda_obj * losses.relative_depth_loss(depth_obs[m], out.depth[m])
                if ctx.metric_depth:
                    loss = loss + cfg.w_metric_depth * (depth_obs[m] - out.depth[m]).abs().mean()
        if not ctx.metric_depth:
            covered = out.silhouette > 0.5
            if bool(covered.any()):
                loss = loss + cfg.w_human_depth * losses.human_depth_prior_loss(out.depth[covered], ctx.human_depth_m)
        if stage == 2:
            surf = (s * V_sub) @ R.T + t
            if palm is not None and any(ctx.hand_contact):
                loss = loss + cfg.w_contact * losses.contact_loss(palm, surf, ctx.hand_contact, cfg.contact_theta_m)
            if ctx.sdf_cam is not None:
                loss = loss + cfg.w_penetration * losses.penetration_loss(surf, ctx.sdf_cam)
        return loss

    iters = 0
    last = float("inf")
    stages = (0,) if silhouette_only else (0, 1, 2)
    for stage in stages:
        n_iter = sum(cfg.stage_iters) if silhouette_only else cfg.stage_iters[stage]
        window_best = prev_best = float("inf")
        for i in range(n_iter):
            opt.zero_grad()
            loss = loss_at(stage)
            if not loss.requires_grad:  # the object left the crop: nothing to follow
                last = float(loss)
                break
            loss.backward()
            opt.step()
            iters += 1
            last = float(loss.detach())
            window_best = min(window_best, last)
            if cfg.early_stop_rel > 0 and i % 10 == 9:
                if i >= 19 and (prev_best - window_best) < cfg.early_stop_rel * max(prev_best, 1e-9):
                    break
                prev_best = window_best
    with torch.no_grad():
        R, t, s = pose_of()
    return RefineResult(CamPose(R.numpy().astype(np.float64), t.numpy().astype(np.float64), float(s)), last, iters)
