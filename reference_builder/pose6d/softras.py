"""A compact SoftRas-style differentiable rasteriser in torch: soft silhouettes and soft depth.

PyTorch3D has no wheel here, so this follows Liu et al., "Soft Rasterizer" (ICCV 2019) directly:
the probability that face f covers pixel p is ``D = sigmoid(delta * d^2 / sigma)`` with ``d`` the
screen-space distance from p to the triangle (pixels) and ``delta = +1`` inside, ``-1`` outside;
the silhouette is ``1 - prod_f (1 - D)``; depth aggregates the faces' depths at p with softmax
weights ``D * exp(-z / gamma)`` (nearer faces dominate as gamma goes to 0).

Camera conventions are those of :mod:`reference_builder.raster` (OpenCV frame, pixel centres at
integer coordinates). To stay sparse, only (face, pixel) pairs within a face's pixel bounding box
grown by the distance where ``D`` falls below 1 % are evaluated; that index set is chosen without
gradient, the values on it carry the gradient. Back faces are culled for closed, outward-wound
meshes (their silhouette is covered by the front faces).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

_EPS = 1e-6


@dataclass
class SoftRender:
    silhouette: torch.Tensor  # (H,W) in [0,1]
    depth: torch.Tensor  # (H,W) metres along z_cam, soft z-buffer; 0 where no face is near


def project(verts_cam: torch.Tensor, fx: float, fy: float, cx: float, cy: float) -> torch.Tensor:
    """Camera-frame points (V,3) to pixels (V,2)."""
    z = verts_cam[:, 2].clamp_min(1e-4)
    return torch.stack([fx * verts_cam[:, 0] / z + cx, fy * verts_cam[:, 1] / z + cy], dim=1)


def _pairs(uv: np.ndarray, faces: np.ndarray, width: int, height: int, margin_px: float, cull_back: bool) -> tuple[np.ndarray, np.ndarray]:
    """(face, pixel) index pairs to evaluate: each face's grown pixel bounding box."""
    tri = uv[faces]
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    area = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
    keep = np.abs(area) > 1e-9
    if cull_back:
        keep &= area < 0  # y down: an outward face seen from outside winds clockwise on screen
    fid = np.nonzero(keep)[0]
    tri = tri[fid]
    x0 = np.clip(np.ceil(tri[:, :, 0].min(1) - margin_px), 0, width).astype(np.int64)
    x1 = np.clip(np.floor(tri[:, :, 0].max(1) + margin_px), -1, width - 1).astype(np.int64)
    y0 = np.clip(np.ceil(tri[:, :, 1].min(1) - margin_px), 0, height).astype(np.int64)
    y1 = np.clip(np.floor(tri[:, :, 1].max(1) + margin_px), -1, height - 1).astype(np.int64)
    w = np.maximum(x1 - x0 + 1, 0)
    h = np.maximum(y1 - y0 + 1, 0)
    n = w * h
    face = np.repeat(fid, n)
    k = np.repeat(np.arange(len(fid)), n)
    local = np.arange(face.size) - np.repeat(np.cumsum(n) - n, n)
    px = x0[k] + local % w[k]
    py = y0[k] + local // w[k]
    return face, py * width + px


def _segment_dist2(p: torch.Tensor, a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    ab = b - a
    t = (((p - a) * ab).sum(1) / (ab * ab).sum(1).clamp_min(1e-12)).clamp(0.0, 1.0)
    q = a + t[:, None] * ab
    return ((p - q) ** 2).sum(1)


class SoftRasterizer:
    """Soft silhouette and depth of one mesh in a pinhole camera.

    ``sigma_px2`` is the blur of the silhouette edge (pixels squared), ``gamma_m`` the depth
    softness of the z-buffer (metres).
    """

    def __init__(self, width: int, height: int, sigma_px2: float = 0.5, gamma_m: float = 0.01, cull_back: bool = True):
        if width <= 0 or height <= 0:
            raise ValueError(f"width/height must be positive, got {width}x{height}")
        if sigma_px2 <= 0 or gamma_m <= 0:
            raise ValueError("sigma_px2 and gamma_m must be positive")
        self.width, self.height = int(width), int(height)
        self.sigma = float(sigma_px2)
        self.gamma = float(gamma_m)
        self.cull_back = cull_back
        # sigmoid(-d^2/sigma) < 0.01 beyond d^2 = 4.6 sigma
        self.margin_px = float(np.sqrt(4.6 * sigma_px2)) + 0.5

    def __call__(self, verts_cam: torch.Tensor, faces: torch.Tensor, fx: float, fy: float, cx: float, cy: float) -> SoftRender:
        H, W = self.height, self.width
        dtype = verts_cam.dtype
        uv = project(verts_cam, fx, fy, cx, cy)
        faces_np = faces.detach().cpu().numpy()
        face_np, pix_np = _pairs(uv.detach().cpu().numpy().astype(np.float64), faces_np, W, H, self.margin_px, self.cull_back)
        sil_log = torch.zeros(H * W, dtype=dtype)
        depth = torch.zeros(H * W, dtype=dtype)
        if face_np.size == 0:
            return SoftRender(torch.zeros(H, W, dtype=dtype), depth.reshape(H, W))
        face = torch.from_numpy(face_np)
        pix = torch.from_numpy(pix_np)
        p = torch.stack([(pix % W).to(dtype), torch.div(pix, W, rounding_mode="floor").to(dtype)], 1)
        f = faces[face]
        a, b, c = uv[f[:, 0]], uv[f[:, 1]], uv[f[:, 2]]

        area = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
        l0 = ((b[:, 0] - p[:, 0]) * (c[:, 1] - p[:, 1]) - (b[:, 1] - p[:, 1]) * (c[:, 0] - p[:, 0])) / area
        l1 = ((c[:, 0] - p[:, 0]) * (a[:, 1] - p[:, 1]) - (c[:, 1] - p[:, 1]) * (a[:, 0] - p[:, 0])) / area
        l2 = 1.0 - l0 - l1
        lam = torch.stack([l0, l1, l2], 1)
        inside = (lam >= 0).all(1)
        d2 = torch.minimum(torch.minimum(_segment_dist2(p, a, b), _segment_dist2(p, b, c)), _segment_dist2(p, c, a))
        sign = torch.where(inside, 1.0, -1.0).to(dtype)
        prob = torch.sigmoid(sign * d2 / self.sigma)

        sil_log = sil_log.index_add(0, pix, torch.log((1.0 - prob).clamp_min(_EPS)))
        silhouette = 1.0 - torch.exp(sil_log)

        zc = verts_cam[:, 2][f]  # (P,3)
        lam_c = lam.clamp(0.0, 1.0)
        lam_c = lam_c / lam_c.sum(1, keepdim=True).clamp_min(_EPS)
        z = 1.0 / (lam_c / zc).sum(1)
        logit = torch.log(prob.clamp_min(_EPS)) - z / self.gamma
        peak = torch.full((H * W,), -torch.inf, dtype=dtype).scatter_reduce(0, pix, logit.detach(), reduce="amax", include_self=True)
        e = torch.exp(logit - peak[pix])
        num = torch.zeros(H * W, dtype=dtype).index_add(0, pix, e * z)
        den = torch.zeros(H * W, dtype=dtype).index_add(0, pix, e)
        depth = num / den.clamp_min(1e-30)
        return SoftRender(silhouette.reshape(H, W), depth.reshape(H, W))
