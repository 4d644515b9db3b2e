"""The built-in task suite: the source paper's prompts, built into ``zerohoi_env/data/tasks/``.

The five prompts of the paper's image-pipeline figure, its video example ("a man is raising a
wooden box above his head") and the objects of its analysis section (flag, mop, camera,
volleyball, yoga ball). The bundles ship prebuilt; ``zerohoi suite`` rebuilds them, and the
procedural smoke task ``BoxHold`` (:mod:`zerohoi_env.procedural`) with them.

Suite settings differ from a default ``zerohoi build`` in one documented way: objects are
remeshed to 2 cm edges instead of 1 cm, which keeps the whole suite under 20 MB (CP's 5 cm
vertex rule stays meaningful at 2 cm). Object poses come from the 6-DoF fit; milestones where it
fails or strays from the prior's intended pose (thin flag and mop poles, the chair hidden behind the
seated person) take the prior's pose, as each bundle's ``provenance.pose6d.replaced_by_prior`` says.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from zerohoi_env.cli import Command
from zerohoi_env.tasks import builtin_tasks_dir

SUITE: dict[str, str] = {
    "GuitarPlay": "a man is playing the guitar",
    "BarbellLift": "a man is lifting a barbell with both hands",
    "UmbrellaWalk": "a man is walking forward with an umbrella in his right hand",
    "MicrophoneSpeak": "a man is holding a microphone in his right hand and speaking",
    "ChairSit": "a man gradually sits down on a chair",
    "WoodenBoxRaise": "a man is raising a wooden box above his head",
    "FlagWave": "a man is waving a flag in his right hand",
    "MopFloor": "a man is mopping the floor with a mop",
    "CameraPhoto": "a man is taking a photo with a camera",
    "VolleyballHold": "a man is holding a volleyball in his right hand",
    "YogaBallHold": "a man is holding a yoga ball with both hands",
}
SUITE_MAX_EDGE_M = 0.02
PROCEDURAL_TASK = "BoxHold"
"""The smoke task built by :mod:`zerohoi_env.procedural`, not by the prompt pipeline."""
SUITE_MILESTONES = 8


def build_suite(
    out_dir: str | Path | None = None, names: list[str] | None = None, pose6d: str = "fit", seed: int = 0, progress: bool = True
) -> dict:
    """Build the named suite tasks (all by default); returns {name: BuildResult}."""
    from reference_builder.pipeline import BuildConfig, build

    out_dir = Path(out_dir) if out_dir is not None else builtin_tasks_dir()
    unknown = sorted(set(names or []) - set(SUITE))
    if unknown:
        raise ValueError(f"unknown suite tasks {unknown}; the suite is {', '.join(SUITE)}")
    results = {}
    for name in names or list(SUITE):
        cfg = BuildConfig(
            out=str(out_dir / name),
            name=name,
            milestones=SUITE_MILESTONES,
            seed=seed,
            max_edge_m=SUITE_MAX_EDGE_M,
            pose6d=pose6d,
            progress=progress,
        )
        results[name] = build(SUITE[name], cfg)
    return results


def register(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("names", nargs="*", help=f"tasks to build (default: all, {PROCEDURAL_TASK} included)")
    parser.add_argument("--out", default=None, help="folder to write into (default: the package's data/tasks)")
    parser.add_argument("--pose6d", default="fit", choices=("gt", "fit", "auto"))
    parser.add_argument("--seed", type=int, default=0)


def run(args: argparse.Namespace) -> int:
    names = args.names or [PROCEDURAL_TASK, *SUITE]
    out_dir = Path(args.out) if args.out else builtin_tasks_dir()
    if PROCEDURAL_TASK in names:
        from zerohoi_env.procedural import box_hold_bundle

        print(f"{PROCEDURAL_TASK}: wrote {box_hold_bundle().save(out_dir / PROCEDURAL_TASK)}")
    rest = [n for n in names if n != PROCEDURAL_TASK]
    for name, res in (build_suite(out_dir, rest, args.pose6d, args.seed) if rest else {}).items():
        print(
            f"{name}: "
            + "  ".join(f"{k}={v:.2f}s" for k, v in res.timings_s.items())
            + "  "
            + "  ".join(f"{k}={v}" for k, v in res.checks.items())
        )
    return 0


suite = Command("rebuild the built-in task suite (the paper's prompts and the procedural BoxHold)", register, run)
