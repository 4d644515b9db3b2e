"""Where task bundles are found, and their headers: the search path, the registered names and
``task.json`` read without loading motions or meshes. Kept apart from :mod:`zerohoi_env.tasks` so
that listing and registering tasks stays cheap (no trimesh import)."""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

SCHEMA_VERSION = 1
"""Version of the bundle layout (``task.json``'s ``schema_version``)."""
TASK_PATH_ENV = "ZEROHOI_TASK_PATH"
REFERENCE_FPS = 30.0
"""Frame rate of every task reference (importers resample to it)."""


class TaskFormatError(ValueError):
    """A task bundle is missing a file or holds invalid content; the message says which."""


@dataclass(frozen=True)
class TaskHeader:
    """A bundle's ``task.json``, read and checked without loading its motions and meshes (cheap:
    for listings, registration and job planning)."""

    path: Path
    name: str
    prompt: str
    object_category: str
    fps: float
    num_frames: int
    raw: dict[str, Any]

    @classmethod
    def read(cls, path: str | os.PathLike) -> TaskHeader:
        """The header of the bundle folder ``path``; a ``TaskFormatError`` names what is wrong."""
        path = Path(path)
        task_file = path / "task.json"
        try:
            meta = json.loads(task_file.read_text())
        except FileNotFoundError:
            raise TaskFormatError(f"{task_file}: missing") from None
        except (OSError, UnicodeDecodeError) as exc:
            raise TaskFormatError(f"{task_file}: unreadable ({exc})") from None
        except json.JSONDecodeError as exc:
            raise TaskFormatError(f"{task_file}: invalid JSON ({exc})") from None
        if not isinstance(meta, dict):
            raise TaskFormatError(f"{task_file}: expected a JSON object")
        if meta.get("schema_version") != SCHEMA_VERSION:
            raise TaskFormatError(
                f"{task_file}: schema_version: unknown version {meta.get('schema_version')!r} (this zerohoi reads {SCHEMA_VERSION})"
            )
        missing = [k for k in ("name", "prompt", "object", "contact", "separate", "hand_contact", "milestone_frames") if k not in meta]
        if missing:
            raise TaskFormatError(f"{task_file}: missing keys {missing}")
        obj = meta["object"] if isinstance(meta["object"], dict) else {}
        try:
            fps, num_frames = float(meta.get("fps", REFERENCE_FPS)), int(meta.get("num_frames", 0))
        except (TypeError, ValueError):
            raise TaskFormatError(f"{task_file}: fps and num_frames must be numbers") from None
        return cls(
            path=path,
            name=str(meta["name"]),
            prompt=str(meta["prompt"]),
            object_category=str(obj.get("category", "unknown")),
            fps=fps,
            num_frames=num_frames,
            raw=meta,
        )


def builtin_tasks_dir() -> Path:
    return Path(__file__).parent / "data" / "tasks"


def task_search_path() -> list[Path]:
    """The built-in folder, then each folder of ``ZEROHOI_TASK_PATH``."""
    extra = [Path(p) for p in os.environ.get(TASK_PATH_ENV, "").split(os.pathsep) if p]
    return [builtin_tasks_dir()] + extra


def list_tasks() -> dict[str, Path]:
    """Registered task names (folder names) and their folders; earlier search-path entries win."""
    found: dict[str, Path] = {}
    for root in task_search_path():
        if not root.is_dir():
            continue
        for folder in sorted(root.iterdir()):
            if (folder / "task.json").is_file() and not folder.name.startswith("."):
                found.setdefault(folder.name, folder)
    return found


def find_task(path_or_name: str | os.PathLike) -> Path:
    """The folder of a bundle given as a path or a registered name."""
    path = Path(path_or_name)
    if (path / "task.json").is_file():
        return path
    tasks = list_tasks()
    if str(path_or_name) in tasks:
        return tasks[str(path_or_name)]
    known = ", ".join(sorted(tasks)) or "none"
    raise TaskFormatError(
        f"no task bundle {str(path_or_name)!r}: not a folder with task.json, nor a registered name (known: {known}; "
        f"add folders to {TASK_PATH_ENV})"
    )
