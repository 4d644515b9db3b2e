"""Crops, poses and hard-render scoring shared by the coarse and refinement stages.

Poses inside the fit are camera-frame: a template vertex v (metres, template frame) lands at
``x_cam = R (s v) + t``; :func:`to_world` turns that into the world pose of the API.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import trimesh

from reference_builder.raster import Camera, rasterize
from zerohoi_env import rotations as rot


@dataclass
class CamPose:
    R: np.ndarray  # (3,3) template -> camera
    t: np.ndarray  # (3,) metres, camera frame
    s: float = 1.0
    # (3,) stretch of the template's own axes, product 1 (None: none): objects of one category
    # differ in their proportions, and only a template stretched like the object explains its
    # silhouette at the object's own rotation (the fit reports the pose and the uniform size)
    axes: np.ndarray | None = None

    def transform(self, v: np.ndarray) -> np.ndarray:
        v = v if self.axes is None else v * self.axes
        return (self.s * v) @ self.R.T + self.t


def to_world(pose: CamPose, camera: Camera) -> tuple[np.ndarray, np.ndarray, float]:
    """Camera-frame pose to the world pose (pos (3,), rot wxyz (4,), scale)."""
    R_w = camera.R_cw.T @ pose.R
    p_w = camera.R_cw.T @ (pose.t - camera.t_cw)
    return p_w, rot.from_matrix(R_w), float(pose.s)


def from_world(pos: np.ndarray, quat: np.ndarray, scale: float, camera: Camera) -> CamPose:
    R_w = rot.to_matrix(np.asarray(quat, dtype=np.float64))
    return CamPose(camera.R_cw @ R_w, camera.R_cw @ np.asarray(pos, dtype=np.float64) + camera.t_cw, float(scale))


@dataclass
class Crop:
    """A square window of the full image, resampled to ``size`` pixels: u_crop = k (u - x0)."""

    x0: float
    y0: float
    side: float
    size: int

    @property
    def k(self) -> float:
        return self.size / self.side

    def camera(self, camera: Camera) -> Camera:
        k = self.k
        return Camera(
            width=self.size,
            height=self.size,
            fx=camera.fx * k,
            fy=camera.fy * k,
            cx=(camera.cx - self.x0) * k,
            cy=(camera.cy - self.y0) * k,
            R_cw=camera.R_cw,
            t_cw=camera.t_cw,
        )

    def warp(self, image: np.ndarray, interpolation=cv2.INTER_LINEAR) -> np.ndarray:
        k = self.k
        M = np.array([[k, 0.0, -k * self.x0], [0.0, k, -k * self.y0]])
        return cv2.warpAffine(image, M, (self.size, self.size), flags=interpolation, borderMode=cv2.BORDER_CONSTANT, borderValue=0)

    def resized(self, size: int) -> Crop:
        return Crop(self.x0, self.y0, self.side, int(size))


def object_crop(mask: np.ndarray, margin: float, size: int) -> Crop:
    ys, xs = np.nonzero(mask)
    x_lo, x_hi, y_lo, y_hi = xs.min(), xs.max(), ys.min(), ys.max()
    side = max(x_hi - x_lo + 1, y_hi - y_lo + 1, 8) * margin
    cx, cy = (x_lo + x_hi) / 2.0, (y_lo + y_hi) / 2.0
    return Crop(cx - side / 2.0, cy - side / 2.0, float(side), int(size))


@dataclass
class CropObs:
    """The observation resampled into one crop."""

    crop: Crop
    camera: Camera
    obj: np.ndarray  # (N,N) float in [0,1]
    human: np.ndarray  # (N,N) float in [0,1]
    depth: np.ndarray | None  # (N,N) float, 0 = unknown
    rgb: np.ndarray | None
    human_depth: np.ndarray  # (N,N) depth of the project body rendered from the fitted human, inf = none

    @property
    def obj_hard(self) -> np.ndarray:
        return self.obj > 0.5


def crop_observation(obs, crop: Crop, body_mesh: trimesh.Trimesh | None, with_rgb: bool) -> CropObs:
    cam = crop.camera(obs.camera)
    obj = crop.warp(obs.object_mask.astype(np.float32))
    # the human's own pixels: a human-object union mask given as human_mask means the same
    human = crop.warp((np.asarray(obs.human_mask, bool) & ~np.asarray(obs.object_mask, bool)).astype(np.float32))
    depth = None if obs.depth is None else crop.warp(np.asarray(obs.depth, np.float32), cv2.INTER_NEAREST)
    rgb = crop.warp(np.ascontiguousarray(obs.rgb)) if with_rgb else None
    hd = np.full((crop.size, crop.size), np.inf)
    if body_mesh is not None:
        d = render_depth(body_mesh.vertices, body_mesh.faces, cam, one_sided=True)
        hd[d > 0] = d[d > 0]
    return CropObs(crop, cam, obj, human, depth, rgb, hd)


def render_depth(vertices: np.ndarray, faces: np.ndarray, camera: Camera, one_sided: bool = True) -> np.ndarray:
    """Hard depth image (H,W) of one mesh (0 = background)."""
    uv, z = camera.project(vertices)
    frag = rasterize(uv, z, np.asarray(faces, np.int64), camera.width, camera.height, np.full(len(faces), one_sided))
    out = np.zeros(camera.width * camera.height)
    out[frag.pixel] = frag.depth
    return out.reshape(camera.height, camera.width)


def visible_object(depth_obj: np.ndarray, human_depth: np.ndarray) -> np.ndarray:
    """Pixels where the rendered object is in front of the fitted human."""
    return (depth_obj > 0) & (depth_obj < human_depth)


@dataclass
class Score:
    iou: float
    depth_err: float  # metric: median |D - D_hat| metres; relative: mean |E* - E*_hat|; nan without depth
    value: float  # higher is better


def score_render(depth_obj: np.ndarray, co: CropObs, metric: bool) -> Score:
    """How well a hard render of the object explains the crop's object mask and depth."""
    vis = visible_object(depth_obj, co.human_depth)
    obs = co.obj_hard
    union = np.count_nonzero(vis | obs)
    iou = np.count_nonzero(vis & obs) / union if union else 0.0
    err = float("nan")
    value = iou
    if co.depth is not None:
        both = vis & obs & (co.depth > 0)
        if np.count_nonzero(both) >= 8:
            d_obs, d_hat = co.depth[both].astype(np.float64), depth_obj[both]
            if metric:
                err = float(np.median(np.abs(d_obs - d_hat)))
                value = iou * float(np.exp(-err / 0.03))
            else:
                err = float(np.mean(np.abs(_estar(d_obs) - _estar(d_hat))))
                value = iou * float(np.exp(-err / 1.0))
    return Score(float(iou), err, float(value))


def _estar(d: np.ndarray) -> np.ndarray:
    med = np.median(d)
    return (d - med) / max(float(np.mean(np.abs(d - med))), 1e-9)


def decimate(mesh: trimesh.Trimesh, faces: int) -> tuple[np.ndarray, np.ndarray]:
    """Vertices and faces of a quadric-decimated copy (pymeshlab) with at most ``faces`` faces."""
    if len(mesh.faces) <= faces:
        return np.asarray(mesh.vertices, np.float64), np.asarray(mesh.faces, np.int64)
    import pymeshlab

    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(np.asarray(mesh.vertices, np.float64), np.asarray(mesh.faces, np.int32)))
    ms.meshing_decimation_quadric_edge_collapse(targetfacenum=int(faces), preservenormal=True, preservetopology=True)
    m = ms.current_mesh()
    return np.asarray(m.vertex_matrix(), np.float64), np.asarray(m.face_matrix(), np.int64)


def rotation_angle_deg(Ra: np.ndarray, Rb: np.ndarray) -> float:
    c = (np.trace(Ra.T @ Rb) - 1.0) / 2.0
    return float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))
