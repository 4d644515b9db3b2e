"""Importers: other methods' result files to ``HOIMotion`` at 30 fps, z up, SMPL 24-joint order.

- :func:`load_chois`: CHOIS ``<seq>.npz`` (``global_jpos``) plus its per-frame object meshes.
- :func:`load_hoidiff`: HOI-Diff ``results.npy``, read with a restricted unpickler.
- :func:`load_generic`: joints (T, 24|22, 3) with optional object poses, axis convention and fps
  given by the caller.

The motions are joints-only; :func:`baselines.retarget.retarget_motion` adds skeleton rotations
so that any of them can be tracked in the simulator as a reference.
"""

from baselines.importers.chois import load_chois
from baselines.importers.generic import load_generic
from baselines.importers.hoidiff import HOIDIFF_FPS, load_hoidiff
from baselines.importers.safe_pickle import UnsafePickleError

__all__ = ["HOIDIFF_FPS", "UnsafePickleError", "load_chois", "load_generic", "load_hoidiff"]
