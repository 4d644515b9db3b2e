"""File I/O of every zerohoi file: deterministic ``.npz`` members and atomic writes (the one copy).

Deterministic: the same arrays give the same bytes (sorted members, fixed zip timestamps, no
pickles), so content hashes of bundles and motions are stable. Atomic: a file or folder is
written beside its target and renamed over it, so a crash never leaves half a file behind.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import shutil
import tempfile
import zipfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

_ZIP_DATE = (1980, 1, 1, 0, 0, 0)


def write_npz_bytes(members: dict[str, np.ndarray]) -> bytes:
    """A deterministic ``.npz`` (zip of .npy, deflated, fixed timestamps, sorted members)."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for key in sorted(members):
            arr = np.asarray(members[key])
            arr = arr if arr.flags.c_contiguous else arr.copy()
            if arr.dtype == object:
                raise ValueError(f"{key}: object arrays are not allowed in zerohoi files")
            member = io.BytesIO()
            np.lib.format.write_array(member, arr, allow_pickle=False)
            info = zipfile.ZipInfo(key + ".npy", date_time=_ZIP_DATE)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            zf.writestr(info, member.getvalue())
    return buf.getvalue()


def read_npz_file(path: Path, error: type[Exception]) -> dict[str, np.ndarray]:
    """All members of an ``.npz`` file, never unpickling; defects raise ``error`` with a reason."""
    if not zipfile.is_zipfile(path):
        raise error(f"{path}: not an .npz file (not a zip archive, or truncated)")
    try:
        with np.load(path, allow_pickle=False) as data:
            out = {}
            for key in data.files:
                try:
                    out[key] = data[key]
                except ValueError as exc:
                    if "pickle" in str(exc).lower():
                        raise error(f"{path}: {key}: holds a pickled object; zerohoi never loads pickles") from None
                    raise error(f"{path}: {key}: unreadable array ({exc})") from None
            return out
    except (zipfile.BadZipFile, EOFError, OSError) as exc:
        raise error(f"{path}: corrupt or truncated .npz file ({exc})") from None


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temp file in the same folder and an atomic rename."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    """:func:`atomic_write_bytes` of UTF-8 text."""
    atomic_write_bytes(Path(path), text.encode("utf-8"))


def atomic_write_json(path: str | os.PathLike, data: Any) -> None:
    """``data`` as indented, key-sorted JSON with a final newline, written atomically."""
    atomic_write_text(path, json.dumps(data, indent=2, sort_keys=True) + "\n")


class OutputExistsError(ValueError):
    """An output path already holds something, and replacing it was not asked for (``--overwrite``)."""


def check_output(path: str | os.PathLike, overwrite: bool = False, flag: str = "--out", folder: bool = True) -> Path:
    """``path`` as a :class:`Path` once it is safe to write there; otherwise an error that says why.

    Nothing is lost without asking: an existing file, or a folder that is not empty, is refused
    unless ``overwrite`` (the writers then replace it atomically). A folder is never replaced by
    a file, even with ``overwrite``: that would delete everything in it for one output file.
    """
    p = Path(path)
    if p.is_dir():
        if not folder:
            raise OutputExistsError(f"{flag} {p}: is a folder; give a file path")
        if overwrite or not any(p.iterdir()):
            return p
        raise OutputExistsError(f"{flag} {p}: the folder exists and is not empty; pass --overwrite to replace it")
    if p.exists() or p.is_symlink():
        if overwrite:
            return p
        what = "is a file, not a folder" if folder else "the file exists"
        raise OutputExistsError(f"{flag} {p}: {what}; pass --overwrite to replace it")
    for parent in p.parents:
        if parent.exists():
            if not parent.is_dir():
                raise OutputExistsError(f"{flag} {p}: {parent} is a file, not a folder")
            if not os.access(parent, os.W_OK | os.X_OK):
                raise OutputExistsError(f"{flag} {p}: cannot write into {parent} (permission denied)")
            break
    return p


def _swap_in(staged: Path, path: Path) -> None:
    """Rename ``staged`` over ``path``; the old file or folder is moved aside first and removed
    only once the new one is in place, so one or the other is there at every moment."""
    old = None
    if path.exists() or path.is_symlink():
        old = path.with_name(f".{path.name}.old-{os.getpid()}")
        os.replace(path, old)
    try:
        os.replace(staged, path)
    except BaseException:
        if old is not None:
            os.replace(old, path)
        raise
    if old is not None:
        _remove(old)


@contextlib.contextmanager
def staged_folder(path: str | os.PathLike) -> Iterator[Path]:
    """A fresh folder beside ``path`` to write into; when the block ends without an error it
    replaces ``path`` (see :func:`_swap_in`), otherwise it is removed and ``path`` is untouched."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.", dir=path.parent))
    tmp.chmod(0o755)
    try:
        yield tmp
        _swap_in(tmp, path)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def atomic_write_folder(path: str | os.PathLike, files: dict[str, bytes]) -> Path:
    """Write ``files`` (relative path -> bytes) as the folder ``path``, atomically (whatever was
    at ``path``, file or folder, stays until the new folder is complete; see :func:`staged_folder`)."""
    path = Path(path)
    with staged_folder(path) as tmp:
        for rel, data in files.items():
            target = tmp / rel
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_bytes(data)
    return path


@contextlib.contextmanager
def set_aside(path: str | os.PathLike) -> Iterator[Path]:
    """Move whatever is at ``path`` to a hidden sibling for the block, so that a writer which needs
    the real path while it works can start afresh there: the old content is removed when the block
    ends without an error, and put back (the new, partial one removed) when it fails."""
    path = Path(path)
    aside = path.with_name(f".{path.name}.replaced-{os.getpid()}")
    moved = path.exists() or path.is_symlink()
    if moved:
        os.replace(path, aside)
    try:
        yield path
    except BaseException:
        if moved:
            _remove(path)
            os.replace(aside, path)
        raise
    if moved:
        _remove(aside)


def _remove(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path, ignore_errors=True)
    elif path.exists() or path.is_symlink():
        path.unlink()
