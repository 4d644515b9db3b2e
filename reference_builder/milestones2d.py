"""2D HOI milestones: K keyframes as images, masks, depth and 2D keypoints, with their cameras.

Backends (``make_milestone_source``):

- ``render`` (offline default): renders K uniformly sampled frames of the motion prior with the
  body mesh of ``zerohoi_env.body`` and the textured object placed by the grasp heuristic, through
  the numpy rasteriser ``reference_builder.raster``. The camera is the paper's (512 x 512, focal
  700 px, principal point at the centre, appendix "2D HOI Images Generation"): it faces the person
  as they face in the first frame, and for every milestone it is moved so the root sits at the
  same depth and horizontal image offset (the paper standardises both). Because the images come
  from the prior itself, everything recovered from them later is a self-consistency check of the
  pipeline, not an independent observation; provenance says so.
- ``images`` / ``video``: a folder of images or a video file from any generator (KLING, a
  ControlNet pipeline), sampled uniformly to K milestones. Keypoints, masks and depth must then come
  from their own backends (a keypoint JSON of an external estimator, mask and depth folders); a
  missing one fails here with a message that says what to provide.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from zerohoi_env import body
from zerohoi_env import rotations as rot
from zerohoi_env.io import atomic_write_bytes
from zerohoi_env.motion import HOIMotion

IMAGE_SIZE = 512
FOCAL_PX = 700.0
ROOT_DEPTH_M = 3.4
"""Standardised distance of the root from the camera: a 1.8 m person spans ~370 px of 512."""
CAMERA_HEIGHT_M = 1.1
HUMAN_LABEL, OBJECT_LABEL = 1, 2
HUMAN_RGB = (205, 170, 140)
_IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".webp")


class MilestoneError(ValueError):
    """Milestone input that cannot be used (empty folder, unreadable video, missing keypoints)."""


@dataclass
class Milestone:
    frame: int
    """Index of the milestone in the dense motion (30 fps)."""
    rgb: np.ndarray
    human_mask: np.ndarray
    object_mask: np.ndarray
    depth: np.ndarray | None
    keypoints: np.ndarray
    """(24, 2) pixel coordinates of the skeleton's joints (SMPL order)."""
    keypoint_conf: np.ndarray
    """(24,) confidence in [0, 1]; 0 for joints the observation does not give."""
    camera: object
    object_pose_gt: tuple[np.ndarray, np.ndarray] | None = None
    """The object pose the renderer drew (None for generator images)."""
    meta: dict = field(default_factory=dict)


def milestone_frames(num_frames: int, k: int) -> np.ndarray:
    """K frame indices spread uniformly over a motion, first and last included."""
    if k < 2:
        raise MilestoneError(f"milestones: need at least 2, got {k}")
    if k > num_frames:
        raise MilestoneError(f"milestones: {k} requested but the motion has only {num_frames} frames")
    return np.unique(np.linspace(0, num_frames - 1, k).round().astype(np.int64))


def standard_cameras(root_pos: np.ndarray, first_facing_rot: np.ndarray, image_size: int = IMAGE_SIZE):
    """One camera per root position (K, 3): the paper's intrinsics, facing the person's first
    facing direction, translated so each root is ``ROOT_DEPTH_M`` in front of it and centred."""
    from reference_builder.raster import Camera

    heading = rot.rotate(rot.from_yaw(rot.yaw(first_facing_rot)), np.array([1.0, 0.0, 0.0]))
    cams = []
    for root in np.asarray(root_pos, dtype=np.float64):
        target = np.array([root[0], root[1], CAMERA_HEIGHT_M])
        eye = target + ROOT_DEPTH_M * heading
        cam = Camera.look_at(
            eye, target, width=IMAGE_SIZE, height=IMAGE_SIZE, fx=FOCAL_PX, fy=FOCAL_PX, cx=IMAGE_SIZE / 2, cy=IMAGE_SIZE / 2
        )
        cams.append(cam if image_size == IMAGE_SIZE else cam.scaled(image_size))
    return cams


def project_keypoints(
    camera, joints: np.ndarray, depth: np.ndarray | None = None, tolerance_m: float = 0.12
) -> tuple[np.ndarray, np.ndarray]:
    """Pixels (24, 2) of the joints and a confidence that is 1 where the joint is in the image
    and not hidden behind something else by more than ``tolerance_m`` (0.5 when hidden)."""
    uv, z = camera.project(joints)
    h, w = camera.height, camera.width
    inside = np.isfinite(uv).all(axis=1) & (uv[:, 0] >= 0) & (uv[:, 0] <= w - 1) & (uv[:, 1] >= 0) & (uv[:, 1] <= h - 1)
    conf = inside.astype(np.float64)
    if depth is not None:
        cols = np.clip(np.nan_to_num(uv[:, 0]).round().astype(int), 0, w - 1)
        rows = np.clip(np.nan_to_num(uv[:, 1]).round().astype(int), 0, h - 1)
        seen = depth[rows, cols]
        hidden = inside & (seen > 0) & (seen < z - tolerance_m)
        conf[hidden] = 0.5
    return np.nan_to_num(uv), conf


class RenderedMilestones:
    """The offline backend: synthetic renders of the prior (see module doc)."""

    name = "render"

    def __init__(self, image_size: int = IMAGE_SIZE):
        if image_size < 32:
            raise MilestoneError(f"image_size must be >= 32 px, got {image_size}")
        self.image_size = int(image_size)

    def milestones(self, motion: HOIMotion, object_mesh, frames: np.ndarray) -> list[Milestone]:
        from reference_builder.raster import RenderMesh, appearance, render

        if not motion.has_object:
            raise MilestoneError("the render backend needs an object pose for every frame")
        joints, grot = motion.joints, motion.global_rot
        cams = standard_cameras(motion.root_pos[frames], motion.local_rot[0, 0], self.image_size)
        colour = appearance(object_mesh)
        out = []
        for cam, f in zip(cams, frames):
            person = body.body_mesh(joints[f], grot[f])
            human = RenderMesh(
                vertices=np.asarray(person.vertices),
                faces=np.asarray(person.faces),
                vertex_colors=np.tile(np.array(HUMAN_RGB, np.uint8), (len(person.vertices), 1)),
                label=HUMAN_LABEL,
                two_sided=False,
            )
            verts = rot.rotate(motion.object_rot[f], np.asarray(object_mesh.vertices)) + motion.object_pos[f]
            obj = RenderMesh(vertices=verts, faces=np.asarray(object_mesh.faces), label=OBJECT_LABEL, two_sided=False, **colour)
            img = render([human, obj], cam)
            kp, conf = project_keypoints(cam, joints[f], img.depth)
            out.append(
                Milestone(
                    frame=int(f),
                    rgb=img.rgb,
                    human_mask=img.mask(HUMAN_LABEL),
                    object_mask=img.mask(OBJECT_LABEL),
                    depth=img.depth,
                    keypoints=kp,
                    keypoint_conf=conf,
                    camera=cam,
                    object_pose_gt=(motion.object_pos[f].copy(), motion.object_rot[f].copy()),
                )
            )
        return out


def _read_image(path: Path) -> np.ndarray:
    import cv2

    img = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if img is None:
        raise MilestoneError(f"cannot read image {path}")
    return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)


def sample_uniform(count: int, k: int) -> np.ndarray:
    """K indices spread uniformly over ``count`` items (first and last included)."""
    if count < 1:
        raise MilestoneError("no images to sample milestones from")
    return np.unique(np.linspace(0, count - 1, min(k, count)).round().astype(np.int64))


def image_files(folder: str | Path) -> list[Path]:
    folder = Path(folder)
    if not folder.is_dir():
        raise MilestoneError(f"--images {folder}: not a folder")
    files = sorted(p for p in folder.iterdir() if p.suffix.lower() in _IMAGE_SUFFIXES)
    if not files:
        raise MilestoneError(f"--images {folder}: no images ({', '.join(_IMAGE_SUFFIXES)}) in the folder")
    return files


def read_video_frames(path: str | Path, k: int) -> list[np.ndarray]:
    """K frames sampled uniformly from a video file (RGB uint8)."""
    import cv2

    cap = cv2.VideoCapture(str(path))
    count = int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) if cap.isOpened() else 0
    if count <= 0:
        cap.release()
        raise MilestoneError(f"--video {path}: cannot read the video (missing file or unsupported codec)")
    frames = []
    for idx in sample_uniform(count, k):
        cap.set(cv2.CAP_PROP_POS_FRAMES, int(idx))
        ok, img = cap.read()
        if not ok:
            cap.release()
            raise MilestoneError(f"--video {path}: frame {idx} of {count} is unreadable")
        frames.append(cv2.cvtColor(img, cv2.COLOR_BGR2RGB))
    cap.release()
    return frames


class GeneratedMilestones:
    """Images or video frames from a generator, with keypoints from an external estimator.

    Args:
        images: a folder of images (sorted by name) or None.
        video: a video file or None (exactly one of the two).
        keypoints: the estimator's JSON (see ``pose_uplift.load_keypoint_json``), one entry per
            sampled image in order; required, since the offline build has no 2D pose estimator
            for real images.
        masks: optional folder with ``human_XX.png`` and ``object_XX.png`` per sampled image.
    """

    def __init__(self, images=None, video=None, keypoints=None, masks=None, image_size: int = IMAGE_SIZE):
        if (images is None) == (video is None):
            raise MilestoneError("give exactly one of --images DIR or --video FILE")
        if images is not None:
            self.files = image_files(images)
        if video is not None and not Path(video).is_file():
            raise MilestoneError(f"--video {video}: no such file")
        if keypoints is None:
            raise MilestoneError(
                "generator milestones need 2D keypoints from a pose estimator: give --keypoints JSON "
                "(COCO-17 or OpenPose-25 layout, one entry per sampled image)"
            )
        self.images, self.video, self.keypoints, self.masks = images, video, keypoints, masks
        self.image_size = int(image_size)
        self.name = "images" if images is not None else "video"

    def milestones(self, motion: HOIMotion, object_mesh, frames: np.ndarray) -> list[Milestone]:
        from reference_builder.pose_uplift import load_keypoint_json

        k = len(frames)
        if self.images is not None:
            files = [self.files[i] for i in sample_uniform(len(self.files), k)]
            pictures = [_read_image(p) for p in files]
        else:
            pictures = read_video_frames(self.video, k)
        if len(pictures) != k:
            raise MilestoneError(f"need {k} milestone images, the input gives only {len(pictures)}")
        kps, confs = load_keypoint_json(self.keypoints, expected=len(pictures))
        cams = standard_cameras(motion.root_pos[frames], motion.local_rot[0, 0], pictures[0].shape[1])
        out = []
        for i, (f, img, cam) in enumerate(zip(frames, pictures, cams)):
            human = obj = np.zeros(img.shape[:2], dtype=bool)
            if self.masks is not None:
                human = _read_image(Path(self.masks) / f"human_{i:02d}.png")[..., 0] > 127
                obj = _read_image(Path(self.masks) / f"object_{i:02d}.png")[..., 0] > 127
            out.append(
                Milestone(
                    frame=int(f),
                    rgb=img,
                    human_mask=human,
                    object_mask=obj,
                    depth=None,
                    keypoints=kps[i],
                    keypoint_conf=confs[i],
                    camera=cam,
                    meta={"source": str(self.images or self.video)},
                )
            )
        return out


def make_milestone_source(backend: str = "render", **kwargs):
    if backend == "render":
        return RenderedMilestones(image_size=kwargs.get("image_size", IMAGE_SIZE))
    if backend in ("images", "video"):
        return GeneratedMilestones(**kwargs)
    raise MilestoneError(f"unknown milestone backend {backend!r}; choose render, images or video")


def contact_sheet(milestones: list[Milestone], outlines: list[np.ndarray] | None = None, columns: int = 4) -> np.ndarray:
    """One RGB image with the milestones in a grid, each with the fitted object's outline (a
    boolean mask per milestone) drawn in green over it."""
    import cv2

    tiles = []
    for i, m in enumerate(milestones):
        tile = np.ascontiguousarray(m.rgb.copy())
        mask = outlines[i] if outlines is not None else m.object_mask
        if mask is not None and mask.any():
            contours, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
            cv2.drawContours(tile, contours, -1, (0, 200, 0), max(1, tile.shape[0] // 256))
        cv2.putText(tile, f"frame {m.frame}", (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1, cv2.LINE_AA)
        tiles.append(tile)
    h, w = tiles[0].shape[:2]
    rows = -(-len(tiles) // columns)
    sheet = np.full((rows * h, columns * w, 3), 255, dtype=np.uint8)
    for i, tile in enumerate(tiles):
        r, c = divmod(i, columns)
        sheet[r * h : (r + 1) * h, c * w : (c + 1) * w] = tile[:h, :w]
    return sheet


def write_preview(path: str | Path, sheet: np.ndarray) -> None:
    import cv2

    ok, data = cv2.imencode(".png", cv2.cvtColor(sheet, cv2.COLOR_RGB2BGR))
    if not ok:
        raise MilestoneError(f"cannot encode the preview image for {path}")
    atomic_write_bytes(Path(path), data.tobytes())


def keypoints_to_json(milestones: list[Milestone]) -> str:
    """The milestones' keypoints in this module's own JSON layout (``layout: smpl24``)."""
    return json.dumps(
        {"layout": "smpl24", "frames": [{"keypoints": m.keypoints.tolist(), "confidence": m.keypoint_conf.tolist()} for m in milestones]}
    )
