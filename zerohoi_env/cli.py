"""The ``zerohoi`` console script: a dispatcher that knows no package above the core.

Each package declares its subcommands as entry points of the group ``zerohoi.commands`` (in
``pyproject.toml``), each pointing at a :class:`Command` (its help line, ``register(parser)`` that
adds arguments without heavy imports, and ``run(args) -> int``). Only the chosen subcommand's
module is imported, so ``zerohoi --help`` stays fast whatever the packages below it import.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from dataclasses import dataclass
from importlib.metadata import EntryPoint, entry_points

GROUP = "zerohoi.commands"


@dataclass(frozen=True)
class Command:
    """One ``zerohoi`` subcommand."""

    help: str
    register: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace], int]


def commands() -> dict[str, EntryPoint]:
    """The declared subcommands, by name (sorted)."""
    return {ep.name: ep for ep in sorted(entry_points(group=GROUP), key=lambda ep: ep.name)}


def _parser(available: dict[str, EntryPoint], selected: str | None) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="zerohoi",
        description="ZeroHOI Bench: physics-based human-object interaction tasks, baselines and metrics. "
        "'zerohoi COMMAND --help' describes a command.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, ep in available.items():
        if name == selected:
            command: Command = ep.load()
            p = sub.add_parser(name, help=command.help, description=command.help)
            command.register(p)
            p.set_defaults(_run=command.run)
        else:
            sub.add_parser(name, help=f"(from {ep.module.split('.')[0]})")
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    available = commands()
    selected = next((a for a in argv if not a.startswith("-")), None)
    parser = _parser(available, selected if selected in available else None)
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
