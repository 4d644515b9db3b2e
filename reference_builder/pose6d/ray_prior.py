"""Size and distance without metric depth: the template's metric size and the contacting hands.

A pinhole image cannot tell an object from one ``f`` times larger ``f`` times farther away: the
poses ``(R, f t, f s)`` all project onto the same pixels. Metric depth picks ``f`` (the estimator's
``_depth_rescale``); without it, two cues pin it here, per hypothesis:

- the hands the labels say are in contact touch the surface: for each such hand the gap between
  its palm points (the fitted human, camera frame) and the surface is the smallest palm point's
  distance outside it, and its penetration the deepest palm point's distance inside it (signed by
  the nearest surface sample's outward normal);
- the template's metric size (or the category's size prior it was scaled to): ``log(f s)`` is
  penalised with a standard deviation ``size_sigma``.

``cost(f) = sum_hands (gap'^2 + penetration'^2) / contact_sigma^2 + (log(f s) / size_sigma)^2`` is
minimised over ``f`` on a log grid with ``f s`` inside the scale bounds, then on a finer grid
about the best, where ``gap'`` and ``penetration'`` are what exceeds a tolerance (a hand "in
contact" may sit a centimetre or two off the surface, the palm points are a coarse grid and the
surface samples a few millimetres apart). With no hand in contact it gives ``f s = 1``: the
template's own size decides the distance. The residual contact error of a hypothesis also enters its score
(:meth:`RayPrior.factor`), which ranks rotations by how well they let the hands touch.

On the coarse grid the tolerances are widened by half a grid step's slide of the surface (a point
``x`` of the camera frame moves by ``|x| d log f``): a contact band narrower than the grid's
spacing (a hand on a face whose normal points at the camera: 2.5 cm of band, 7 cm per step at
2.5 m) would fall between its points, and a wider band in the wrong place (the object far
behind the hand, larger) won on an exact box whose right pose the grid stepped over.

A palm point's signed distance comes from a few thousand of the surface samples first and from all
of them only where that puts it within ``EXACT_M`` of the surface: a nearest-sample query from far
away visits much of the tree (on the 1.35 m mop the exact queries of every factor took 0.1 s per
hypothesis, most of the frame's time), and far off the surface the cost is large whatever its exact
value.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy.spatial import cKDTree

from reference_builder.pose6d.geometry import CamPose

EXACT_M = 0.1  # a palm point farther than this from the surface costs (10 contact sigmas)^2 or more
COARSE_SAMPLES = 3000


class RayPrior:
    def __init__(
        self,
        tree: cKDTree,
        points: np.ndarray,
        normals: np.ndarray,
        palm_cam: np.ndarray | None,
        hand_contact: tuple[bool, bool],
        size_sigma: float = 0.15,
        contact_sigma_m: float = 0.01,
        score_sigma_m: float = 0.03,
        scale_bounds: tuple[float, float] = (0.7, 1.4),
        steps: int = 25,
        gap_tolerance_m: float = 0.0,
        penetration_tolerance_m: float = 0.0,
    ):
        """``tree`` over ``points`` (template frame, with unit outward ``normals``); ``palm_cam``
        (2,P,3) palm points of the left and right hand in the camera frame."""
        self.tree, self.points, self.normals = tree, np.asarray(points, np.float64), np.asarray(normals, np.float64)
        hands = [] if palm_cam is None else [np.asarray(palm_cam[i], np.float64) for i in (0, 1) if hand_contact[i]]
        self.hands = hands
        self.size_sigma, self.contact_sigma, self.score_sigma = float(size_sigma), float(contact_sigma_m), float(score_sigma_m)
        self.scale_bounds = (float(scale_bounds[0]), float(scale_bounds[1]))
        self.steps = int(steps)
        self.tolerance = np.array([gap_tolerance_m, penetration_tolerance_m], np.float64)
        stride = max(1, len(self.points) // COARSE_SAMPLES)
        self.coarse = np.arange(0, len(self.points), stride)
        self.coarse_tree = cKDTree(self.points[self.coarse])
        # how far a surface sample can be from the nearest coarse one (template units): the coarse
        # distance overestimates the exact one by at most this much
        probe = self.points[np.random.default_rng(0).choice(len(self.points), size=min(4000, len(self.points)), replace=False)]
        self.coarse_spacing = float(self.coarse_tree.query(probe)[0].max())
        self.radius = float(np.linalg.norm(self.points, axis=1).max())  # template units, about its origin

    def signed_distance(self, local: np.ndarray, exact_within: np.ndarray, axes: np.ndarray | None = None) -> np.ndarray:
        """(N,) signed distance (template units, > 0 outside) of template-frame points, exact where the
        point is within ``exact_within`` (N,) of the surface and from the coarse samples elsewhere.

        ``axes``: the template stretched by these factors (``local`` given in the unstretched frame):
        the offset to the nearest sample is stretched too (its side does not change: a stretched
        normal is ``n / axes``), and the nearest sample of the unstretched surface stands in for
        the stretched one's (the stretch is within 25 %)."""
        dist, idx = self.coarse_tree.query(local)
        idx = self.coarse[idx]
        near = dist < exact_within + self.coarse_spacing
        if np.any(near):
            dist[near], idx[near] = self.tree.query(local[near])
        offset = local - self.points[idx]
        side = np.einsum("ni,ni->n", offset, self.normals[idx])
        if axes is not None:
            dist = np.linalg.norm(offset * axes, axis=1)
        return np.where(side >= 0.0, dist, -dist)

    def contact_errors(self, pose: CamPose, factors: np.ndarray, slack_m: float = 0.0) -> np.ndarray:
        """(F, H, 2) gap and penetration (metres) of every contacting hand at ``(R, f t, f s)``,
        beyond the tolerances (each widened by ``slack_m``)."""
        factors = np.asarray(factors, np.float64)
        if not self.hands:
            return np.zeros((len(factors), 0, 2))
        pts = np.concatenate(self.hands)  # (HP,3)
        sizes = [len(h) for h in self.hands]
        f = factors[:, None, None]
        local = ((pts[None] - f * pose.t[None, None]) @ pose.R) / (f * pose.s)  # (F,HP,3) template frame
        if pose.axes is not None:
            local = local / pose.axes
        unit = np.broadcast_to(factors[:, None] * pose.s, local.shape[:2])  # metres per template unit
        sd = self.signed_distance(local.reshape(-1, 3), (EXACT_M / unit).ravel(), pose.axes).reshape(len(factors), -1) * unit
        out = np.zeros((len(factors), len(sizes), 2))
        start = 0
        for h, n in enumerate(sizes):
            block = sd[:, start : start + n]
            out[:, h, 0] = np.maximum(block.min(axis=1) - self.tolerance[0] - slack_m, 0.0)
            out[:, h, 1] = np.maximum(-block.min(axis=1) - self.tolerance[1] - slack_m, 0.0)
            start += n
        return out

    def cost(self, pose: CamPose, factors: np.ndarray, slack_m: float = 0.0) -> np.ndarray:
        err = self.contact_errors(pose, factors, slack_m)
        contact = (err**2).sum(axis=(1, 2)) / self.contact_sigma**2
        return contact + (np.log(np.asarray(factors) * pose.s) / self.size_sigma) ** 2

    def along_ray(self, pose: CamPose) -> CamPose:
        """The pose slid along its viewing ray to the factor of least cost."""
        lo, hi = np.log(self.scale_bounds[0] / pose.s), np.log(self.scale_bounds[1] / pose.s)
        grid = np.linspace(lo, hi, self.steps)
        step = (hi - lo) / max(self.steps - 1, 1)
        reach_m = float(np.exp(hi)) * (float(np.linalg.norm(pose.t)) + pose.s * self.radius)
        best = float(grid[int(np.argmin(self.cost(pose, np.exp(grid), 0.5 * step * reach_m)))])
        fine = np.linspace(max(lo, best - step), min(hi, best + step), 11)
        f = float(np.exp(fine[int(np.argmin(self.cost(pose, np.exp(fine))))]))
        return dataclasses.replace(pose, t=pose.t * f, s=pose.s * f)

    def factor(self, pose: CamPose) -> float:
        """exp(-|contact error|^2 / (2 score_sigma^2)) at the pose as it is (1 with no contact)."""
        err = self.contact_errors(pose, np.ones(1))
        return float(np.exp(-0.5 * float((err**2).sum()) / self.score_sigma**2))
