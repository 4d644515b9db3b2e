"""Input checks shared by the metric functions: clear ``ValueError``s that name the argument.

Every public metric validates its arrays here first, so a bad input fails with a message that
says which argument, which shape was expected and where the first bad value is, never with an
exception from deep inside numpy.
"""

from __future__ import annotations

import numpy as np

from zerohoi_env.skeleton import NUM_BODIES


def finite_array(value, name: str, shape: tuple[int | None, ...], min_frames: int = 1) -> np.ndarray:
    """``value`` as a float64 array of ``shape`` (``None`` = any size), finite, >= ``min_frames`` rows."""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a numeric array of shape {_fmt(shape)}: {exc}") from None
    if arr.ndim != len(shape) or any(s is not None and a != s for a, s in zip(arr.shape, shape)):
        raise ValueError(f"{name} must have shape {_fmt(shape)}, got {arr.shape}")
    if arr.ndim and arr.shape[0] < min_frames:
        raise ValueError(f"{name} needs at least {min_frames} frames, got {arr.shape[0]}")
    if not np.all(np.isfinite(arr)):
        bad = np.argwhere(~np.isfinite(arr))[0]
        raise ValueError(f"{name} contains NaN or inf (first at index {tuple(int(i) for i in bad)})")
    return arr


def joints_array(joints, name: str = "joints", min_frames: int = 2) -> np.ndarray:
    """(T, 24, 3) joint positions in metres, T >= ``min_frames``."""
    return finite_array(joints, name, (None, NUM_BODIES, 3), min_frames=min_frames)


def positive(value, name: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    if not np.isfinite(v) or v <= 0:
        raise ValueError(f"{name} must be a positive finite number, got {value!r}")
    return v


def _fmt(shape: tuple[int | None, ...]) -> str:
    names = iter("TNVK")
    return "(" + ", ".join(str(s) if s is not None else next(names, "n") for s in shape) + ")"
