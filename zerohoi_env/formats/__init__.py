"""Every file -> ``HOIMotion`` reader, in one place: 30 fps, z up, SMPL 24-joint order.

Motion files for the motion-prior stage (``zerohoi build --motion FILE``):

- :func:`load_bvh` (:mod:`.bvh`), :func:`load_amass` (:mod:`.amass`), :func:`load_humanml3d`
  (:mod:`.humanml3d`); :func:`load_motion_file` picks one by suffix.

Other methods' results (``zerohoi eval --method chois:DIR`` and friends):

- :func:`load_chois`: CHOIS's results folder (``res_npz_files/<set>/<seq>.npz`` with
  ``global_jpos``, and the per-sequence mesh folders that give the object's poses).
- :func:`load_hoidiff`: HOI-Diff ``results.npy`` (2024 release or head), read with a restricted
  unpickler.
- :func:`load_generic`: joints (T, 24|22, 3) with optional object poses, axis convention and fps
  given by the caller.

The results are joints-only; :func:`retarget_motion` (:mod:`.retarget`, the one joints-to-rotations
solver) adds skeleton rotations so that any of them can be tracked in the simulator. The axis
conventions, the frame rate and the floor rule are stated once, in :mod:`.common`. Imported
motions stay in the peer's frame; :func:`align_motion` (:mod:`.align`) puts one in a task's.
"""

from __future__ import annotations

from pathlib import Path

from zerohoi_env.formats.align import ALIGN_MODES, align_motion
from zerohoi_env.formats.amass import load_amass
from zerohoi_env.formats.bvh import load_bvh
from zerohoi_env.formats.chois import load_chois
from zerohoi_env.formats.common import MotionImportError
from zerohoi_env.formats.generic import load_generic
from zerohoi_env.formats.hoidiff import HOIDIFF_FPS, HOIDIFF_VERSIONS, load_hoidiff
from zerohoi_env.formats.humanml3d import load_humanml3d
from zerohoi_env.formats.retarget import RetargetConfig, retarget, retarget_motion
from zerohoi_env.formats.safe_pickle import UnsafePickleError
from zerohoi_env.motion import HOIMotion

MOTION_FORMATS = ("bvh", "amass", "humanml3d")
"""Formats of :func:`load_motion_file` (motion-prior input)."""


def guess_format(path: str | Path) -> str:
    """The motion format of a file from its suffix: ``.bvh``, ``.npz`` (AMASS), ``.npy`` (HumanML3D)."""
    suffix = Path(path).suffix.lower()
    if suffix == ".bvh":
        return "bvh"
    if suffix == ".npz":
        return "amass"
    if suffix == ".npy":
        return "humanml3d"
    raise MotionImportError(f"{path}: cannot tell the motion format from the suffix; give --motion-format {'|'.join(MOTION_FORMATS)}")


def load_motion_file(path: str | Path, fmt: str | None = None, scale: float | None = None) -> HOIMotion:
    """Import a motion file in ``fmt`` (guessed from the suffix when None); ``scale`` is BVH's."""
    path = Path(path)
    if not path.is_file():
        raise MotionImportError(f"--motion {path}: no such file")
    fmt = fmt or guess_format(path)
    if fmt == "bvh":
        return load_bvh(path, scale=scale)
    if fmt == "amass":
        return load_amass(path)
    if fmt == "humanml3d":
        return load_humanml3d(path)
    raise MotionImportError(f"unknown motion format {fmt!r}; choose {', '.join(MOTION_FORMATS)}")


__all__ = [
    "ALIGN_MODES",
    "HOIDIFF_FPS",
    "HOIDIFF_VERSIONS",
    "MOTION_FORMATS",
    "MotionImportError",
    "RetargetConfig",
    "UnsafePickleError",
    "align_motion",
    "guess_format",
    "load_amass",
    "load_bvh",
    "load_chois",
    "load_generic",
    "load_hoidiff",
    "load_humanml3d",
    "load_motion_file",
    "retarget",
    "retarget_motion",
]
