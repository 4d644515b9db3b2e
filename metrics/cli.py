"""``zerohoi score MOTION.npz [--object MESH] [--reference REF.npz] [--json] [--per-frame CSV]``."""

from __future__ import annotations

import argparse
import csv
import io
import json
import math
import os
from pathlib import Path

from zerohoi_env.cli import Command


def register(p: argparse.ArgumentParser) -> None:
    p.add_argument("motion", help="HOIMotion .npz file to score")
    p.add_argument("--object", metavar="MESH", help="object mesh (obj, ply, stl, glb, off); default: the motion's object_mesh path")
    p.add_argument("--reference", metavar="REF.npz", help="reference HOIMotion: adds MPJPE, root and object tracking errors")
    p.add_argument("--json", action="store_true", help="print machine-readable JSON instead of a table")
    p.add_argument("--per-frame", metavar="CSV", help="also write per-frame values to this CSV file")
    p.add_argument("--overwrite", action="store_true", help="replace an existing --per-frame file")
    p.add_argument("--iv-pitch-m", type=float, default=None, help="IV voxel pitch in metres (default 0.005, ObMan)")
    p.add_argument("--contact-threshold-m", type=float, default=None, help="CP distance threshold in metres (default 0.05, CHOIS)")


OBJECT_METRICS = ("IV", "IV_max", "IV_v1", "IV_max_v1", "CP", "CP_surface", "penetration_depth")
REFERENCE_METRICS = ("MPJPE", "root_error", "object_pos_error", "object_rot_error")


def na_reasons(motion, mesh_source: str | None, reference) -> dict[str, str]:
    """Why each metric that has no value has none, in the words of the command line.

    ``mesh_source`` is the mesh path scored with (None: none was given nor recorded); a motion
    written by ``zerohoi eval`` names its task folder, whose ``reference.npz`` is suggested."""
    reasons = {}
    if not motion.has_object:
        object_reason = "the motion has no object pose"
    elif mesh_source is None:
        object_reason = "no object mesh: the motion records none; pass --object MESH"
    else:
        object_reason = None
    if object_reason:
        reasons.update(dict.fromkeys(OBJECT_METRICS, object_reason))
    if reference is None:
        task_dir = motion.meta.get("task_dir")
        hint = f" (its task's is {Path(task_dir) / 'reference.npz'})" if task_dir else ""
        reasons.update(dict.fromkeys(REFERENCE_METRICS, f"needs --reference REF.npz{hint}"))
    elif not (motion.has_object and reference.has_object):
        which = "the motion" if not motion.has_object else "the reference"
        reasons.update(dict.fromkeys(REFERENCE_METRICS[2:], f"{which} has no object pose"))
    if motion.num_frames < 4:
        reasons["jitter"] = f"needs at least 4 frames, the motion has {motion.num_frames}"
    return reasons


def format_table(result: dict[str, dict]) -> str:
    """The score as an aligned text table: metric, value, unit, better, definition, and for a
    missing value the reason (``result[name]["reason"]``)."""
    rows = [("metric", "value", "unit", "better", "definition", "")]
    for name, entry in result.items():
        value = "n/a" if entry["value"] is None else f"{entry['value']:.4g}"
        note = f"n/a: {entry['reason']}" if entry["value"] is None and entry.get("reason") else ""
        rows.append((name, value, entry["unit"], "higher" if entry["higher_is_better"] else "lower", entry["definition"], note))
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    lines = ["  ".join(cell.ljust(w) if i != 1 else cell.rjust(w) for i, (cell, w) in enumerate(zip(row, widths))).rstrip() for row in rows]
    lines.insert(1, "  ".join("-" * w for w in widths).rstrip())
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
    the motion file first (a TaskBundle's reference names ``object.obj`` beside it). A path that
    names no file is an error here, in terms of the command line."""
    if args.object:
        if not Path(args.object).is_file():
            raise ValueError(f"--object {args.object}: no such mesh file")
        return args.object
    if motion.object_mesh is None:
        return None
    candidates = [Path(motion.object_mesh)]
    if not os.path.isabs(motion.object_mesh):
        candidates.insert(0, Path(args.motion).parent / motion.object_mesh)
    for path in candidates:
        if path.is_file():
            return str(path)
    raise ValueError(f"{args.motion}: its object mesh {motion.object_mesh} is not there; pass --object MESH")


def run(args: argparse.Namespace) -> int:
    from metrics.scoring import ScoreConfig, metric_info, score_with_frames
    from zerohoi_env.io import atomic_write_bytes, check_output
    from zerohoi_env.motion import HOIMotion

    if args.per_frame:
        check_output(args.per_frame, args.overwrite, flag="--per-frame", folder=False)
    motion = HOIMotion.load(args.motion)
    reference = HOIMotion.load(args.reference) if args.reference else None
    overrides = {k: v for k, v in (("iv_pitch_m", args.iv_pitch_m), ("contact_threshold_m", args.contact_threshold_m)) if v is not None}
    config = ScoreConfig(**overrides)
    mesh = _object_mesh(args, motion)
    values, frames = score_with_frames(motion, mesh, reference, config)
    reasons = na_reasons(motion, mesh, reference)
    result = {}
    for name, info in metric_info(config).items():
        result[name] = {"value": values[name], **info}
        if values[name] is None:
            result[name]["reason"] = reasons.get(name, "not available")
    if args.per_frame:
        atomic_write_bytes(Path(args.per_frame), per_frame_csv(frames, motion.fps, motion.num_frames).encode())
    if args.json:
        print(json.dumps({"motion": str(args.motion), "frames": motion.num_frames, "fps": motion.fps, "metrics": result}, indent=2))
    else:
        print(f"{args.motion}: {motion.num_frames} frames at {motion.fps:g} fps")
        print(format_table(result))
    return 0


score = Command("score an HOIMotion file: FS, IV, CP and extras with units and definition versions", register, run)
