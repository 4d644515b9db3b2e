"""The ``zerohoi`` console script: a dispatcher that knows no package above the core.

Each package declares its subcommands as entry points of the group ``zerohoi.commands`` (in
``pyproject.toml``), each pointing at a :class:`Command` (its help line, ``register(parser)`` that
adds arguments without heavy imports, and ``run(args) -> int``). Only the chosen subcommand's
module is imported (``zerohoi --help`` imports the command modules, which import nothing heavy),
so the dispatcher stays fast whatever the packages below it import.
"""

from __future__ import annotations

import argparse
import os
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


class UsageError(Exception):
    """Bad arguments: argparse's complaint, raised instead of printed so that :func:`main` reports
    it in one line like every other error."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):
        raise UsageError(f"{message} (see '{self.prog} --help')")


def one_line(exc: BaseException) -> str:
    """An exception's message on one line (an OSError as 'PATH: reason', without errno)."""
    if isinstance(exc, OSError) and exc.strerror:
        text = f"{exc.filename}: {exc.strerror}" if exc.filename else exc.strerror
    elif isinstance(exc, KeyError) and exc.args:
        text = str(exc.args[0])
    else:
        text = str(exc) or type(exc).__name__
    return "; ".join(line.strip() for line in text.splitlines() if line.strip())


def _quiet_stdout() -> None:
    """Point stdout at /dev/null once its reader has gone, so that the interpreter's final flush
    does not raise a second BrokenPipeError."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):
        pass  # stdout is not a real file (captured in-process): nothing will flush it at exit


def _parser(available: dict[str, EntryPoint], selected: str | None) -> argparse.ArgumentParser:
    parser = _Parser(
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
            # The command modules import nothing heavy at module level, so listing every help line
            # costs ~0.1 s; one that cannot be loaded is still listed, with its package.
            try:
                help_text = ep.load().help if selected is None else None
            except Exception:  # noqa: BLE001 (a broken plug-in must not break the listing)
                help_text = f"(from {ep.module.split('.')[0]}; cannot be loaded)"
            sub.add_parser(name, help=help_text)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run one subcommand; every failure ends in one line on stderr and a non-zero status: 2 for
    bad arguments or input, 1 for anything unexpected (``ZEROHOI_TRACEBACK=1`` shows its traceback),
    141 (as a shell reports SIGPIPE) when the reader of stdout went away, as ``| head`` does."""
    argv = list(sys.argv[1:] if argv is None else argv)
    available = commands()
    selected = next((a for a in argv if not a.startswith("-")), None)
    name = selected if selected in available else None
    try:
        parser = _parser(available, name)
        args = parser.parse_args(argv)
        if not getattr(args, "command", None):
            parser.print_help()
            return 0
        status = int(args._run(args) or 0)
        sys.stdout.flush()
        return status
    except SystemExit as exc:  # --help, --version: argparse has printed what was asked
        return exc.code if isinstance(exc.code, int) else 0
    except BrokenPipeError:
        _quiet_stdout()
        return 141
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except UsageError as exc:
        print(f"zerohoi{' ' + name if name else ''}: error: {exc}", file=sys.stderr)
        return 2
    except (ValueError, OSError, KeyError) as exc:
        # Domain errors (MotionFormatError, TaskFormatError, ObjectMeshError, ...) are ValueErrors
        # whose messages already say what is wrong; OSErrors name the path and the reason.
        print(f"zerohoi {name}: error: {one_line(exc)}", file=sys.stderr)
        return 2
    except Exception as exc:
        if os.environ.get("ZEROHOI_TRACEBACK"):
            raise
        print(
            f"zerohoi {name}: internal error: {type(exc).__name__}: {one_line(exc)} (ZEROHOI_TRACEBACK=1 shows where)",
            file=sys.stderr,
        )
        return 1


if __name__ == "__main__":
    sys.exit(main())
