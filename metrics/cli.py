"""``zerohoi score MOTION.npz [--object MESH] [--reference REF.npz] [--json] [--per-frame CSV]``."""

from __future__ import annotations

import argparse
import csv
import io
import json
import math
import os
import sys
from pathlib import Path

from zerohoi_env.cli import Command


def register(p: argparse.ArgumentParser) -> None:
    p.add_argument("motion", help="HOIMotion .npz file to score")
    p.add_argument("--object", metavar="MESH", help="object mesh (obj, ply, stl, glb, off); default: the motion's object_mesh path")
    p.add_argument("--reference", metavar="REF.npz", help="reference HOIMotion: adds MPJPE, root and object tracking errors")
    p.add_argument("--json", action="store_true", help="print machine-readable JSON instead of a table")
    p.add_argument("--per-frame", metavar="CSV", help="also write per-frame values to this CSV file")
    p.add_argument("--iv-pitch-m", type=float, default=None, help="IV voxel pitch in metres (default 0.005, ObMan)")
    p.add_argument("--contact-threshold-m", type=float, default=None, help="CP distance threshold in metres (default 0.05, CHOIS)")


def format_table(result: dict[str, dict]) -> str:
    """The score as an aligned text table: metric, value, unit, better, definition."""
    rows = [("metric", "value", "unit", "better", "definition")]
    for name, entry in result.items():
        value = "n/a" if entry["value"] is None else f"{entry['value']:.4g}"
        rows.append((name, value, entry["unit"], "higher" if entry["higher_is_better"] else "lower", entry["definition"]))
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    lines = ["  ".join(cell.ljust(w) if i != 1 else cell.rjust(w) for i, (cell, w) in enumerate(zip(row, widths))).rstrip() for row in rows]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


def per_frame_csv(frames: dict, fps: float, num_frames: int) -> str:
    """CSV text: ``frame, time_s`` and one column per per-frame series (empty cell = no value)."""
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    names = list(frames)
    writer.writerow(["frame", "time_s"] + names)
    for t in range(num_frames):
        cells = []
        for name in names:
            v = float(frames[name][t])
            cells.append("" if math.isnan(v) else repr(v))
        writer.writerow([t, repr(t / fps)] + cells)
    return out.getvalue()


def _object_mesh(args: argparse.Namespace, motion) -> str | None:
    """``--object``, else the motion's own ``object_mesh`` path; a relative one is looked up next to
    the motion file first (a TaskBundle's reference names ``object.obj`` beside it)."""
    if args.object:
        return args.object
    if motion.object_mesh and not os.path.isabs(motion.object_mesh):
        beside = Path(args.motion).parent / motion.object_mesh
        if beside.is_file():
            return str(beside)
    return motion.object_mesh


def run(args: argparse.Namespace) -> int:
    from metrics.scoring import ScoreConfig, metric_info, score_with_frames
    from zerohoi_env.io import atomic_write_bytes
    from zerohoi_env.motion import HOIMotion

    try:
        motion = HOIMotion.load(args.motion)
        reference = HOIMotion.load(args.reference) if args.reference else None
        overrides = {k: v for k, v in (("iv_pitch_m", args.iv_pitch_m), ("contact_threshold_m", args.contact_threshold_m)) if v is not None}
        config = ScoreConfig(**overrides)
        values, frames = score_with_frames(motion, _object_mesh(args, motion), reference, config)
    except (ValueError, OSError) as exc:
        print(f"zerohoi score: error: {exc}", file=sys.stderr)
        return 2
    result = {name: {"value": values[name], **info} for name, info in metric_info(config).items()}
    if args.per_frame:
        atomic_write_bytes(Path(args.per_frame), per_frame_csv(frames, motion.fps, motion.num_frames).encode())
    if args.json:
        print(json.dumps({"motion": str(args.motion), "frames": motion.num_frames, "fps": motion.fps, "metrics": result}, indent=2))
    else:
        print(f"{args.motion}: {motion.num_frames} frames at {motion.fps:g} fps")
        print(format_table(result))
    return 0


score = Command("score an HOIMotion file: FS, IV, CP and extras with units and definition versions", register, run)
