"""Typed configuration and the input/output records of the object 6-DoF fit."""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from reference_builder.raster import Camera

PRESETS = ("default", "paper")


@dataclass(frozen=True)
class Pose6DConfig:
    """Settings of :func:`reference_builder.pose6d.fit_object_poses`.

    Loss weights are the paper's (appendix "Object 6-DoF Pose Estimation"); ``w_metric_depth`` is
    ours, used only when the depth is metric (the offline renderer gives metric depth; the paper's
    monocular depth is relative), and then the human depth prior is left out. Without metric
    depth, ``ray_prior`` lets the template's size (``size_sigma``) and the hands in contact pick
    each hypothesis's size and distance along its viewing ray (``pose6d.ray_prior``), a local
    search on the rotation and the stretch of the template's axes (``local_stretch``) refines
    the best ``local_starts`` search hypotheses, and the final choice weighs the log-grey
    correlation of image and render (``w_photometric``) where the template's texture is the
    object's (``photometric_min_r``). The ``default``
    preset is sized for one CPU core (80 px refinement, 3 x (30, 30, 20) iterations with early
    stopping, the sf240 search with two-sided ICP from its best 80 hypotheses, PnP without the
    homography filter: the choices ``benchmarks/pose6d_accuracy.py --variants`` compares, and
    benchmarks/README.md records); ``paper()`` returns the paper's
    optimiser schedule (Adam, lr 1e-3, 3 x 200 iterations) at 128 px. In a sequence
    (:func:`fit_object_poses`), a frame that the previous frame's fit already explains (silhouette
    IoU ``track_iou`` once re-centred) is tracked: only that pose is refined (with ICP or the local
    search), the global search and the feature path are skipped.
    """

    preset: str = "default"
    features: str = "sift"  # "sift" | "dinov2"
    dinov2_checkpoint: str | None = None  # local Hugging Face Dinov2Model folder
    view_set: str = "cube24"  # view selector rotations for the feature path
    search_view_set: str = "sf240"  # rotations of the texture-free render-and-compare search
    use_features: bool = True
    use_search: bool = True
    use_icp: bool = True  # similarity ICP of the depth points (texture-free; metric depth only)
    icp_starts: int = 80  # the best silhouette-aligned search hypotheses that ICP starts from
    icp_iterations: int = 15
    icp_points: int = 600
    homography_filter: bool = False  # the paper's RANSAC homography filter before PnP
    search_px: int = 64
    match_px: int = 160
    work_px: int = 80
    crop_margin: float = 1.5  # crop side = margin x the larger side of the object mask's box
    feature_starts: int = 3  # starting views of the render-match-solve loop
    pnp_iterations: int = 4
    min_inliers: int = 10  # the baseline's gross PnP poses had 5 to 7 inliers, its successes >= 10
    pnp_reproj_px: float = 3.0  # RANSAC threshold at match_px
    refine: bool = True
    refine_candidates: int = 2
    stage_iters: tuple[int, int, int] = (30, 30, 20)  # silhouette; + depth; + contact, penetration
    lr: float = 0.01
    early_stop_rel: float = 2e-3  # stop a stage when the loss improves by less over 10 iterations
    optimize_scale: bool = True
    scale_bounds: tuple[float, float] = (0.7, 1.4)
    refine_faces: int = 1500  # faces of the decimated template used by search and refinement
    sigma_px2: float = 0.5
    gamma_m: float = 0.01
    w_sil: float = 100.0
    w_depth: float = 0.5
    w_metric_depth: float = 20.0
    w_human_depth: float = 0.1
    w_contact: float = 1.0
    w_penetration: float = 100.0
    contact_theta_m: float = 0.1
    depth_is_metric: bool = True
    min_object_pixels: int = 30
    iou_ok: float = 0.6  # a final silhouette IoU below this flags the frame
    ray_prior: bool = True  # without metric depth: size and distance from the template's size and the contacting hands
    size_sigma: float = 0.15  # of log(scale) about the template's metric size (ray prior)
    contact_sigma_m: float = 0.01  # of a contacting hand's gap or penetration (ray prior)
    contact_score_sigma_m: float = 0.03  # a hypothesis's score is discounted by exp(-err^2 / 2 sigma^2)
    contact_gap_tolerance_m: float = 0.02  # a hand "in contact" may be this far off the surface
    contact_penetration_tolerance_m: float = 0.005  # or this deep inside (palm grid, surface samples)
    local_starts: int = 4  # without metric depth: search hypotheses that a local rotation search starts from
    local_steps_deg: tuple[float, ...] = (8.0, 4.0, 2.0)  # its turns, coarse to fine
    local_moves: int = 8  # moves per turn size before it halves
    local_stretch: bool = True  # it also stretches the template's axes, by d % with each turn of d degrees (a category's proportions vary)
    stretch_bounds: tuple[float, float] = (0.8, 1.25)  # of each axis's stretch (product 1)
    w_photometric: float = 1.0  # without metric depth: the final score x exp(w x log-grey correlation with the render)
    photometric_min_r: float = 0.5  # ... where some hypothesis's correlation exceeds this (the template's texture is the object's)
    track_iou: float = 0.7  # in a sequence: a frame whose previous fit, re-centred, scores this silhouette IoU is tracked from it (0: every frame searched)
    phosa_inits: int = 0  # > 0: the PHOSA-like baseline, silhouette-only from random rotations
    torch_threads: int = 1
    seed: int = 0

    def __post_init__(self) -> None:
        if self.preset not in PRESETS:
            raise ValueError(f"preset must be one of {PRESETS}, got {self.preset!r}")
        for name in ("search_px", "match_px", "work_px", "refine_faces", "min_inliers"):
            if int(getattr(self, name)) <= 0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)}")
        if len(self.stage_iters) != 3 or min(self.stage_iters) < 0:
            raise ValueError(f"stage_iters must be three non-negative counts, got {self.stage_iters}")
        if not self.crop_margin >= 1.0:
            raise ValueError(f"crop_margin must be >= 1, got {self.crop_margin}")

    @classmethod
    def paper(cls, **overrides) -> Pose6DConfig:
        base = dict(preset="paper", stage_iters=(200, 200, 200), lr=1e-3, work_px=128, early_stop_rel=0.0)
        base.update(overrides)
        return cls(**base)

    @classmethod
    def named(cls, preset: str, **overrides) -> Pose6DConfig:
        if preset == "paper":
            return cls.paper(**overrides)
        if preset == "default":
            return cls(**overrides)
        raise ValueError(f"preset must be one of {PRESETS}, got {preset!r}")

    def replace(self, **changes) -> Pose6DConfig:
        return replace(self, **changes)


@dataclass
class ObjectObservation:
    """One milestone image: RGB, masks, optional depth, and its camera."""

    rgb: np.ndarray  # (H,W,3) uint8
    human_mask: np.ndarray  # (H,W) bool; the human's pixels (a human-object union is accepted: object pixels are taken out)
    object_mask: np.ndarray  # (H,W) bool
    depth: np.ndarray | None  # (H,W) float32 metres (0 = unknown) or relative depth; None = no depth
    camera: Camera
    object_mask_confidence: float = 1.0


@dataclass
class ObjectFit:
    """The fitted world pose of the template for one milestone: world = R(object_rot) (scale v) + object_pos."""

    object_pos: np.ndarray  # (3,) metres
    object_rot: np.ndarray  # (4,) wxyz
    scale: float
    silhouette_iou: float
    ok: bool
    flags: tuple[str, ...]
    method: str
    seconds: float
    scores: dict = field(default_factory=dict)  # diagnostics: inliers, depth error, loss, ...
    coarse_pos: np.ndarray | None = None  # the pose before refinement (for the benchmark)
    coarse_rot: np.ndarray | None = None
    coarse_scale: float | None = None
