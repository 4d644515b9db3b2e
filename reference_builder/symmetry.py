"""Symmetry-aware object rotations (the template metadata's ``symmetry`` dict, see templates.py).

A symmetric object's pose is only defined up to its symmetry group: an image cannot tell a box
from the same box turned half-way round. Two uses here:

- :func:`symmetric_angle`: the rotation error that ignores symmetric equivalents (degrees are
  then comparable across objects);
- :func:`canonicalize`: of all the equivalent rotations of a fitted pose, the one closest to a
  reference (the motion prior's intended pose), so that interpolating between milestones never
  spins the object through a symmetry it cannot show.
"""

from __future__ import annotations

import numpy as np

from zerohoi_env import rotations as rot

_AXIAL_STEPS = 360


def _group(symmetry: dict | None) -> np.ndarray:
    rots = (symmetry or {}).get("rotations") or [[1.0, 0.0, 0.0, 0.0]]
    return rot.normalize(np.asarray(rots, dtype=np.float64))


def equivalents(q: np.ndarray, symmetry: dict | None) -> np.ndarray:
    """(K, G, 4): every frame's rotation composed with the group (axial: also 1-degree turns about
    the axis). Spherical objects are not enumerated (any rotation is equivalent)."""
    q = rot.normalize(np.asarray(q, dtype=np.float64))
    group = _group(symmetry)
    kind = (symmetry or {}).get("type", "none")
    if kind == "axial":
        axis = np.asarray(symmetry["axis"], dtype=np.float64)
        turns = rot.from_axis_angle(np.linspace(0, 2 * np.pi, _AXIAL_STEPS, endpoint=False)[:, None] * axis)
        group = rot.multiply(group[:, None], turns[None]).reshape(-1, 4)
    return rot.multiply(q[:, None], group[None])


def canonicalize(q: np.ndarray, reference: np.ndarray, symmetry: dict | None) -> np.ndarray:
    """Per frame, the equivalent of ``q`` (K,4) closest to ``reference`` (K,4)."""
    kind = (symmetry or {}).get("type", "none")
    reference = rot.normalize(np.asarray(reference, dtype=np.float64))
    if kind == "spherical":
        return reference.copy()
    if kind == "none":
        return rot.normalize(np.asarray(q, dtype=np.float64))
    cands = equivalents(q, symmetry)
    ang = rot.angle_between(cands, reference[:, None])
    best = cands[np.arange(len(cands)), np.argmin(ang, axis=1)]
    return rot.positive_w(best)


def symmetric_angle(a: np.ndarray, b: np.ndarray, symmetry: dict | None) -> np.ndarray:
    """(K,) rotation error in radians between ``a`` and ``b`` modulo the object's symmetry."""
    a = rot.normalize(np.asarray(a, dtype=np.float64))
    b = rot.normalize(np.asarray(b, dtype=np.float64))
    kind = (symmetry or {}).get("type", "none")
    if kind == "spherical":
        return np.zeros(len(a))
    group = _group(symmetry)
    if kind == "axial":
        axis = np.asarray(symmetry["axis"], dtype=np.float64)
        ua = rot.rotate(a, np.broadcast_to(axis, a.shape[:-1] + (3,)))
        ub = rot.rotate(rot.multiply(b[:, None], group[None]), np.broadcast_to(axis, (len(b), len(group), 3)))
        cos = np.clip(np.einsum("ki,kgi->kg", ua, ub), -1.0, 1.0)
        return np.arccos(cos).min(axis=1)
    return rot.angle_between(a[:, None], rot.multiply(b[:, None], group[None])).min(axis=1)
