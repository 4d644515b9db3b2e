"""``zerohoi view``: any motion (a task's reference, a rollout, an imported or kinematic result) as
an H.264 video or a contact sheet PNG, drawn with the task's MuJoCo model.

The body and the object are posed kinematically from the motion (root, hinge angles, object
pose); nothing is simulated. ``--reference`` adds the task's reference as a translucent green
ghost, the same one the rollout videos of ``zerohoi eval --video`` show.

Cameras (:data:`CAMERAS`) are fixed for the whole clip, aimed at the centre of everything the
motion ever occupies (every joint and the object's bounding sphere in every frame) from far enough
that this whole volume stays in the picture. Directions are the body's own: ``front`` faces the
person at the first frame, ``side`` looks at their left side.

Videos are H.264 (``yuv420p``, plays in browsers and players) through imageio-ffmpeg; where it is
missing, OpenCV's ``mp4v`` is the fallback. Both need ``MUJOCO_GL=egl`` (or ``osmesa``) on a
machine without a display.
"""

from __future__ import annotations

import argparse
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from zerohoi_env.cli import Command

CAMERAS: dict[str, tuple[float, float]] = {
    "front": (0.0, -10.0),
    "three-quarter": (45.0, -20.0),
    "side": (90.0, -10.0),
    "back": (180.0, -10.0),
    "top": (0.0, -89.0),
}
"""Preset: (azimuth from the body's front in degrees, counter-clockwise seen from above; elevation
in degrees, negative looks down)."""

GHOST_RGBA = (0.3, 0.8, 0.4, 0.3)
SHEET_FRAMES = 8


@dataclass
class Scene:
    """What to draw: the motion, the task's model and reference (None for a motion without a task)."""

    motion: object
    bundle: object | None
    label: str


def load_scene(source: str, task: str | None = None) -> Scene:
    """A motion file (its task from ``task``, else from its meta), or a task's reference."""
    from zerohoi_env.motion import HOIMotion
    from zerohoi_env.tasks import TaskBundle, find_task

    path = Path(source)
    if path.is_file():
        motion = HOIMotion.load(path)
        task = task or motion.meta.get("task_dir") or motion.meta.get("task")
        bundle = TaskBundle.load(find_task(task)) if task else None
        if bundle is None and motion.has_object:
            raise ValueError(f"{source}: the motion names no task, whose object to draw; pass --task TASK")
        return Scene(motion, bundle, path.stem)
    bundle = TaskBundle.load(find_task(source if task is None else task))
    return Scene(bundle.reference, bundle, bundle.name)


def _qpos(sim, motion) -> np.ndarray:
    """(T, nq) MuJoCo positions of the motion in the task model (object at its pose when it has one)."""
    from zerohoi_env import rotations as rot
    from zerohoi_env.sim.reference import local_rot_to_hinges

    if not motion.has_rotations:
        raise ValueError("motion: view needs body rotations (local_rot); this motion has joints only")
    qpos = np.tile(sim.model.qpos0, (motion.num_frames, 1))
    qpos[:, sim.root_qpos[:3]] = motion.root_pos
    qpos[:, sim.root_qpos[3:]] = rot.positive_w(rot.normalize(motion.local_rot[:, 0]))
    qpos[:, sim.hinge_qpos] = local_rot_to_hinges(motion.local_rot)
    if sim.has_object and motion.has_object:
        qpos[:, sim.object_qpos[:3]] = motion.object_pos
        qpos[:, sim.object_qpos[3:]] = rot.positive_w(rot.normalize(motion.object_rot))
    elif sim.has_object:
        qpos[:, sim.object_qpos[:3]] = (0.0, 0.0, -10.0)  # a motion without an object pose: out of sight
    return qpos


def _occupied_points(motion, bundle) -> tuple[np.ndarray, float]:
    """Every joint of every frame, and the object's centre with its bounding radius."""
    points = [motion.joints.reshape(-1, 3)]
    radius = 0.12  # joints are centres; the body surface lies about this far outside them
    if bundle is not None and motion.has_object:
        vertices = np.asarray(bundle.object_mesh.vertices)
        centre = 0.5 * (vertices.min(axis=0) + vertices.max(axis=0))
        from zerohoi_env import rotations as rot

        points.append(rot.rotate(motion.object_rot, np.broadcast_to(centre, motion.object_pos.shape)) + motion.object_pos)
        radius = max(radius, float(np.linalg.norm(vertices - centre, axis=1).max()))
    return np.concatenate(points), radius


def camera_for(motion, bundle, preset: str, fovy_deg: float, aspect: float) -> dict:
    """``lookat``, ``distance``, ``azimuth``, ``elevation`` of a MuJoCo free camera that keeps the
    whole motion in view for the preset (see the module docstring)."""
    if preset not in CAMERAS:
        raise ValueError(f"--camera: expected one of {', '.join(CAMERAS)}, got {preset!r}")
    points, pad = _occupied_points(motion, bundle)
    lo, hi = points.min(axis=0) - pad, points.max(axis=0) + pad
    centre = 0.5 * (lo + hi)
    radius = 0.5 * float(np.linalg.norm(hi - lo))
    # The body's front at the first frame: left hip minus right hip is its left, and front = left x up.
    left = motion.joints[0, 1] - motion.joints[0, 2]
    front = np.cross(left, (0.0, 0.0, 1.0))
    heading = math.degrees(math.atan2(front[1], front[0])) if np.linalg.norm(front[:2]) > 1e-6 else 90.0
    d_azimuth, elevation = CAMERAS[preset]
    # MuJoCo's azimuth is the direction the camera looks in; the camera stands on the far side.
    azimuth = heading + 180.0 + d_azimuth
    half = math.radians(fovy_deg) / 2
    half = min(half, math.atan(math.tan(half) * aspect))  # the narrower of the two fields of view
    return {"lookat": centre, "distance": 1.05 * radius / math.sin(half), "azimuth": azimuth, "elevation": elevation}


def render_frames(scene: Scene, width: int = 640, height: int = 480, camera: str = "three-quarter", ghost: bool = False, frames=None):
    """RGB (H, W, 3) uint8 images of ``frames`` (default: every frame) of the scene."""
    import mujoco

    from zerohoi_env.sim.model import build_humanoid, bundle_model

    motion, bundle = scene.motion, scene.bundle
    if ghost and bundle is None:
        raise ValueError("--reference: the motion names no task, whose reference to draw; pass --task TASK")
    if bundle is not None:
        sim = bundle_model(bundle)
    else:
        sim = build_humanoid()
    model = sim.model
    model.vis.global_.offwidth = max(model.vis.global_.offwidth, width)
    model.vis.global_.offheight = max(model.vis.global_.offheight, height)
    # A brighter headlight than the env's: the fixed camera stands metres away, in the dark.
    model.vis.headlight.ambient[:] = (0.45, 0.45, 0.45)
    model.vis.headlight.diffuse[:] = (0.7, 0.7, 0.7)
    qpos = _qpos(sim, motion)
    ghost_qpos = _qpos(sim, bundle.reference) if ghost else None
    start = int(motion.meta.get("start_frame", 0) or 0)
    frames = range(motion.num_frames) if frames is None else frames
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    setup = camera_for(motion, bundle, camera, float(model.vis.global_.fovy), width / height)
    cam.lookat[:] = setup["lookat"]
    cam.distance, cam.azimuth, cam.elevation = setup["distance"], setup["azimuth"], setup["elevation"]
    data, ghost_data = mujoco.MjData(model), mujoco.MjData(model)
    images = []
    with mujoco.Renderer(model, height, width) as renderer:
        for t in frames:
            data.qpos[:] = qpos[t]
            mujoco.mj_kinematics(model, data)
            renderer.update_scene(data, cam)
            if ghost_qpos is not None:
                ghost_data.qpos[:] = ghost_qpos[min(start + t, len(ghost_qpos) - 1)]
                mujoco.mj_kinematics(model, ghost_data)
                first = renderer.scene.ngeom
                opt, perturb = mujoco.MjvOption(), mujoco.MjvPerturb()
                mujoco.mjv_addGeoms(model, ghost_data, opt, perturb, mujoco.mjtCatBit.mjCAT_DYNAMIC, renderer.scene)
                for i in range(first, renderer.scene.ngeom):
                    renderer.scene.geoms[i].rgba = GHOST_RGBA
            images.append(renderer.render().copy())
    return images


def contact_sheet(images: list[np.ndarray], labels: list[str], columns: int = 4) -> np.ndarray:
    """The images tiled ``columns`` wide, each with its label in the top-left corner."""
    import cv2

    h, w = images[0].shape[:2]
    rows = math.ceil(len(images) / columns)
    sheet = np.full((rows * h, columns * w, 3), 255, dtype=np.uint8)
    scale = max(0.4, h / 480)
    for k, (image, label) in enumerate(zip(images, labels)):
        tile = np.ascontiguousarray(image)
        for colour, thickness in (((0, 0, 0), 4), ((255, 255, 255), 1)):  # white on a dark outline reads on any background
            font = cv2.FONT_HERSHEY_SIMPLEX
            cv2.putText(tile, label, (8, int(24 * scale)), font, 0.6 * scale, colour, max(1, int(thickness * scale)), cv2.LINE_AA)
        r, c = divmod(k, columns)
        sheet[r * h : (r + 1) * h, c * w : (c + 1) * w] = tile
    return sheet


def sheet_frames(num_frames: int, count: int = SHEET_FRAMES) -> list[int]:
    """``count`` frames spread evenly from the first to the last."""
    return sorted({round(i * (num_frames - 1) / max(count - 1, 1)) for i in range(min(count, num_frames))})


def sheet_png(
    scene: Scene, width: int = 320, height: int = 240, camera: str = "three-quarter", ghost: bool = False, count: int = SHEET_FRAMES
) -> bytes:
    """A contact sheet of ``count`` frames of the scene as PNG bytes."""
    import cv2

    frames = sheet_frames(scene.motion.num_frames, count)
    images = render_frames(scene, width, height, camera, ghost, frames)
    fps = scene.motion.fps
    sheet = contact_sheet(images, [f"frame {t} ({t / fps:.1f} s)" for t in frames], columns=min(4, len(frames)))
    ok, buf = cv2.imencode(".png", cv2.cvtColor(sheet, cv2.COLOR_RGB2BGR))
    if not ok:
        raise ValueError("sheet: OpenCV could not encode the PNG")
    return buf.tobytes()


def write_video(images: list[np.ndarray], path: str | os.PathLike, fps: float) -> str:
    """``images`` as an .mp4 at ``path`` (through a temp file and a rename); returns the codec used."""
    path = Path(path)
    tmp = path.with_name(f".{path.stem}.tmp{path.suffix}")
    h, w = images[0].shape[:2]
    try:
        import imageio_ffmpeg
    except ImportError:
        imageio_ffmpeg = None
    try:
        if imageio_ffmpeg is not None:
            codec = "h264"
            writer = imageio_ffmpeg.write_frames(
                str(tmp), (w, h), fps=fps, codec="libx264", pix_fmt_out="yuv420p", quality=7, macro_block_size=2
            )
            writer.send(None)
            for image in images:
                writer.send(np.ascontiguousarray(image))
            writer.close()
        else:
            import cv2

            codec = "mp4v"
            writer = cv2.VideoWriter(str(tmp), cv2.VideoWriter_fourcc(*"mp4v"), fps, (w, h))
            if not writer.isOpened():
                raise ValueError(f"--out {path}: OpenCV has no mp4v encoder here (install imageio-ffmpeg for H.264)")
            for image in images:
                writer.write(cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
            writer.release()
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return codec


# -- zerohoi view --------------------------------------------------------------------------------


def register(p: argparse.ArgumentParser) -> None:
    p.add_argument("source", metavar="MOTION_OR_TASK", help="an HOIMotion .npz (reference, rollout, import) or a task name or folder")
    p.add_argument("--task", help="the task whose object and reference to draw (default: the motion's own, from its meta)")
    p.add_argument("--reference", action="store_true", help="draw the task's reference as a translucent green ghost")
    p.add_argument("--out", help="an .mp4 video or a .png contact sheet (default: NAME.mp4 here)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing --out")
    p.add_argument("--camera", default="three-quarter", choices=list(CAMERAS), help="camera preset (default three-quarter)")
    p.add_argument("--size", default="640x480", help="WIDTHxHEIGHT of a video frame or sheet tile (default 640x480)")
    p.add_argument("--frames", type=int, default=SHEET_FRAMES, help=f"frames on a contact sheet (default {SHEET_FRAMES})")


def _size(text: str) -> tuple[int, int]:
    w, sep, h = text.lower().partition("x")
    if not (sep and w.isdigit() and h.isdigit() and int(w) >= 16 and int(h) >= 16):
        raise ValueError(f"--size: expected WIDTHxHEIGHT in pixels (at least 16x16), got {text!r}")
    # H.264 in yuv420p needs even sides.
    return int(w) // 2 * 2, int(h) // 2 * 2


def use_offscreen_gl() -> None:
    """Render offscreen with EGL unless the caller chose a backend: without it MuJoCo tries GLFW,
    which needs a display and fails fatally on a headless machine. Only effective before MuJoCo's
    first import in this process."""
    os.environ.setdefault("MUJOCO_GL", "egl")


def run(args: argparse.Namespace) -> int:
    from zerohoi_env.io import atomic_write_bytes, check_output

    use_offscreen_gl()

    width, height = _size(args.size)
    if args.frames < 1:
        raise ValueError(f"--frames: expected at least 1, got {args.frames}")
    scene = load_scene(args.source, args.task)
    out = Path(args.out or f"{scene.label}.mp4")
    if out.suffix.lower() not in (".mp4", ".png"):
        raise ValueError(f"--out {out}: expected an .mp4 (video) or a .png (contact sheet)")
    check_output(out, args.overwrite, folder=False)
    out.parent.mkdir(parents=True, exist_ok=True)
    motion = scene.motion
    if out.suffix.lower() == ".png":
        atomic_write_bytes(out, sheet_png(scene, width, height, args.camera, args.reference, args.frames))
        print(f"wrote {out}: {min(args.frames, motion.num_frames)} frames of {scene.label}, camera {args.camera}")
        return 0
    codec = write_video(render_frames(scene, width, height, args.camera, args.reference), out, motion.fps)
    print(f"wrote {out}: {motion.num_frames} frames at {motion.fps:g} fps ({codec}, {width}x{height}), camera {args.camera}")
    return 0


view = Command("render a motion, task reference or rollout to an H.264 video or a contact sheet PNG", register, run)
