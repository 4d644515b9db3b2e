"""Texture-free shape alignment: trimmed similarity ICP of the observed depth points to the template.

When the depth is metric, the object mask's pixels lifted by their depth are a partial point cloud
of the visible surface. Each observed point has a counterpart on the full template surface, so the
observed-to-template nearest neighbour is the right association; the closed-form similarity
(Umeyama 1991) of the trimmed pairs updates rotation, translation and (bounded) scale. Started from
many rotations it finds the template's pose whatever its texture, and a scale that absorbs a
category-level size difference.

The observed-to-template pairs alone do not penalise template surface that nothing observed
explains: a longer pole or a larger head still holds every observed point, so the scale drifts up,
and a pose turned about a thin part costs little. Given ``visible`` (the template's visible
surface at a pose, from a hard render that the fitted human occludes), every iteration also pairs
those points with their nearest observed point, as many pairs as the other direction has: a
symmetric, render-based ICP.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy.spatial import cKDTree

from reference_builder.pose6d.geometry import CamPose
from zerohoi_env import rotations as rot


def lift_mask_points(
    mask: np.ndarray, depth: np.ndarray, fx: float, fy: float, cx: float, cy: float, max_points: int, seed: int = 0
) -> np.ndarray:
    """(N,3) camera-frame points of the mask's pixels with a positive depth (at most max_points)."""
    ys, xs = np.nonzero(mask & (depth > 0))
    if len(xs) > max_points:
        keep = np.random.default_rng(seed).choice(len(xs), size=max_points, replace=False)
        ys, xs = ys[keep], xs[keep]
    z = depth[ys, xs].astype(np.float64)
    return np.stack([(xs - cx) / fx * z, (ys - cy) / fy * z, z], axis=1)


def icp(
    observed: np.ndarray,
    tree: cKDTree,
    model: np.ndarray,
    start: CamPose,
    iterations: int = 15,
    trim: float = 0.95,
    scale_bounds: tuple[float, float] = (0.7, 1.4),
    with_scale: bool = True,
    visible: Callable[[CamPose], np.ndarray] | None = None,
) -> tuple[CamPose, float]:
    """Align camera-frame ``observed`` points to the template ``model`` (its KD-tree) from ``start``.

    ``visible(pose)``: (M,3) camera-frame points of the template surface visible at ``pose``; with
    it the alignment is two-sided (see the module docstring). Returns the pose (template ->
    camera) and the RMS of the trimmed residuals in metres.
    """
    R, t, s = start.R.copy(), start.t.copy(), float(start.s)
    obs_tree = cKDTree(observed) if visible is not None else None
    pick = np.random.default_rng(0)
    rms = np.inf
    for _ in range(iterations):
        local = ((observed - t) @ R) / s  # observed points in the template frame
        dist, idx = tree.query(local)
        keep = dist <= np.quantile(dist, trim)
        if keep.sum() < 6:
            break
        src, dst, res = model[idx[keep]], observed[keep], dist[keep] * s
        if obs_tree is not None:
            vis = visible(CamPose(R, t, s))
            if len(vis) > len(observed):
                vis = vis[pick.choice(len(vis), size=len(observed), replace=False)]
            if len(vis) >= 6:
                d2, j = obs_tree.query(vis)
                k2 = d2 <= np.quantile(d2, trim)
                src = np.concatenate([src, ((vis[k2] - t) @ R) / s])
                dst = np.concatenate([dst, observed[j[k2]]])
                res = np.concatenate([res, d2[k2]])
        R_new, t_new, s_new = rot.kabsch(src, dst, scale=with_scale)
        s_new = float(np.clip(float(s_new), *scale_bounds)) if with_scale else s
        t_new = dst.mean(0) - s_new * R_new @ src.mean(0)
        step = np.linalg.norm(t_new - t) + np.linalg.norm(R_new - R) * 0.1
        R, t, s = R_new, t_new, s_new
        rms = float(np.sqrt(np.mean(res**2)))
        if step < 1e-4:
            break
    return CamPose(R, t, s), rms
