"""The ``zerohoi`` console script.

Each subcommand lives in its own module with ``register(parser)`` (arguments only, nothing heavy
imported) and ``run(args) -> int``. Only the chosen subcommand's module is imported, so
``zerohoi --help`` stays fast whatever the packages below it import.
"""

from __future__ import annotations

import argparse
import importlib
import sys

SUBCOMMANDS: list[tuple[str, str, str]] = [
    ("info", "zerohoi_env.cli_core", "versions of Python, MuJoCo, torch, numpy and the offscreen GL backend"),
    ("motion", "zerohoi_env.cli_core", "inspect HOIMotion files"),
    ("build", "reference_builder.cli", "build a TaskBundle from a text prompt (offline, stage by stage, with provenance)"),
    ("tasks", "reference_builder.cli", "list registered tasks, or show one task's contact labels and provenance"),
    ("score", "metrics.cli", "score an HOIMotion file: FS, IV, CP and extras with units and definition versions"),
    ("train", "baselines.cli", "train a PPO tracker on a task (resumable, TensorBoard, policy-only export)"),
    ("eval", "baselines.cli", "run a method on a task (kinematic, pd-playback, ppo, imports, module:function) and score it"),
    ("export", "baselines.cli", "export a task for other methods (chois-waypoints)"),
    ("benchmark", "leaderboards.cli", "run the benchmark (tasks x methods x seeds), store the scores, print the leaderboard"),
    ("leaderboard", "leaderboards.cli", "show, check (regression gate), export and import stored results"),
]


def _parser(selected: str | None) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="zerohoi",
        description="ZeroHOI Bench: physics-based human-object interaction tasks, baselines and metrics.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, module, help_text in SUBCOMMANDS:
        p = sub.add_parser(name, help=help_text, description=help_text)
        if name == selected:
            mod = importlib.import_module(module)
            register = getattr(mod, f"register_{name}", None) or mod.register
            register(p)
            p.set_defaults(_run=getattr(mod, f"run_{name}", None) or mod.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    names = {name for name, _, _ in SUBCOMMANDS}
    selected = next((a for a in argv if not a.startswith("-")), None)
    parser = _parser(selected if selected in names else None)
    args = parser.parse_args(argv)
    if not getattr(args, "command", None):
        parser.print_help()
        return 0
    try:
        return int(args._run(args) or 0)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except (ValueError, FileNotFoundError, KeyError) as exc:
        # Domain errors (MotionFormatError, TaskFormatError, ObjectMeshError, ...) are ValueErrors
        # whose messages already say what is wrong: one line, no traceback.
        print(f"zerohoi {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
