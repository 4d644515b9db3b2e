"""``zerohoi benchmark`` and ``zerohoi leaderboard {show,check,export,import}``.

Only argparse is imported at module level; everything else is imported when a command runs.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import shlex
import sys
import time
from pathlib import Path

from zerohoi_env.cli import Command

DEFAULT_DB = "results.sqlite"
DEFAULT_BASELINE = str(Path(__file__).with_name("baseline.json"))
TERMINAL_METRICS = ("FS", "IV", "CP", "success")


def _csv(text: str) -> list[str]:
    return [p.strip() for p in text.split(",") if p.strip()]


def _option(text: str) -> tuple[str, object]:
    key, sep, value = text.partition("=")
    if not sep or not key.strip():
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE, got {text!r}")
    try:
        parsed = json.loads(value)
    except json.JSONDecodeError:
        parsed = value
    return key.strip(), parsed


def _command_line(args: argparse.Namespace, *words: str) -> str:
    """The command with every option spelled out (defaults included), so that it reproduces the
    run whatever the defaults of a later version are."""
    out = ["zerohoi", *words]
    for key, value in sorted(vars(args).items()):
        if key in ("command", "action", "_run") or value is None or value is False:
            continue
        flag = "--" + key.replace("_", "-")
        if value is True:
            out.append(flag)
        elif key == "option":
            for k, v in value:
                out += [flag, f"{k}={json.dumps(v)}"]
        elif isinstance(value, (list, tuple)):
            out += [flag, ",".join(map(str, value))]
        else:
            out += [flag, str(value)]
    return shlex.join(out)


# -- zerohoi benchmark -------------------------------------------------------------------------


def register_benchmark(p: argparse.ArgumentParser) -> None:
    from leaderboards.benchmark import DEFAULT_METHODS, SEEDED_INIT_NOISE_RAD

    p.add_argument("--tasks", default="all", help="'all' (every registered task) or A,B,... names or bundle folders")
    p.add_argument(
        "--methods",
        type=_csv,
        default=None,
        help=f"comma-separated methods (default {','.join(DEFAULT_METHODS)}, plus ppo when every task "
        "ships a policy; also ppo:CKPT, chois:PATH, hoidiff:PATH, module:function)",
    )
    p.add_argument("--seeds", type=int, default=1, help="seeds 0..N-1 per (task, method) (default 1)")
    p.add_argument(
        "--init-noise",
        type=float,
        default=None,
        help=f"initial-state noise of physics methods, rad (default 0 for one seed, {SEEDED_INIT_NOISE_RAD} with --seeds > 1)",
    )
    p.add_argument("--executor", choices=("local", "ray"), default="local")
    p.add_argument(
        "--jobs",
        type=int,
        default=os.cpu_count() or 1,
        help="parallel workers (local pool size, or Ray CPUs of a local instance; default: CPU count)",
    )
    p.add_argument("--address", default=None, help="Ray cluster address (auto, ray://host:port); default: a private local instance")
    p.add_argument("--ray-cpus-per-job", type=float, default=1.0, help="CPUs each Ray task declares (default 1)")
    p.add_argument("--ray-memory-mb", type=float, default=None, help="memory each Ray task declares, MiB")
    p.add_argument(
        "--ray-keep-home",
        action="store_true",
        help="run a local Ray with the real HOME (default: a temporary HOME that stops Ray's cloud-metadata probe)",
    )
    p.add_argument("--db", default=DEFAULT_DB, help=f"results database (default {DEFAULT_DB})")
    p.add_argument(
        "--out",
        default="report",
        help="report folder: index.html, leaderboard.md, rollouts/ (default report; '' for none); an earlier report there is "
        "updated, anything else kept unless --overwrite",
    )
    p.add_argument("--overwrite", action="store_true", help="replace an --out that is not a zerohoi report (once the run ends)")
    p.add_argument("--no-rollouts", action="store_true", help="do not save rollout motions")
    p.add_argument(
        "--videos",
        action="store_true",
        help="record an mp4 of each physics rollout (needs MUJOCO_GL=egl or osmesa), linked from the report",
    )
    p.add_argument("--force", action="store_true", help="re-run jobs already stored for the same config")
    p.add_argument(
        "--option",
        type=_option,
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="an option passed to every evaluate() call (JSON values), e.g. deterministic=false",
    )
    p.add_argument("--all-metrics", action="store_true", help="print every metric, not only FS, IV, CP, success")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def _is_report(path: Path) -> bool:
    return (path / "index.html").is_file() and (path / "leaderboard.md").is_file()


def _report_target(out: str | None, overwrite: bool):
    """How to write a report to ``out``: an earlier report is updated in place (its rollouts and
    videos stay, the pages are rewritten from the database, which holds every run); anything else
    there is refused unless ``overwrite``, then replaced only once the new report is complete."""
    from zerohoi_env.io import check_output, set_aside

    if out is None:
        return contextlib.nullcontext()
    path = Path(out)
    if path.is_dir() and _is_report(path):
        return contextlib.nullcontext()
    check_output(path, overwrite)
    return set_aside(path)


def run_benchmark(args: argparse.Namespace) -> int:
    from leaderboards import aggregate, report
    from leaderboards.benchmark import BenchmarkConfig
    from leaderboards.benchmark import run_benchmark as run
    from leaderboards.store import Store

    cfg = BenchmarkConfig(
        tasks=args.tasks,
        methods=args.methods,
        seeds=args.seeds,
        executor=args.executor,
        jobs=args.jobs,
        address=args.address,
        db=args.db,
        out=args.out or None,
        force=args.force,
        init_noise=args.init_noise,
        options=dict(args.option),
        rollouts=not args.no_rollouts,
        videos=args.videos,
        ray_isolate_home=not args.ray_keep_home,
        ray_cpus_per_job=args.ray_cpus_per_job,
        ray_memory_mb=args.ray_memory_mb,
    )
    start = time.perf_counter()
    with _report_target(cfg.out, args.overwrite):
        outcome = run(cfg, _command_line(args, "benchmark"), progress=not args.no_progress)
        elapsed = time.perf_counter() - start
        tasks = sorted({j.task for j in outcome.jobs})
        with Store(cfg.db) as store:
            board = aggregate.build(store.latest_results(methods=outcome.methods, tasks=tasks), methods=outcome.methods)
            failed = [j for j in store.jobs(outcome.run_id) if j["status"] == "failed"]
            if cfg.out is not None:
                paths = report.write_report(cfg.out, board, store.runs(), store.artefacts(latest_only=True), failed)
    metrics = None if args.all_metrics else [m for m in TERMINAL_METRICS if m in board.metric_names]
    print(report.markdown(board, metrics=metrics, failed_jobs=failed))
    print(
        f"{len(outcome.records)} jobs run in {elapsed:.1f} s ({len(outcome.failed)} failed), "
        f"{len(outcome.skipped)} already stored; database {cfg.db}" + (f"; report {paths['html']}" if cfg.out is not None else "")
    )
    return 1 if outcome.failed else 0


# -- zerohoi leaderboard ------------------------------------------------------------------------


def register_leaderboard(p: argparse.ArgumentParser) -> None:
    sub = p.add_subparsers(dest="action", metavar="ACTION", required=True)

    show = sub.add_parser("show", help="print the leaderboard of a results database")
    show.add_argument("--db", default=DEFAULT_DB)
    show.add_argument("--methods", type=_csv, default=None)
    show.add_argument("--tasks", type=_csv, default=None)
    show.add_argument("--all-metrics", action="store_true")
    show.add_argument("--out", default=None, help="also write index.html and leaderboard.md here (an earlier report is updated)")
    show.add_argument("--overwrite", action="store_true", help="replace an --out that is not a zerohoi report")

    check = sub.add_parser("check", help="regression gate: current results against a committed baseline")
    check.add_argument("--baseline", default=DEFAULT_BASELINE, help="baseline JSON (default: the committed one)")
    check.add_argument("--db", default=DEFAULT_DB)
    check.add_argument("--tolerance", default=None, help="tolerance JSON (default leaderboards/tolerance.json)")
    check.add_argument(
        "--strict", action="store_true", help="also fail on baseline rows with no current result, changed bundles or definitions"
    )
    check.add_argument("--update", action="store_true", help="write the current results as the baseline")
    check.add_argument("--brief", action="store_true", help="list only the rows that did not plainly pass")
    check.add_argument("--methods", type=_csv, default=None, help="only these methods")
    check.add_argument("--tasks", type=_csv, default=None, help="only these tasks")

    export = sub.add_parser("export", help="export results as JSON (everything) or CSV (metric rows)")
    export.add_argument("--db", default=DEFAULT_DB)
    export.add_argument("--format", choices=("json", "csv"), default="json")
    export.add_argument("--latest", action="store_true", help="CSV: only the current result per job")
    export.add_argument("-o", "--output", default=None, help="file to write (default: stdout)")
    export.add_argument("--overwrite", action="store_true", help="replace an existing --output file")

    imp = sub.add_parser("import", help="add the runs of a JSON export to a database")
    imp.add_argument("file")
    imp.add_argument("--db", default=DEFAULT_DB)


def _existing_db(path: str):
    from leaderboards.store import Store, StoreError

    if not Path(path).exists():
        raise StoreError(f"--db {path}: no such database (run `zerohoi benchmark --db {path}` first)")
    return Store(path)


def run_leaderboard(args: argparse.Namespace) -> int:
    return {"show": _show, "check": _check, "export": _export, "import": _import}[args.action](args)


def _show(args) -> int:
    from leaderboards import aggregate, report

    with _existing_db(args.db) as store, _report_target(args.out or None, args.overwrite):
        board = aggregate.build(store.latest_results(methods=args.methods, tasks=args.tasks), methods=args.methods)
        failed = [
            j
            for j in store.open_failures()
            if (args.methods is None or j["method"] in args.methods) and (args.tasks is None or j["task"] in args.tasks)
        ]
        if args.out:
            paths = report.write_report(args.out, board, store.runs(), store.artefacts(latest_only=True), failed)
            print(f"report: {paths['html']}", file=sys.stderr)
    metrics = None if args.all_metrics else [m for m in TERMINAL_METRICS if m in board.metric_names]
    print(report.markdown(board, metrics=metrics, failed_jobs=failed))
    return 0


def _check(args) -> int:
    from leaderboards import regress
    from leaderboards.benchmark import code_version

    with _existing_db(args.db) as store:
        rows = store.latest_results(methods=args.methods, tasks=args.tasks)
    if args.update:
        if not rows:
            raise regress.GateError(f"--update: {args.db} holds no results to write as the baseline")
        doc = regress.baseline_document(rows, code_version(), _command_line(args, "leaderboard", "check"))
        regress.write_baseline(args.baseline, doc)
        print(f"wrote {len(doc['entries'])} baseline rows to {args.baseline}")
        return 0
    baseline = regress.load_baseline(args.baseline)
    if args.methods is not None:
        baseline = [b for b in baseline if b.method in args.methods]
    if args.tasks is not None:
        baseline = [b for b in baseline if b.task in args.tasks]
    report = regress.compare(baseline, rows, regress.load_tolerances(args.tolerance), strict=args.strict)
    print(regress.format_report(report, brief=args.brief))
    return 0 if report.ok else 1


def _export(args) -> int:
    from zerohoi_env.io import atomic_write_text, check_output

    if args.output:
        check_output(args.output, args.overwrite, flag="--output", folder=False)
    with _existing_db(args.db) as store:
        text = json.dumps(store.export_json(), indent=1) + "\n" if args.format == "json" else store.export_csv(latest_only=args.latest)
    if args.output:
        atomic_write_text(args.output, text)
    else:
        sys.stdout.write(text)
    return 0


def _import(args) -> int:
    from leaderboards.store import Store, StoreError

    try:
        data = json.loads(Path(args.file).read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError) as exc:
        raise StoreError(f"{args.file}: not a readable JSON export ({exc})") from exc
    with Store(args.db) as store:
        ids = store.import_json(data)
    runs = data.get("runs") if isinstance(data, dict) else None
    known = len(runs) - len(ids) if isinstance(runs, list) else 0
    print(f"imported {len(ids)} runs into {args.db}" + (f" ({known} already there, skipped)" if known else ""))
    return 0


benchmark = Command(
    "run the benchmark (tasks x methods x seeds), store the scores, print the leaderboard", register_benchmark, run_benchmark
)
leaderboard = Command("show, check (regression gate), export and import stored results", register_leaderboard, run_leaderboard)
