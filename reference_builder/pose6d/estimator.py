"""The object 6-DoF estimator: coarse hypotheses, iterative render-match-solve, refinement.

Per frame (all poses camera-frame inside, world at the API):
1. Crop the object mask's neighbourhood; place the template on the viewing ray of the mask
   centre at the observed depth (metric depth) or at the fitted hands' depth (the human depth
   prior, when depth is relative or missing).
2. Texture-free search: hard renders of the decimated template in every rotation of
   ``search_view_set``, each re-centred on the mask, turned about the viewing ray so that its
   silhouette's principal axis matches the mask's (both senses), re-scaled to the mask's area and
   slid to the observed depth; scored by silhouette IoU times depth agreement. With metric depth,
   similarity ICP of the mask's depth points (lifted at the image's own resolution, so that thin
   poles survive) from the best of these hypotheses adds shape-aware candidates; it is two-sided
   (the template's rendered visible surface is pulled onto the observed points too), which keeps
   the scale from drifting up on poles and heads. These paths serve templates whose texture
   differs from the image. Without metric depth, every hypothesis takes its size and distance
   along its viewing ray from the ray prior (template size, hands in contact) and its score is
   discounted by the hands' contact error; a local pattern search on the rotation and on the
   stretch of the template's axes (an object's proportions differ from its template's) from the
   best few hypotheses then plays ICP's part.
3. Feature path: from the best search hypotheses and the view-selector's best views, render at the
   current estimate, match descriptors (mutual nearest neighbours, optional homography filter),
   EPnP-RANSAC on the 2D-3D pairs lifted from the render's depth, refine on the inliers, resolve
   the size-distance ambiguity with depth, and repeat at the new estimate until it stops moving.
   A solution needs ``min_inliers`` inliers (the baseline's gross poses had 5 to 7).
4. Every hypothesis (and, in a sequence, the previous frame's fit) is scored by how well its hard
   render explains the object mask and depth (without metric depth: and the image's grey levels,
   :func:`log_grey_correlation`, where the template's texture is the object's); the best few are
   refined with the soft rasteriser and the best explanation, refined or not, is kept.
"""

from __future__ import annotations

import dataclasses
import time

import cv2
import numpy as np
import trimesh
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from reference_builder.pose6d import losses
from reference_builder.pose6d.config import ObjectFit, ObjectObservation, Pose6DConfig
from reference_builder.pose6d.features import make_backend, mutual_nearest_neighbours
from reference_builder.pose6d.geometry import (
    CamPose,
    CropObs,
    Score,
    crop_observation,
    decimate,
    from_world,
    object_crop,
    rotation_angle_deg,
    score_render,
    to_world,
)
from reference_builder.pose6d.icp import icp, lift_mask_points
from reference_builder.pose6d.ray_prior import RayPrior
from reference_builder.pose6d.refine import RefineContext, refine_pose
from reference_builder.pose6d.views import view_rotations
from reference_builder.raster import Camera, RenderMesh, appearance, rasterize, render
from zerohoi_env import body
from zerohoi_env import rotations as rot

_HAND_JOINTS = (20, 22, 21, 23)  # L_Wrist, L_Hand, R_Wrist, R_Hand


ICP_SAMPLES = 60000


def _surface_samples(mesh: trimesh.Trimesh, n: int) -> tuple[np.ndarray, np.ndarray]:
    """(n,3) points spread evenly over the template's surface (seeded) and their outward face
    normals: ICP's nearest-point pairs are biased by the sample spacing, which turns a long thin
    part (a 1.3 m mop pole) by degrees at the 1 cm spacing of the template's vertices."""
    area = np.asarray(mesh.area_faces, np.float64)
    rng = np.random.default_rng(0)
    face = rng.choice(len(area), size=n, p=area / area.sum())
    r1, r2 = np.sqrt(rng.random(n)), rng.random(n)
    tri = np.asarray(mesh.triangles, np.float64)[face]
    pts = (1 - r1)[:, None] * tri[:, 0] + (r1 * (1 - r2))[:, None] * tri[:, 1] + (r1 * r2)[:, None] * tri[:, 2]
    return pts, np.asarray(mesh.face_normals, np.float64)[face]


class _Template:
    """The template prepared once per call: full textured mesh and a decimated copy."""

    def __init__(self, mesh: trimesh.Trimesh, cfg: Pose6DConfig):
        self.vertices = np.asarray(mesh.vertices, np.float64)
        self.faces = np.asarray(mesh.faces, np.int64)
        # the feature path draws a UV texture from its mipmap (built here, once per fit): the full
        # resolution wherever a pixel covers at most one texel, area averages where it covers more
        self.appearance = appearance(mesh)
        self.low_v, self.low_f = decimate(mesh, cfg.refine_faces)
        self.radius_m = float(np.linalg.norm(self.vertices - self.vertices.mean(0), axis=1).max())
        self.half_thickness_m = 0.5 * float(np.ptp(self.vertices, axis=0).min())
        self.model_pts, self.model_normals = _surface_samples(mesh, ICP_SAMPLES)
        self.model_tree = cKDTree(self.model_pts)


def _validate(obs: ObjectObservation, i: int) -> None:
    if not isinstance(obs, ObjectObservation):
        raise TypeError(f"observations[{i}] must be an ObjectObservation, got {type(obs).__name__}")
    H, W = obs.camera.height, obs.camera.width
    rgb = np.asarray(obs.rgb)
    if rgb.shape != (H, W, 3):
        raise ValueError(f"observations[{i}].rgb must have shape ({H},{W},3) to match its camera, got {rgb.shape}")
    for name in ("human_mask", "object_mask"):
        if np.asarray(getattr(obs, name)).shape != (H, W):
            raise ValueError(f"observations[{i}].{name} must have shape ({H},{W}), got {np.asarray(getattr(obs, name)).shape}")
    if obs.depth is not None and np.asarray(obs.depth).shape != (H, W):
        raise ValueError(f"observations[{i}].depth must have shape ({H},{W}) or be None")
    if not 0.0 <= float(obs.object_mask_confidence) <= 1.0:
        raise ValueError(f"observations[{i}].object_mask_confidence must be in [0, 1]")


def _initial_translation(co: CropObs, depth_m: float) -> np.ndarray:
    ys, xs = np.nonzero(co.obj_hard)
    u, v = xs.mean(), ys.mean()
    cam = co.camera
    return np.array([(u - cam.cx) / cam.fx * depth_m, (v - cam.cy) / cam.fy * depth_m, depth_m])


def _render_low(tpl: _Template, pose: CamPose, cam: Camera) -> np.ndarray:
    pc = pose.transform(tpl.low_v)
    return _depth_from_cam_points(pc, tpl.low_f, cam)


def _depth_from_cam_points(pc: np.ndarray, faces: np.ndarray, cam: Camera) -> np.ndarray:
    z = pc[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        zs = np.where(z > 1e-3, z, np.nan)
        uv = np.stack([cam.fx * pc[:, 0] / zs + cam.cx, cam.fy * pc[:, 1] / zs + cam.cy], 1)
    frag = rasterize(uv, z, faces, cam.width, cam.height, np.ones(len(faces), bool))
    out = np.zeros(cam.width * cam.height)
    out[frag.pixel] = frag.depth
    return out.reshape(cam.height, cam.width)


def _align(tpl: _Template, pose: CamPose, co: CropObs, cfg: Pose6DConfig, metric: bool) -> CamPose:
    """Re-centre a hypothesis on the object mask; match its area (scale) and its depth."""
    d = _render_low(tpl, pose, co.camera)
    vis = (d > 0) & (d < co.human_depth)
    if np.count_nonzero(vis) < 4:
        return pose
    cam = co.camera
    ys, xs = np.nonzero(vis)
    oy, ox = np.nonzero(co.obj_hard)
    z = pose.t[2]
    t = pose.t.copy()
    t[0] += (ox.mean() - xs.mean()) / cam.fx * z
    t[1] += (oy.mean() - ys.mean()) / cam.fy * z
    s = pose.s
    if cfg.optimize_scale:
        s = float(np.clip(s * np.sqrt(len(ox) / len(xs)), *cfg.scale_bounds))
    if metric and co.depth is not None:
        both = vis & co.obj_hard & (co.depth > 0)
        if np.count_nonzero(both) >= 8:
            dz = float(np.median(co.depth[both]) - np.median(d[both]))
            t = t * (t[2] + dz) / t[2]  # slide along the viewing ray: the image position stays
    return dataclasses.replace(pose, t=t, s=s)


def _score(tpl: _Template, pose: CamPose, co: CropObs, metric: bool, ray: RayPrior | None = None):
    """The hard-render score, discounted by the share of the template that falls outside the crop
    (the crop holds the whole object mask with a margin, so a right pose projects inside it) and,
    without metric depth, by how far the contacting hands are from touching it."""
    sc = score_render(_render_low(tpl, pose, co.camera), co, metric)
    cam = co.camera
    pc = pose.transform(tpl.low_v)
    z = np.maximum(pc[:, 2], 1e-3)
    u, v = cam.fx * pc[:, 0] / z + cam.cx, cam.fy * pc[:, 1] / z + cam.cy
    inside = (pc[:, 2] > 1e-3) & (u >= 0) & (u < cam.width) & (v >= 0) & (v < cam.height)
    keep = float(np.mean(inside))
    touch = 1.0 if ray is None else ray.factor(pose)
    return Score(sc.iou * keep, sc.depth_err, sc.value * keep * keep * touch)


def log_grey_correlation(observed: np.ndarray, rendered: np.ndarray) -> float:
    """Pearson correlation of log grey levels (two (N,3) uint8 colour lists of the same pixels).

    Image colour = albedo x shading, so logs add: at the right pose a template whose texture
    matches correlates strongly, and one whose texture differs still shares the shading (the
    renderer's light at the camera); a wrong pose puts both on the wrong pixels. A correlation is
    blind to the unknown exposure and colour balance."""
    if len(observed) < 8:
        return 0.0
    a = np.log1p(np.asarray(observed, np.float64).mean(axis=1))
    b = np.log1p(np.asarray(rendered, np.float64).mean(axis=1))
    sa, sb = a.std(), b.std()
    if sa < 1e-9 or sb < 1e-9:
        return 0.0
    return float(np.mean((a - a.mean()) * (b - b.mean())) / (sa * sb))


def _photometric(tpl: _Template, pose: CamPose, co: CropObs) -> float:
    """:func:`log_grey_correlation` of the crop's object pixels and the textured, shaded render of
    the template at ``pose`` where it is visible in front of the fitted human."""
    cam = dataclasses.replace(co.camera, R_cw=np.eye(3), t_cw=np.zeros(3))
    out = render(
        [RenderMesh(pose.transform(tpl.vertices), tpl.faces, label=2, two_sided=False, **tpl.appearance)], cam, background=(0, 0, 0)
    )
    both = (out.label > 0) & (out.depth < co.human_depth) & co.obj_hard
    return log_grey_correlation(co.rgb[both], out.rgb[both])


def _principal_angle(mask: np.ndarray) -> tuple[float, float]:
    """The mask's principal axis angle (radians, from image x towards image y) and its elongation
    (1 - minor/major second moment; 0 for a disc, whose angle means nothing)."""
    ys, xs = np.nonzero(mask)
    if len(xs) < 5:
        return 0.0, 0.0
    x, y = xs - xs.mean(), ys - ys.mean()
    mxx, myy, mxy = float((x * x).mean()), float((y * y).mean()), float((x * y).mean())
    angle = 0.5 * np.arctan2(2.0 * mxy, mxx - myy)
    root = np.sqrt(((mxx - myy) / 2.0) ** 2 + mxy**2)
    major, minor = (mxx + myy) / 2.0 + root, (mxx + myy) / 2.0 - root
    return float(angle), float(1.0 - minor / max(major, 1e-12))


def _roll_about_ray(pose: CamPose, angle: float) -> CamPose:
    """Turn the object about the viewing ray through its centre (its image turns by ``angle``)."""
    axis = pose.t / np.linalg.norm(pose.t)
    return dataclasses.replace(pose, R=Rotation.from_rotvec(angle * axis).as_matrix() @ pose.R, t=pose.t.copy())


def _search(
    tpl: _Template, co: CropObs, t0: np.ndarray, cfg: Pose6DConfig, metric: bool, rotations: np.ndarray, ray: RayPrior | None = None
) -> list[tuple[float, CamPose]]:
    """Texture-free render-and-compare over a rotation set; best first.

    Each hypothesis is re-centred on the mask, then turned about the viewing ray so that its
    silhouette's principal axis matches the mask's (both senses tried): the rotation set only has
    to cover viewing directions densely, not the roll about them.
    """
    obs_angle, obs_elong = _principal_angle(co.obj_hard)
    out = []
    for R in rotations:
        pose = _align(tpl, CamPose(R, t0.copy(), 1.0), co, cfg, metric)
        rolls = [pose]
        if obs_elong > 0.2:
            d = _render_low(tpl, pose, co.camera)
            ren_angle, ren_elong = _principal_angle((d > 0) & (d < co.human_depth))
            if ren_elong > 0.2:
                turned = _roll_about_ray(pose, obs_angle - ren_angle)
                rolls = [turned, _roll_about_ray(turned, np.pi)]
        for p in rolls:
            p = _place(tpl, _align(tpl, p, co, cfg, metric), ray)
            out.append((_score(tpl, p, co, metric, ray).value, p))
    out.sort(key=lambda x: -x[0])
    return out


def _local_search(
    tpl: _Template, co: CropObs, start: CamPose, cfg: Pose6DConfig, metric: bool, ray: RayPrior | None
) -> tuple[float, CamPose]:
    """Pattern search on the rotation about a hypothesis: turns of ``local_steps_deg`` about the
    camera's three axes, each re-aligned to the mask and re-placed on its ray, moving to the best
    while it scores higher and halving the turn when none does. The search's rotation set is
    20 degrees from a random rotation (median); this closes the gap where the silhouette, the
    hands' contact and the crop decide. With ``local_stretch`` each round also tries stretching
    each of the template's axes by ``exp(+-step / 100)`` (8, 4, 2 %) within ``stretch_bounds``."""
    axes = np.concatenate([np.eye(3), -np.eye(3)])
    best = _place(tpl, _align(tpl, start, co, cfg, metric), ray)
    best_sc = _score(tpl, best, co, metric, ray).value
    for step in cfg.local_steps_deg:
        for _ in range(cfg.local_moves):
            trial = []
            moves = [
                dataclasses.replace(best, R=Rotation.from_rotvec(np.deg2rad(step) * a).as_matrix() @ best.R, t=best.t.copy()) for a in axes
            ]
            if cfg.local_stretch:
                moves += [m for m in (_stretched(best, a * step / 100.0, cfg.stretch_bounds) for a in axes) if m is not None]
            for m in moves:
                p = _place(tpl, _align(tpl, m, co, cfg, metric), ray)
                trial.append((_score(tpl, p, co, metric, ray).value, p))
            sc, p = max(trial, key=lambda c: c[0])
            if sc <= best_sc:
                break
            best_sc, best = sc, p
    return best_sc, best


def _stretched(pose: CamPose, log_change: np.ndarray, bounds: tuple[float, float]) -> CamPose | None:
    """The pose with its template's axes stretched by ``exp(log_change)`` and renormalised to a
    product of 1 (the uniform size ``s`` absorbs the rest); None where an axis leaves ``bounds``."""
    axes = (np.ones(3) if pose.axes is None else pose.axes) * np.exp(log_change)
    norm = float(np.cbrt(np.prod(axes)))
    axes = axes / norm
    if axes.min() < bounds[0] or axes.max() > bounds[1]:
        return None
    return dataclasses.replace(pose, t=pose.t.copy(), s=pose.s * norm, axes=axes)


def _distinct(cands: list[tuple[float, CamPose]], k: int, min_deg: float = 25.0) -> list[tuple[float, CamPose]]:
    keep: list[tuple[float, CamPose]] = []
    for sc, p in cands:
        if all(rotation_angle_deg(p.R, q.R) > min_deg or np.linalg.norm(p.t - q.t) > 0.05 for _, q in keep):
            keep.append((sc, p))
        if len(keep) >= k:
            break
    return keep


class _FeaturePath:
    """Iterative render-match-solve with a descriptor backend."""

    def __init__(self, tpl: _Template, co: CropObs, backend, cfg: Pose6DConfig, metric: bool, ray: RayPrior | None = None):
        self.tpl, self.co, self.backend, self.cfg, self.metric, self.ray = tpl, co, backend, cfg, metric, ray
        mask = co.obj_hard.astype(np.uint8)
        self.obs_feat = backend.extract(co.rgb, mask)
        self.inliers_seen = 0

    def _render(self, pose: CamPose):
        """The textured template at a camera-frame pose (so the camera's extrinsics are the identity)."""
        cam = dataclasses.replace(self.co.camera, R_cw=np.eye(3), t_cw=np.zeros(3))
        mesh = RenderMesh(pose.transform(self.tpl.vertices), self.tpl.faces, label=2, two_sided=False, **self.tpl.appearance)
        return render([mesh], cam, background=(0, 0, 0))

    def solve_once(self, pose: CamPose) -> tuple[CamPose | None, int]:
        cam = self.co.camera
        out = self._render(pose)
        feat = self.backend.extract(out.rgb, out.label > 0)
        pairs = mutual_nearest_neighbours(self.obs_feat.descriptors, feat.descriptors)
        if len(pairs) < self.cfg.min_inliers:
            return None, len(pairs)
        img_pts = self.obs_feat.keypoints[pairs[:, 0]]
        ren_pts = feat.keypoints[pairs[:, 1]]
        xi = np.clip(np.round(ren_pts[:, 0]).astype(int), 0, cam.width - 1)
        yi = np.clip(np.round(ren_pts[:, 1]).astype(int), 0, cam.height - 1)
        z = out.depth[yi, xi].astype(np.float64)
        good = z > 0
        if self.cfg.homography_filter and good.sum() >= 4:
            _, hmask = cv2.findHomography(ren_pts[good], img_pts[good], cv2.RANSAC, self.cfg.pnp_reproj_px)
            if hmask is not None:
                g = np.nonzero(good)[0]
                good[g[hmask.ravel() == 0]] = False
        if good.sum() < self.cfg.min_inliers:
            return None, int(good.sum())
        pc = np.stack([(ren_pts[good, 0] - cam.cx) / cam.fx * z[good], (ren_pts[good, 1] - cam.cy) / cam.fy * z[good], z[good]], 1)
        obj_pts_scaled = (pc - pose.t) @ pose.R  # the scaled template's frame: PnP keeps pose.s
        ok, rvec, tvec, inl = cv2.solvePnPRansac(
            obj_pts_scaled,
            img_pts[good],
            cam.K,
            None,
            flags=cv2.SOLVEPNP_EPNP,
            reprojectionError=self.cfg.pnp_reproj_px,
            iterationsCount=200,
            confidence=0.999,
        )
        n_inl = 0 if inl is None else len(inl)
        self.inliers_seen = max(self.inliers_seen, n_inl)
        if not ok or n_inl < self.cfg.min_inliers:
            return None, n_inl
        idx = inl.ravel()
        rvec, tvec = cv2.solvePnPRefineLM(obj_pts_scaled[idx], img_pts[good][idx], cam.K, None, rvec, tvec)
        R, _ = cv2.Rodrigues(rvec)
        t = tvec.ravel()
        if t[2] <= 0:
            return None, n_inl
        return CamPose(R, t, pose.s), n_inl

    def select_views(self, starts: list[CamPose], k: int) -> list[CamPose]:
        """The paper's view selector with SIFT: the views whose render shares most mutual matches."""
        counts = []
        for pose in starts:
            out = self._render(pose)
            feat = self.backend.extract(out.rgb, out.label > 0)
            counts.append(len(mutual_nearest_neighbours(self.obs_feat.descriptors, feat.descriptors)))
        order = np.argsort(counts)[::-1][:k]
        return [starts[i] for i in order]

    def run(self, start: CamPose) -> list[CamPose]:
        """Render-match-solve from ``start`` until the pose stops moving; every gated solution."""
        if len(self.obs_feat.keypoints) < self.cfg.min_inliers:
            return []
        pose, found = start, []
        for _ in range(self.cfg.pnp_iterations):
            new, _ = self.solve_once(pose)
            if new is None:
                break
            new = _place(self.tpl, _depth_rescale(self.tpl, new, self.co, self.cfg, self.metric), self.ray)
            found.append(new)
            if rotation_angle_deg(new.R, pose.R) < 1.0 and np.linalg.norm(new.t - pose.t) < 0.003:
                break
            pose = new
        return found


def _place(tpl: _Template, pose: CamPose, ray: RayPrior | None) -> CamPose:
    """Without metric depth, the hypothesis's size and distance from the ray prior (template size,
    contacting hands); with it, the pose as it is."""
    return pose if ray is None else ray.along_ray(pose)


def _depth_rescale(tpl: _Template, pose: CamPose, co: CropObs, cfg: Pose6DConfig, metric: bool) -> CamPose:
    """Resolve PnP's size-distance ambiguity with metric depth: (R, f t, f s) projects identically."""
    if not (metric and cfg.optimize_scale and co.depth is not None):
        return pose
    d = _render_low(tpl, pose, co.camera)
    both = (d > 0) & (d < co.human_depth) & co.obj_hard & (co.depth > 0)
    if np.count_nonzero(both) < 8:
        return pose
    f = float(np.median(co.depth[both]) / np.median(d[both]))
    f = float(np.clip(f * pose.s, *cfg.scale_bounds) / pose.s)
    return CamPose(pose.R, pose.t * f, pose.s * f)


def _observed_points(obs: ObjectObservation, cfg: Pose6DConfig) -> np.ndarray:
    """The object mask's pixels lifted by the metric depth, at the image's own resolution (a crop
    at the matching resolution erodes thin parts such as poles away), one pixel in from the
    mask's border."""
    mask = cv2.erode(np.asarray(obs.object_mask, np.uint8), np.ones((3, 3), np.uint8)) > 0
    cam = obs.camera
    return lift_mask_points(mask, np.asarray(obs.depth, np.float64), cam.fx, cam.fy, cam.cx, cam.cy, cfg.icp_points, cfg.seed)


def _icp_candidates(tpl: _Template, pts: np.ndarray, starts: list[CamPose], cfg: Pose6DConfig, co: CropObs | None = None) -> list[CamPose]:
    """Similarity ICP of the observed depth points from each start (the silhouette-aligned
    hypotheses of the search, whose translation already sits on the mask); two-sided where ``co``
    (a crop at about half the image's resolution, with the fitted human's depth) is given."""
    if len(pts) < 20:
        return []
    visible = None
    if co is not None:
        cam = co.camera
        vy, vx = np.mgrid[0 : cam.height, 0 : cam.width]

        def visible(pose: CamPose) -> np.ndarray:
            d = _render_low(tpl, pose, cam)
            m = (d > 0) & (d < co.human_depth)
            z = d[m]
            return np.stack([(vx[m] - cam.cx) / cam.fx * z, (vy[m] - cam.cy) / cam.fy * z, z], axis=1)

    out = []
    for st in starts:
        pose, _ = icp(
            pts,
            tpl.model_tree,
            tpl.model_pts,
            st,
            cfg.icp_iterations,
            scale_bounds=cfg.scale_bounds,
            with_scale=cfg.optimize_scale,
            visible=visible,
        )
        out.append(pose)
    return out


def _phosa_starts(t0: np.ndarray, n: int, seed: int) -> list[CamPose]:
    from scipy.spatial.transform import Rotation

    Rs = Rotation.random(n, random_state=seed).as_matrix()
    return [CamPose(R, t0.copy(), 1.0) for R in Rs]


def _human_depth_m(joints: np.ndarray, hand_contact: tuple[bool, bool], cam: Camera) -> float:
    """D_h of the human depth prior: the camera depth of the contacting hands (of both if none is)."""
    side_of = (0, 0, 1, 1)  # _HAND_JOINTS: left wrist, left hand, right wrist, right hand
    use = [j for j, side in zip(_HAND_JOINTS, side_of) if hand_contact[side]] or list(_HAND_JOINTS)
    return float(cam.to_camera(joints[use])[:, 2].mean())


def fit_frame(
    obs: ObjectObservation,
    tpl: _Template,
    joints: np.ndarray,
    global_rot: np.ndarray,
    hand_contact: tuple[bool, bool],
    cfg: Pose6DConfig,
    backend,
    previous: CamPose | None = None,
    body_mesh: trimesh.Trimesh | None = None,
) -> tuple[ObjectFit, CamPose | None]:
    t_start = time.perf_counter()
    cam = obs.camera
    mask = np.asarray(obs.object_mask, bool)
    flags: list[str] = []
    metric = bool(cfg.depth_is_metric and obs.depth is not None)
    human_depth_m = _human_depth_m(joints, hand_contact, cam)

    if mask.sum() < cfg.min_object_pixels:
        pose = previous
        if pose is None:
            hands_w = joints[list(_HAND_JOINTS)].mean(0)
            pose = CamPose(cam.R_cw.copy(), cam.R_cw @ hands_w + cam.t_cw, 1.0)
        p, q, s = to_world(pose, cam)
        return ObjectFit(p, q, s, 0.0, False, ("no_object_pixels",), "none", time.perf_counter() - t_start), None

    crop = object_crop(mask, cfg.crop_margin, cfg.search_px)
    # large crops hold thin parts (poles, necks) that vanish at the base search resolution
    crop = crop.resized(int(np.clip(crop.side / 4.0, cfg.search_px, 2 * cfg.search_px)))
    co_s = crop_observation(obs, crop, body_mesh, with_rgb=False)
    co_w = crop_observation(obs, crop.resized(cfg.work_px), body_mesh, with_rgb=False)
    d0 = human_depth_m
    if metric:
        dm = np.asarray(obs.depth)[mask]
        dm = dm[dm > 0]
        if dm.size:
            d0 = float(np.median(dm)) + 0.5 * tpl.radius_m
    t0 = _initial_translation(co_s, d0)
    palm_cam = None
    if any(hand_contact):
        palm_cam = cam.to_camera(body.palm_points(joints, global_rot)[0].reshape(-1, 3)).reshape(2, -1, 3)
    ray = None
    if not metric and cfg.ray_prior and cfg.optimize_scale:
        ray = RayPrior(
            tpl.model_tree,
            tpl.model_pts,
            tpl.model_normals,
            palm_cam,
            hand_contact,
            size_sigma=cfg.size_sigma,
            contact_sigma_m=cfg.contact_sigma_m,
            score_sigma_m=cfg.contact_score_sigma_m,
            scale_bounds=cfg.scale_bounds,
            gap_tolerance_m=cfg.contact_gap_tolerance_m,
            penetration_tolerance_m=cfg.contact_penetration_tolerance_m,
        )

    candidates: list[tuple[float, CamPose, str]] = []
    scores: dict = {}
    prev = None
    if previous is not None:
        prev = _place(tpl, _align(tpl, previous, co_s, cfg, metric), ray)
    # A milestone whose image the previous milestone's pose already explains is tracked: the
    # global hypotheses (search, feature path) are skipped and only the previous pose is refined.
    tracked = prev is not None and cfg.track_iou > 0 and _score(tpl, prev, co_s, metric, ray).iou >= cfg.track_iou
    scores["tracked"] = bool(tracked)
    if cfg.phosa_inits > 0:
        starts = [_align(tpl, p, co_s, cfg, metric) for p in _phosa_starts(t0, cfg.phosa_inits, cfg.seed)]
        candidates += [(0.0, p, "phosa") for p in starts]
    found: list[tuple[float, CamPose]] = []
    if tracked:
        candidates.append((0.0, prev, "previous"))
        if ray is not None and cfg.local_starts > 0:
            candidates.append((*_local_search(tpl, co_s, prev, cfg, metric, ray), "previous+local"))
    elif cfg.use_search and cfg.phosa_inits == 0:
        found = _search(tpl, co_s, t0, cfg, metric, view_rotations(cfg.search_view_set), ray)
        for sc, p in _distinct(found, max(cfg.refine_candidates, cfg.feature_starts)):
            candidates.append((sc, p, "search"))
        if ray is not None and cfg.local_starts > 0:
            # with metric depth ICP refines the search's hypotheses; without, this local search
            for _, p in _distinct(found, cfg.local_starts):
                candidates.append((*_local_search(tpl, co_s, p, cfg, metric, ray), "local"))
    co_m = None
    if cfg.use_features and cfg.phosa_inits == 0 and not tracked:
        co_m = crop_observation(obs, crop.resized(cfg.match_px), body_mesh, with_rgb=True)
        fp = _FeaturePath(tpl, co_m, backend, cfg, metric, ray)
        if len(fp.obs_feat.keypoints) < cfg.min_inliers:
            flags.append("no_features")
        else:
            starts = [p for _, p, _ in sorted(candidates, key=lambda c: -c[0])[: cfg.feature_starts]]
            views = [_place(tpl, _align(tpl, CamPose(R, t0.copy(), 1.0), co_s, cfg, metric), ray) for R in view_rotations(cfg.view_set)]
            starts += fp.select_views(views, cfg.feature_starts)
            any_ok = False
            for st in starts:
                for p in fp.run(st):
                    any_ok = True
                    candidates.append((0.0, p, "features"))
            scores["max_inliers"] = int(fp.inliers_seen)
            if not any_ok:
                flags.append("few_inliers")
    co_f = co_m if co_m is not None else crop_observation(obs, crop.resized(cfg.match_px), body_mesh, with_rgb=False)
    if cfg.use_icp and metric and cfg.phosa_inits == 0:
        starts = [p for _, p in found[: cfg.icp_starts]]
        starts += [p for _, p, src in candidates if src in ("features", "previous")]
        co_i = crop_observation(obs, crop.resized(int(np.clip(crop.side / 2.0, cfg.match_px, 2 * cfg.match_px))), body_mesh, with_rgb=False)
        candidates += [(0.0, p, "icp") for p in _icp_candidates(tpl, _observed_points(obs, cfg), starts, cfg, co_i)]
    if prev is not None and not tracked:
        candidates.append((0.0, prev, "previous"))
    if not candidates:
        candidates.append((0.0, CamPose(np.eye(3), t0, 1.0), "centre"))

    # the final choice is made at the matching resolution, among refined and unrefined hypotheses;
    # without metric depth the image's grey levels weigh in (``w_photometric``) where the
    # template's texture is the object's: some hypothesis then correlates above
    # ``photometric_min_r``. With another texture the correlation is noise that outvotes the
    # silhouette (on the perturbed split right and wrong hypotheses alike correlate -0.1 to 0.25;
    # where the feature path solves an exact case, 0.84 to 0.96), so it is left out.
    use_photometric = ray is not None and cfg.w_photometric > 0 and co_f.rgb is not None
    # by id of the pose, the pose kept with its value: a refined pose that is not kept would
    # otherwise be freed and its id reused by the next one, which would read its correlation
    photometric: dict[int, tuple[CamPose, float]] = {}

    def grey_r(p: CamPose) -> float:
        if id(p) not in photometric:
            photometric[id(p)] = (p, _photometric(tpl, p, co_f))
        return photometric[id(p)][1]

    if use_photometric:
        use_photometric = max(grey_r(p) for _, p, _ in candidates) > cfg.photometric_min_r

    def final_value(p: CamPose) -> float:
        v = _score(tpl, p, co_f, metric, ray).value
        if use_photometric:
            v *= float(np.exp(cfg.w_photometric * grey_r(p)))
        return v

    rescored = sorted(((final_value(p), p, src) for _, p, src in candidates), key=lambda c: -c[0])
    coarse_sc, coarse, coarse_src = rescored[0]
    best_sc, best, best_src = coarse_sc, coarse, coarse_src
    if cfg.refine and sum(cfg.stage_iters) > 0:
        sdf_cam = _camera_sdf(joints, global_rot, cam)
        ctx = RefineContext(
            co_w,
            tpl.low_v,
            tpl.low_f,
            tpl.radius_m,
            metric,
            human_depth_m,
            palm_cam,
            hand_contact,
            sdf_cam,
            float(obs.object_mask_confidence),
        )
        src_of = {id(c[1]): c[2] for c in rescored}
        pool = _distinct([(c[0], c[1]) for c in rescored], cfg.refine_candidates, min_deg=10.0)
        if cfg.phosa_inits > 0:
            best_sc = -np.inf
        for _, p in pool:
            # a stretched hypothesis is refined as the stretched template, and keeps its stretch
            pctx = ctx if p.axes is None else dataclasses.replace(ctx, verts=tpl.low_v * p.axes)
            res = refine_pose(pctx, p, cfg, silhouette_only=cfg.phosa_inits > 0)
            if not (np.all(np.isfinite(res.pose.R)) and np.all(np.isfinite(res.pose.t)) and np.isfinite(res.pose.s)):
                continue  # a diverged refinement (seen without depth): keep its start
            # without metric depth the refined silhouette keeps its image; size and distance
            # come from the ray prior again
            refined = dataclasses.replace(res.pose, axes=p.axes)
            refined = refined if cfg.phosa_inits > 0 else _place(tpl, refined, ray)
            # PHOSA keeps the lowest silhouette loss; the full method the best hard render
            rsc = -res.loss if cfg.phosa_inits > 0 else final_value(refined)
            if rsc > best_sc:
                best_sc, best, best_src = rsc, refined, src_of.get(id(p), "search") + "+refine"
                scores["refine_loss"] = res.loss
                scores["refine_iterations"] = res.iterations
    final = _score(tpl, best, co_f, metric, ray)
    if use_photometric:
        scores["photometric"] = grey_r(best)
    scores.update(iou=final.iou, depth_err=final.depth_err, source=best_src)
    if final.iou < cfg.iou_ok:
        flags.append("low_iou")
    p, q, s = to_world(best, cam)
    cp, cq, cs = to_world(coarse, cam)
    fit = ObjectFit(
        p,
        q,
        s,
        float(final.iou),
        final.iou >= cfg.iou_ok,
        tuple(flags),
        f"{backend.name if backend is not None else 'none'}:{best_src}",
        time.perf_counter() - t_start,
        scores,
        cp,
        cq,
        cs,
    )
    return fit, best


def _camera_sdf(joints: np.ndarray, global_rot: np.ndarray, cam: Camera) -> losses.BodySDF:
    """The body SDF expressed in the camera frame (a rigid change of frame keeps distances)."""
    j_cam = joints @ cam.R_cw.T + cam.t_cw
    q_cam = rot.multiply(rot.from_matrix(cam.R_cw)[None], global_rot)
    return losses.BodySDF(j_cam, q_cam)


def fit_object_poses(
    observations: list[ObjectObservation],
    template: trimesh.Trimesh,
    joints: np.ndarray,
    global_rot: np.ndarray,
    hand_contact: tuple[bool, bool] = (True, True),
    config: Pose6DConfig = Pose6DConfig(),
) -> list[ObjectFit]:
    """Fit the template's world pose (and scale) in every milestone observation.

    ``joints`` (K,24,3) and ``global_rot`` (K,24,4) are the fitted human per milestone. Frames that
    cannot be fitted (no object pixels, no features, poor final silhouette) come back flagged with
    ``ok=False``, never as an exception. Each frame starts from the coarse hypotheses and from the
    previous frame's fit; the better explanation of the image wins.
    """
    if not isinstance(template, trimesh.Trimesh) or len(template.faces) == 0:
        raise ValueError("template must be a non-empty trimesh.Trimesh")
    joints = np.asarray(joints, np.float64)
    global_rot = np.asarray(global_rot, np.float64)
    K = len(observations)
    if joints.shape != (K, 24, 3):
        raise ValueError(f"joints must have shape ({K},24,3) (one human per observation), got {joints.shape}")
    if global_rot.shape != (K, 24, 4):
        raise ValueError(f"global_rot must have shape ({K},24,4), got {global_rot.shape}")
    if len(hand_contact) != 2:
        raise ValueError("hand_contact must be a (left, right) pair of bools")
    for i, o in enumerate(observations):
        _validate(o, i)
    backend = make_backend(config.features, config.dinov2_checkpoint) if config.use_features else None
    tpl = _Template(template, config)
    fits: list[ObjectFit] = []
    previous = None
    prev_world = None
    for k, obs in enumerate(observations):
        body_mesh = body.body_mesh(joints[k], global_rot[k])
        if prev_world is not None:
            previous = from_world(*prev_world, obs.camera)
        fit, _ = fit_frame(obs, tpl, joints[k], global_rot[k], tuple(bool(h) for h in hand_contact), config, backend, previous, body_mesh)
        fits.append(fit)
        if fit.ok:
            prev_world = (fit.object_pos, fit.object_rot, fit.scale)
    return fits
