"""Quaternion and rotation helpers, batched over leading axes.

Convention, stated once for the whole project: quaternions are **wxyz** (MuJoCo's order), unit
length, float64 in memory. scipy's ``Rotation`` is xyzw; convert only at that boundary with
:func:`to_scipy` / :func:`from_scipy`. A rotation ``q`` maps a vector of the child frame into the
parent frame: ``v_parent = rotate(q, v_child)``.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

_EPS = 1e-12


def identity(shape: tuple[int, ...] = ()) -> np.ndarray:
    """Identity quaternions of the given leading shape, (..., 4)."""
    q = np.zeros(tuple(shape) + (4,))
    q[..., 0] = 1.0
    return q


def normalize(q: np.ndarray) -> np.ndarray:
    q = np.asarray(q, dtype=np.float64)
    return q / np.maximum(np.linalg.norm(q, axis=-1, keepdims=True), _EPS)


def conjugate(q: np.ndarray) -> np.ndarray:
    q = np.asarray(q, dtype=np.float64)
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product ``a * b`` (apply ``b`` first, then ``a``)."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate vectors ``v`` (..., 3) by unit quaternions ``q`` (..., 4)."""
    q = np.asarray(q, dtype=np.float64)
    v = np.asarray(v, dtype=np.float64)
    w = q[..., :1]
    u = q[..., 1:]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def to_matrix(q: np.ndarray) -> np.ndarray:
    """Unit quaternions (..., 4) to rotation matrices (..., 3, 3)."""
    q = np.asarray(q, dtype=np.float64)
    w, x, y, z = np.moveaxis(q, -1, 0)
    m = np.stack(
        [
            1 - 2 * (y * y + z * z),
            2 * (x * y - w * z),
            2 * (x * z + w * y),
            2 * (x * y + w * z),
            1 - 2 * (x * x + z * z),
            2 * (y * z - w * x),
            2 * (x * z - w * y),
            2 * (y * z + w * x),
            1 - 2 * (x * x + y * y),
        ],
        axis=-1,
    )
    return m.reshape(q.shape[:-1] + (3, 3))


def from_matrix(m: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) to unit quaternions (..., 4) with w >= 0."""
    m = np.asarray(m, dtype=np.float64)
    flat = m.reshape(-1, 3, 3)
    q = from_scipy(Rotation.from_matrix(flat).as_quat())
    return positive_w(q).reshape(m.shape[:-2] + (4,))


def positive_w(q: np.ndarray) -> np.ndarray:
    """The same rotations with the hemisphere chosen so that w >= 0."""
    q = np.asarray(q, dtype=np.float64)
    return np.where(q[..., :1] < 0.0, -q, q)


def from_axis_angle(aa: np.ndarray) -> np.ndarray:
    """Axis-angle vectors (..., 3), angle = norm in radians, to quaternions (..., 4)."""
    aa = np.asarray(aa, dtype=np.float64)
    angle = np.linalg.norm(aa, axis=-1, keepdims=True)
    half = 0.5 * angle
    # sin(x/2)/x -> 1/2 near zero, from its Taylor series, to stay exact for tiny angles.
    k = np.where(angle > 1e-8, np.sin(half) / np.maximum(angle, _EPS), 0.5 - angle**2 / 48.0)
    return np.concatenate([np.cos(half), aa * k], axis=-1)


def to_axis_angle(q: np.ndarray) -> np.ndarray:
    """Unit quaternions (..., 4) to axis-angle vectors (..., 3), angle in [0, pi]."""
    q = positive_w(normalize(q))
    s = np.linalg.norm(q[..., 1:], axis=-1, keepdims=True)
    angle = 2.0 * np.arctan2(s, q[..., :1])
    k = np.where(s > 1e-8, angle / np.maximum(s, _EPS), 2.0)
    return q[..., 1:] * k


def angle_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Geodesic angle in radians, in [0, pi], between rotations ``a`` and ``b`` (..., 4).

    ``4 atan2(|a - b|, |a + b|)`` with ``b`` on ``a``'s hemisphere: exact to rounding at every
    angle, where ``2 arccos(|a . b|)`` loses half the digits near 0 (two equal rotations whose dot
    product rounds to 1 - 1e-16 came out 3e-8 rad apart)."""
    a, b = np.broadcast_arrays(normalize(a), normalize(b))
    b = np.where(np.sum(a * b, axis=-1, keepdims=True) < 0.0, -b, b)
    return 4.0 * np.arctan2(np.linalg.norm(a - b, axis=-1), np.linalg.norm(a + b, axis=-1))


def slerp(q0: np.ndarray, q1: np.ndarray, t: np.ndarray | float) -> np.ndarray:
    """Spherical interpolation from ``q0`` (t=0) to ``q1`` (t=1), shortest path, batched.

    ``t`` broadcasts against the leading axes of the quaternions (a trailing axis is added).
    """
    q0 = normalize(q0)
    q1 = normalize(q1)
    t = np.asarray(t, dtype=np.float64)[..., None]
    dot = np.sum(q0 * q1, axis=-1, keepdims=True)
    q1 = np.where(dot < 0.0, -q1, q1)
    dot = np.abs(dot)
    theta = np.arccos(np.clip(dot, -1.0, 1.0))
    sin_theta = np.sin(theta)
    near = sin_theta < 1e-6
    safe = np.where(near, 1.0, sin_theta)
    w0 = np.where(near, 1.0 - t, np.sin((1.0 - t) * theta) / safe)
    w1 = np.where(near, t, np.sin(t * theta) / safe)
    return normalize(w0 * q0 + w1 * q1)


def to_6d(q: np.ndarray) -> np.ndarray:
    """The continuous 6D representation (first two matrix columns, Zhou et al. 2019), (..., 6)."""
    m = to_matrix(q)
    return np.concatenate([m[..., :, 0], m[..., :, 1]], axis=-1)


def matrix_from_6d(d6: np.ndarray) -> np.ndarray:
    """Gram-Schmidt of the 6D representation back to rotation matrices (..., 3, 3)."""
    d6 = np.asarray(d6, dtype=np.float64)
    a1, a2 = d6[..., :3], d6[..., 3:]
    b1 = a1 / np.maximum(np.linalg.norm(a1, axis=-1, keepdims=True), _EPS)
    b2 = a2 - np.sum(b1 * a2, axis=-1, keepdims=True) * b1
    b2 = b2 / np.maximum(np.linalg.norm(b2, axis=-1, keepdims=True), _EPS)
    b3 = np.cross(b1, b2)
    return np.stack([b1, b2, b3], axis=-1)


def to_scipy(q: np.ndarray) -> Rotation:
    """wxyz quaternions to a scipy ``Rotation`` (which stores xyzw)."""
    q = np.asarray(q, dtype=np.float64)
    return Rotation.from_quat(np.roll(q.reshape(-1, 4), -1, axis=-1))


def from_scipy(r: Rotation | np.ndarray) -> np.ndarray:
    """A scipy ``Rotation`` (or an xyzw array) to wxyz quaternions."""
    xyzw = r.as_quat() if isinstance(r, Rotation) else np.asarray(r, dtype=np.float64)
    return np.roll(xyzw, 1, axis=-1)


def between_vectors(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotation taking direction ``a`` onto direction ``b`` (..., 3) -> (..., 4)."""
    a, b = np.broadcast_arrays(np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64))
    a = a / np.maximum(np.linalg.norm(a, axis=-1, keepdims=True), _EPS)
    b = b / np.maximum(np.linalg.norm(b, axis=-1, keepdims=True), _EPS)
    axis = np.cross(a, b)
    w = 1.0 + np.sum(a * b, axis=-1, keepdims=True)
    # Opposite vectors: rotate by pi about any axis orthogonal to a.
    ortho = np.cross(a, np.array([1.0, 0.0, 0.0]))
    ortho = np.where(np.linalg.norm(ortho, axis=-1, keepdims=True) < 1e-6, np.cross(a, [0.0, 1.0, 0.0]), ortho)
    opposite = w < 1e-9
    q = np.where(opposite, np.concatenate([np.zeros_like(w), ortho], axis=-1), np.concatenate([w, axis], axis=-1))
    return normalize(q)


def yaw(q: np.ndarray) -> np.ndarray:
    """Heading angle (radians) about world z of each rotation's x axis."""
    fwd = rotate(q, np.array([1.0, 0.0, 0.0]))
    return np.arctan2(fwd[..., 1], fwd[..., 0])


def twist_about_z(q: np.ndarray) -> np.ndarray:
    """The part of each rotation (..., 4) that turns about world z (swing-twist decomposition:
    ``q = swing * twist`` with the swing's axis horizontal); identity where ``q`` is a half-turn
    about a horizontal axis, which has no twist."""
    q = np.asarray(q, dtype=np.float64)
    t = np.zeros_like(q)
    t[..., 0], t[..., 3] = q[..., 0], q[..., 3]
    n = np.linalg.norm(t, axis=-1, keepdims=True)
    return np.where(n > 1e-12, t / np.maximum(n, 1e-12), identity(q.shape[:-1]))


def from_yaw(angle: np.ndarray | float) -> np.ndarray:
    """Rotations about world z by ``angle`` radians, (..., 4)."""
    angle = np.asarray(angle, dtype=np.float64)
    return np.stack([np.cos(angle / 2), np.zeros_like(angle), np.zeros_like(angle), np.sin(angle / 2)], axis=-1)


def relative(parent: np.ndarray, child: np.ndarray) -> np.ndarray:
    """Rotations (..., 4) of ``child`` expressed in ``parent``'s frame: ``conj(parent) * child``,
    renormalised (the local rotation of a body from its and its parent's global ones)."""
    return normalize(multiply(conjugate(parent), child))


def kabsch(src: np.ndarray, dst: np.ndarray, *, translate: bool = True, scale: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The similarity best mapping paired points ``src`` onto ``dst`` (Kabsch; Umeyama 1991 with scale).

    Minimises ``sum_i |s R src_i + t - dst_i|^2`` over rotations R (never a reflection), with
    ``t = 0`` when ``translate`` is False (directions rather than points) and ``s = 1`` when
    ``scale`` is False. Batched: ``src`` and ``dst`` are (..., N, 3) and broadcast together.

    Returns:
        ``(R, t, s)``: rotation matrices (..., 3, 3), translations (..., 3), scales (...).
    """
    src, dst = np.broadcast_arrays(np.asarray(src, dtype=np.float64), np.asarray(dst, dtype=np.float64))
    mu_s = src.mean(axis=-2) if translate else np.zeros(src.shape[:-2] + (3,))
    mu_d = dst.mean(axis=-2) if translate else np.zeros(dst.shape[:-2] + (3,))
    a, b = src - mu_s[..., None, :], dst - mu_d[..., None, :]
    u, sv, vt = np.linalg.svd(np.einsum("...ni,...nj->...ij", a, b))
    v, ut = np.swapaxes(vt, -1, -2), np.swapaxes(u, -1, -2)
    fix = np.ones(sv.shape)
    fix[..., 2] = np.where(np.linalg.det(v @ ut) < 0, -1.0, 1.0)
    r = v @ (fix[..., :, None] * ut)
    if scale:
        var = np.sum(a * a, axis=(-2, -1))
        s = np.where(var > 0, np.sum(sv * fix, axis=-1) / np.where(var > 0, var, 1.0), 1.0)
    else:
        s = np.ones(sv.shape[:-1])
    t = mu_d - s[..., None] * np.einsum("...ij,...j->...i", r, mu_s)
    return r, t, s
