"""Symmetry-aware object rotations (the template metadata's ``symmetry`` dict, see templates.py).

A symmetric object's pose is only defined up to its symmetry group: an image cannot tell a box
from the same box turned half-way round. Three uses here:

- :func:`symmetric_angle`: the rotation error that ignores symmetric equivalents (degrees are
  then comparable across objects);
- :func:`canonicalize`: of all the equivalent rotations of a fitted pose, the one closest to a
  reference (the motion prior's intended pose), so that interpolating between milestones never
  spins the object through a symmetry it cannot show;
- :func:`geometric_rotations` and :func:`with_geometric`: the near-symmetries a shape has, found
  from its geometry (a declared table misses some: the guitar template maps onto itself under a
  half-turn about its neck to 1.5 mm, about the spacing of the surface samples). Candidates are
  the half- and quarter-turns about the local axes and the shape's principal axes (a user mesh
  comes in any frame), all about the local origin (the templates' bounding-box centre); one
  counts when the rotated surface samples lie, on average, within ``NEAR_SYMMETRY_REL`` of the
  shape's largest extent (or 2.5 sample spacings, if more) of the surface, and 99 % of them
  within four times that.
"""

from __future__ import annotations

import numpy as np

from zerohoi_env import rotations as rot

_AXIAL_STEPS = 360
NEAR_SYMMETRY_REL = 0.005
_SAMPLES = 60000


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


def surface_samples(vertices: np.ndarray, faces: np.ndarray, n: int, seed: int = 0) -> np.ndarray:
    """(n,3) points spread evenly (by area, seeded) over a triangle mesh's surface."""
    tri = np.asarray(vertices, np.float64)[np.asarray(faces, np.int64)]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    rng = np.random.default_rng(seed)
    face = rng.choice(len(area), size=n, p=area / area.sum())
    r1, r2 = np.sqrt(rng.random(n)), rng.random(n)
    t = tri[face]
    return (1 - r1)[:, None] * t[:, 0] + (r1 * (1 - r2))[:, None] * t[:, 1] + (r1 * r2)[:, None] * t[:, 2]


def _candidate_axes(points: np.ndarray) -> list[np.ndarray]:
    centred = points - points.mean(axis=0)
    _, vecs = np.linalg.eigh(centred.T @ centred)
    axes: list[np.ndarray] = []
    for a in list(np.eye(3)) + list(vecs.T):
        a = a / np.linalg.norm(a)
        if all(abs(float(a @ b)) < np.cos(np.deg2rad(10.0)) for b in axes):  # a principal axis near a local one is that one
            axes.append(a)
    return axes


def geometric_rotations(vertices: np.ndarray, faces: np.ndarray, rel_tol: float = NEAR_SYMMETRY_REL) -> list[np.ndarray]:
    """wxyz half- and quarter-turns about the local origin that map the surface onto itself
    (within the module docstring's tolerance), identity excluded, before closure."""
    from scipy.spatial import cKDTree

    vertices = np.asarray(vertices, np.float64)
    ref = surface_samples(vertices, faces, _SAMPLES)
    tree = cKDTree(ref)
    probe = ref[:: max(1, _SAMPLES // 3000)]
    size = float(np.ptp(vertices, axis=0).max())
    tri = vertices[np.asarray(faces, np.int64)]
    area = 0.5 * float(np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1).sum())
    tol = max(rel_tol * size, 2.5 * np.sqrt(area / _SAMPLES))
    found: list[np.ndarray] = []
    for axis in _candidate_axes(ref):
        for angle in (np.pi, np.pi / 2):
            q = rot.from_axis_angle(angle * axis)
            gap = tree.query(probe @ rot.to_matrix(q).T, distance_upper_bound=4.0 * tol)[0]  # inf beyond: a miss
            if gap.mean() < tol and np.quantile(gap, 0.99) < 4.0 * tol:
                found.append(q)
    return found


def _closed_group(quats: list[np.ndarray], limit: int = 48) -> list[np.ndarray]:
    """The finite rotation group the quaternions generate (identity first, w >= 0)."""
    group = [np.array([1.0, 0.0, 0.0, 0.0])]

    def known(q):
        return any(abs(abs(float(np.dot(q, g))) - 1.0) < 1e-6 for g in group)

    frontier = [rot.positive_w(rot.normalize(np.asarray(q, np.float64))) for q in quats]
    while frontier:
        q = frontier.pop()
        if known(q):
            continue
        group.append(q)
        if len(group) > limit:
            raise ValueError(f"the rotations generate more than {limit} elements: not a finite symmetry group")
        frontier += [rot.positive_w(rot.multiply(q, g)) for g in group] + [rot.positive_w(rot.multiply(g, q)) for g in group]
    return group


def with_geometric(symmetry: dict | None, vertices: np.ndarray, faces: np.ndarray) -> dict:
    """A symmetry dict (the template metadata's) with the near-symmetries the geometry shows
    added: discrete (or none) declarations gain the rotations :func:`geometric_rotations` finds,
    closed under composition; axial and spherical ones are returned as they are. The result
    records ``"found": "geometry"`` when it added anything."""
    symmetry = dict(symmetry or {"type": "none"})
    kind = symmetry.get("type", "none")
    if kind in ("axial", "spherical"):
        return symmetry
    declared = [np.asarray(q, np.float64) for q in symmetry.get("rotations") or [[1.0, 0.0, 0.0, 0.0]]]
    try:
        group = _closed_group(declared[1:] + geometric_rotations(vertices, faces))
    except ValueError:  # candidates from nearly parallel axes: keep the declaration
        return symmetry
    if len(group) <= len(declared):
        return symmetry
    out = dict(symmetry)
    out["type"] = "discrete"
    out["rotations"] = [[float(x) for x in q] for q in group]
    out["found"] = "geometry"
    out.pop("group", None)
    return out
