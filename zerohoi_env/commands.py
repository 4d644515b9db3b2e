"""``zerohoi info`` and ``zerohoi motion inspect``."""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys

from zerohoi_env.cli import Command


def register_info(p: argparse.ArgumentParser) -> None:
    p.add_argument("--json", action="store_true", help="machine-readable output")


def _gl_backend_works(backend: str) -> bool:
    """Whether MuJoCo can render offscreen with ``MUJOCO_GL=backend`` (tried in a subprocess,
    since a failing GL backend can abort the process that loads it)."""
    code = (
        "import mujoco; m = mujoco.MjModel.from_xml_string('<mujoco><worldbody><geom size=\".1\"/></worldbody></mujoco>');"
        "r = mujoco.Renderer(m, 8, 8); d = mujoco.MjData(m); r.update_scene(d); r.render()"
    )
    env = dict(os.environ, MUJOCO_GL=backend, PYOPENGL_PLATFORM=backend)
    try:
        res = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, timeout=60)
    except subprocess.TimeoutExpired:
        return False
    return res.returncode == 0


def versions() -> dict[str, str]:
    """Versions of the pieces a benchmark number depends on."""
    import numpy

    out = {"python": platform.python_version(), "numpy": numpy.__version__, "platform": platform.platform()}
    for mod in ("mujoco", "torch", "gymnasium", "stable_baselines3", "trimesh", "cv2", "scipy"):
        try:
            out[mod] = __import__(mod).__version__
        except ImportError:
            out[mod] = "not installed"
    from importlib.metadata import PackageNotFoundError, version

    try:
        out["zerohoi"] = version("zerohoi")
    except PackageNotFoundError:
        out["zerohoi"] = "not installed"
    return out


def run_info(args: argparse.Namespace) -> int:
    info = versions()
    info["offscreen_gl"] = next((b for b in ("egl", "osmesa") if _gl_backend_works(b)), "none (install libegl1 or libosmesa6)")
    if args.json:
        print(json.dumps(info, indent=2))
    else:
        width = max(map(len, info))
        for key, value in info.items():
            print(f"{key:<{width}}  {value}")
    return 0


def register_motion(p: argparse.ArgumentParser) -> None:
    sub = p.add_subparsers(dest="motion_command", metavar="ACTION", required=True)
    inspect = sub.add_parser("inspect", help="frames, fps, duration, validity and bounding box of a motion file")
    inspect.add_argument("file", help="an HOIMotion .npz file")
    inspect.add_argument("--json", action="store_true", help="machine-readable output")


def run_motion(args: argparse.Namespace) -> int:
    from zerohoi_env.motion import HOIMotion, MotionFormatError

    try:
        summary = HOIMotion.load(args.file).summary()
    except MotionFormatError as exc:
        if args.json:
            print(json.dumps({"file": args.file, "valid": False, "error": str(exc)}))
        else:
            print(f"{args.file}: INVALID: {exc}")
        return 1
    summary = {"file": args.file, "valid": True, **summary}
    if args.json:
        print(json.dumps(summary, indent=2))
        return 0
    meta = summary.pop("meta")
    for key, value in summary.items():
        print(f"{key:<20} {value}")
    if meta:
        print(f"{'meta':<20} {json.dumps(meta, sort_keys=True)}")
    return 0


info = Command("versions of Python, MuJoCo, torch, numpy and the offscreen GL backend", register_info, run_info)
motion = Command("inspect HOIMotion files", register_motion, run_motion)
