"""A restricted unpickler for ``.npy`` files that hold pickled Python objects (HOI-Diff's results).

``np.load(allow_pickle=True)`` runs arbitrary code from the file. This reader admits only what a
results dict is made of: numpy arrays (``ndarray``, ``dtype`` and the ``_reconstruct`` of numpy 1.x,
``numpy.core.multiarray``, and 2.x, ``numpy._core.multiarray``), numpy scalars, and the builtin
containers, strings and numbers that pickle encodes without naming a global. Any other global
(``os.system``, a class of some package ...) raises :class:`UnsafePickleError` naming it.
"""

from __future__ import annotations

import importlib
import io
import os
import pickle
from pathlib import Path

import numpy as np


class UnsafePickleError(ValueError):
    """A pickle names a global that is not on the allow-list; the message names it."""


_NUMPY_CORE = "numpy._core" if importlib.util.find_spec("numpy._core") else "numpy.core"
ALLOWED_GLOBALS: dict[tuple[str, str], tuple[str, str]] = {
    ("numpy.core.multiarray", "_reconstruct"): (f"{_NUMPY_CORE}.multiarray", "_reconstruct"),
    ("numpy._core.multiarray", "_reconstruct"): (f"{_NUMPY_CORE}.multiarray", "_reconstruct"),
    ("numpy.core.multiarray", "scalar"): (f"{_NUMPY_CORE}.multiarray", "scalar"),
    ("numpy._core.multiarray", "scalar"): (f"{_NUMPY_CORE}.multiarray", "scalar"),
    ("numpy", "ndarray"): ("numpy", "ndarray"),
    ("numpy", "dtype"): ("numpy", "dtype"),
    # Protocol-2 pickles of numpy 1.x encode array bytes as ``_codecs.encode(text, "latin1")``.
    ("_codecs", "encode"): ("_codecs", "encode"),
}
"""(module, name) a pickle may name -> where this numpy keeps it."""


class RestrictedUnpickler(pickle.Unpickler):
    def find_class(self, module: str, name: str):
        target = ALLOWED_GLOBALS.get((module, name))
        if target is None:
            raise UnsafePickleError(
                f"refusing to unpickle {module}.{name}: only numpy arrays, dicts, lists, strings and numbers are allowed"
            )
        return getattr(importlib.import_module(target[0]), target[1])


def restricted_loads(data: bytes):
    """Unpickle ``data`` admitting only the allow-listed globals."""
    try:
        return RestrictedUnpickler(io.BytesIO(data)).load()
    except UnsafePickleError:
        raise
    except (pickle.UnpicklingError, EOFError, TypeError, ValueError, AttributeError) as exc:
        raise UnsafePickleError(f"corrupt or unsupported pickle ({type(exc).__name__}: {exc})") from None


def load_pickled_npy(path: str | os.PathLike):
    """The object stored in a ``.npy`` written by ``np.save(path, obj)`` (an object array),
    unpickled with :class:`RestrictedUnpickler`; a 0-d array gives back the object itself."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such file")
    with open(path, "rb") as fh:
        try:
            version = np.lib.format.read_magic(fh)
            header = {
                (1, 0): np.lib.format.read_array_header_1_0,
                (2, 0): np.lib.format.read_array_header_2_0,
            }.get(version)
            if header is None:
                raise ValueError(f"unsupported .npy version {version}")
            _, _, dtype = header(fh)
        except ValueError as exc:
            raise ValueError(f"{path}: not a .npy file ({exc})") from None
        if not dtype.hasobject:
            raise ValueError(f"{path}: holds a plain {dtype} array, not a pickled results dict")
        obj = restricted_loads(fh.read())
    if isinstance(obj, np.ndarray) and obj.dtype == object and obj.shape == ():
        return obj.item()
    return obj
