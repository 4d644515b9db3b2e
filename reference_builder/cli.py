"""``zerohoi build`` (prompt -> TaskBundle) and ``zerohoi tasks list/show``.

Only argparse at import time; the pipeline and its heavy dependencies load when a command runs.
"""

from __future__ import annotations

import argparse
import json

from zerohoi_env.cli import Command


def register_build(p: argparse.ArgumentParser) -> None:
    p.add_argument("prompt", help='the interaction, e.g. "a man is lifting a barbell with both hands"')
    p.add_argument("--out", required=True, help="bundle folder to write (an existing one only with --overwrite)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing --out or --preview (atomically, once the build is done)")
    p.add_argument("--name", help="task name (default: from the --out folder name)")
    p.add_argument("--object", dest="object_mesh", metavar="MESH", help="your own object mesh (obj, ply, stl, glb, off)")
    p.add_argument("--category", help="object category of --object (its size and grasp); default: from the prompt")
    p.add_argument("--keep-scale", action="store_true", help="keep --object's own scale instead of its category's size")
    p.add_argument("--motion", dest="motion_file", metavar="FILE", help="motion prior from a file: BVH, AMASS npz, HumanML3D npy")
    p.add_argument("--motion-format", choices=("bvh", "amass", "humanml3d"), help="format of --motion (default: from the suffix)")
    src = p.add_mutually_exclusive_group()
    src.add_argument("--images", metavar="DIR", help="milestone images from a generator (sampled uniformly to K)")
    src.add_argument("--video", metavar="FILE", help="milestone video from a generator (sampled uniformly to K)")
    p.add_argument("--keypoints", metavar="JSON", help="2D keypoints of --images/--video (COCO-17 or OpenPose-25)")
    p.add_argument("--masks", metavar="DIR", help="human_XX.png / object_XX.png masks of --images/--video")
    p.add_argument("--llm-url", help="OpenAI-compatible API for the contact labels (default: the rule labeller)")
    p.add_argument("--llm-model", default="gpt-4o")
    p.add_argument("--llm-key-env", default="OPENAI_API_KEY", help="environment variable holding the API key")
    p.add_argument("--milestones", type=int, default=8, metavar="K", help="number of 2D milestones (default 8)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--duration", dest="duration_s", type=float, help="seconds (default: from the prompt or the primitive)")
    p.add_argument("--image-size", type=int, default=512, help="milestone render size in pixels (default 512)")
    p.add_argument("--max-edge", dest="max_edge_m", type=float, default=0.01, help="object remesh edge bound, metres")
    p.add_argument(
        "--pose6d",
        choices=("auto", "gt", "fit"),
        default="auto",
        help="object pose per milestone: fit (reference_builder.pose6d), gt (the renderer's pose), auto: fit when available",
    )
    p.add_argument("--pose6d-preset", default="default", help="Pose6DConfig preset (default, paper)")
    p.add_argument("--uplift-iterations", type=int, default=300)
    p.add_argument("--no-foot-lock", dest="foot_lock", action="store_false")
    p.add_argument(
        "--no-clear-hands",
        dest="clear_hands",
        action="store_false",
        help="show the holding palms as placed, on the object, instead of 4.5 mm off it (BuildConfig.clear_hands)",
    )
    p.add_argument("--preview", metavar="PNG", help="write a contact sheet of the milestones with the fitted object outline")
    p.add_argument(
        "--allow-no-contact",
        action="store_true",
        help="keep a reference whose labelled holding hand never touches the object (warns loudly; default: refuse the build)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def run_build(args: argparse.Namespace) -> int:
    from reference_builder.pipeline import BuildConfig, build
    from zerohoi_env.io import check_output

    # Checked before the build, not after: a build takes minutes, and its end is no time to learn
    # that the folder was taken.
    check_output(args.out, args.overwrite)
    if args.preview:
        check_output(args.preview, args.overwrite, flag="--preview", folder=False)
    fields = {k: v for k, v in vars(args).items() if k in BuildConfig.__dataclass_fields__}
    cfg = BuildConfig(**fields, progress=not args.quiet)
    result = build(args.prompt, cfg)
    print(result.summary())
    return 0


def register_tasks(p: argparse.ArgumentParser) -> None:
    sub = p.add_subparsers(dest="tasks_command", metavar="{list,show}", required=True)
    ls = sub.add_parser("list", help="registered tasks with prompt, length and object")
    ls.add_argument("--names", action="store_true", help="only the names, one a line")
    show = sub.add_parser("show", help="a task's contact labels and provenance")
    show.add_argument("name", help="registered task name or bundle folder")
    show.add_argument("--json", action="store_true", help="print task.json as is")


def run_tasks(args: argparse.Namespace) -> int:
    from zerohoi_env.tasks import TaskBundle, TaskHeader, find_task, list_tasks

    if args.tasks_command == "list":
        tasks = list_tasks()
        if args.names:
            print("\n".join(tasks))
            return 0
        rows = []
        for name, path in tasks.items():
            h = TaskHeader.read(path)
            rows.append((name, f"{h.num_frames} fr / {h.num_frames / h.fps:.1f} s", h.object_category, h.prompt))
        width = max((len(r[0]) for r in rows), default=4)
        print(f"{'task':<{width}}  {'length':<16}  {'object':<11}  prompt")
        for r in rows:
            print(f"{r[0]:<{width}}  {r[1]:<16}  {r[2]:<11}  {r[3]}")
        return 0
    path = find_task(args.name)
    if args.json:
        print((path / "task.json").read_text(), end="")
        return 0
    b = TaskBundle.load(path)
    print(f"task      {b.name}  ({path})")
    print(f"prompt    {b.prompt}")
    print(
        f"length    {b.reference.num_frames} frames, {b.reference.duration_s:.2f} s at {b.reference.fps:g} fps; "
        f"milestones at {b.milestone_frames.tolist()}"
    )
    print(
        f"object    {b.object_category}  ({len(b.object_mesh.vertices)} vertices, {len(b.collision)} hulls, "
        f"symmetry {b.symmetry.get('type', 'none')})"
    )
    print(f"contact   {', '.join(b.contact) or '-'}")
    print(f"separate  {', '.join(b.separate) or '-'}")
    print(f"hands     left={b.hand_contact['left']}  right={b.hand_contact['right']}")
    print("provenance")
    for stage, info in b.provenance.items():
        text = json.dumps(info, sort_keys=True) if isinstance(info, (dict, list)) else str(info)
        print(f"  {stage:<14}{text if len(text) <= 160 else text[:157] + '...'}")
    print(f"hash      {b.content_hash()}")
    return 0


def register_suite(parser: argparse.ArgumentParser) -> None:
    from reference_builder.suite import PROCEDURAL_TASK

    parser.add_argument("names", nargs="*", help=f"tasks to build (default: all, {PROCEDURAL_TASK} included)")
    parser.add_argument("--out", default=None, help="folder to write into (default: the package's data/tasks)")
    parser.add_argument("--pose6d", default="fit", choices=("gt", "fit", "auto"))
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--grasps-only",
        action="store_true",
        help="close the fingers of the existing bundles (the palms and fingers stages alone), the rest untouched",
    )
    parser.add_argument(
        "--no-clear-hands",
        dest="clear_hands",
        action="store_false",
        help="with --grasps-only: show the palms as placed instead of 4.5 mm off the object (BuildConfig.clear_hands)",
    )


def run_suite(args: argparse.Namespace) -> int:
    from pathlib import Path

    from reference_builder.suite import PROCEDURAL_TASK, SUITE, build_suite
    from zerohoi_env.task_index import builtin_tasks_dir

    names = args.names or [PROCEDURAL_TASK, *SUITE]
    out_dir = Path(args.out) if args.out else builtin_tasks_dir()
    if args.grasps_only:
        from reference_builder.suite import add_grasps
        from zerohoi_env.tasks import TaskBundle

        for name in names:
            bundle = add_grasps(TaskBundle.load(name), clear_hands=args.clear_hands)
            touching = {k: v.get("fingers_touching") for k, v in bundle.provenance["fingers"].get("hands", {}).items()}
            print(f"{name}: wrote {bundle.save(out_dir / name)}  fingers touching {touching}", flush=True)
        return 0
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


build = Command("build a TaskBundle from a text prompt (offline, stage by stage, with provenance)", register_build, run_build)
tasks = Command("list registered tasks, or show one task's contact labels and provenance", register_tasks, run_tasks)
suite = Command("rebuild the built-in task suite (the paper's prompts and the procedural BoxHold)", register_suite, run_suite)
