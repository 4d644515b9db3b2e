"""A walking centre of mass that the feet can carry: ZMP preview control on the cart-table model.

A kinematic walk whose pelvis follows the mean of the feet surges forward while a foot swings and
stalls in double support. On the built-in UmbrellaWalk (0.9 m/s, 0.55 s steps) that made the body's
centre of mass accelerate by +-6 to 8 m/s^2 every step, which puts the zero-moment point (the point
of the floor through which the ground reaction must pass) 0.5-0.9 m away from the stance foot: no
ground reaction can carry such a walk, and the simulated body stumbled through it.

This module plans the horizontal centre of mass from the footsteps instead, as biped walking
controllers do (Kajita et al., "Biped walking pattern generation by using preview control of
zero-moment point", ICRA 2003). The body is a cart on a table at the constant height ``z``: its
zero-moment point is ``p = c - (z / g) c''``. The reference ZMP lies under the stance foot in single
support and moves linearly to the next one in double support; the centre of mass minimises

    sum_t |p_t - p_ref_t|^2 + JERK_WEIGHT_S6 * sum_t |c'''_t|^2,

starting and ending at rest over its first and last reference ZMP. That is the cost of Kajita's
preview controller; here it is solved over the whole clip at once (one dense least-squares
problem: a 30 s clip has 900 unknowns per axis), which is what a preview controller with an
unlimited preview converges to.
"""

from __future__ import annotations

import numpy as np

GRAVITY_M_S2 = 9.81
JERK_WEIGHT_S6 = 1e-6
"""Weight of the squared jerk against the squared ZMP error (s^6): enough to make the path
smooth between the 30 fps samples, far too small to pull the ZMP off the feet (tested below 1 mm)."""
REST_WEIGHT = 1e6
"""Weight of the rows that hold the first and last three samples at their ZMP (at rest)."""


def zmp_reference(times: np.ndarray, foot_xy: np.ndarray, support: np.ndarray) -> np.ndarray:
    """(T, 2) reference ZMP, metres: under the stance foot in single support (``support`` +1 left
    stance, -1 right stance), linear in time from one stance foot to the next in double support
    (0), and from / to the midpoint of the feet before the first and after the last step.

    Args:
        times: (T,) seconds, increasing.
        foot_xy: (T, 2, 2) the horizontal position of each foot's centre of pressure (left, right).
        support: (T,) +1, -1 or 0 per frame.
    """
    times = np.asarray(times, dtype=np.float64)
    support = np.asarray(support)
    keys_t, keys_p = [times[0]], [foot_xy[0].mean(axis=0)]
    single = np.flatnonzero(support != 0)
    if single.size:
        # Runs of frames with the same stance foot.
        breaks = np.flatnonzero((np.diff(single) > 1) | (np.diff(support[single]) != 0)) + 1
        for run in np.split(single, breaks):
            stance = 0 if support[run[0]] > 0 else 1
            for k in (run[0], run[-1]):
                keys_t.append(times[k])
                keys_p.append(foot_xy[k, stance])
    keys_t.append(times[-1])
    keys_p.append(foot_xy[-1].mean(axis=0))
    keys_t, keys_p = np.array(keys_t), np.array(keys_p)
    return np.stack([np.interp(times, keys_t, keys_p[:, i]) for i in range(2)], axis=1)


def com_from_zmp(times: np.ndarray, zmp: np.ndarray, height_m: float) -> np.ndarray:
    """(T, D) the horizontal centre-of-mass path whose cart-table ZMP follows ``zmp`` (T, D) at
    the constant height ``height_m`` (module docstring), at rest at both ends. Needs T >= 6 frames
    at a uniform step."""
    times = np.asarray(times, dtype=np.float64)
    zmp = np.asarray(zmp, dtype=np.float64)
    num = len(times)
    if num < 6:
        raise ValueError(f"times: expected at least 6 frames, got {num}")
    dt = float(times[1] - times[0])
    if not np.allclose(np.diff(times), dt, rtol=1e-6, atol=1e-9):
        raise ValueError("times: expected a uniform step")
    eye = np.eye(num)
    # Second and third differences (interior rows), the ZMP rows hold c'' by central differences.
    d2 = (eye[:-2] - 2 * eye[1:-1] + eye[2:]) / dt**2
    d3 = (-eye[:-3] + 3 * eye[1:-2] - 3 * eye[2:-1] + eye[3:]) / dt**3
    zmp_rows = eye[1:-1] - (height_m / GRAVITY_M_S2) * d2
    rest = np.concatenate([eye[:3], eye[-3:]])
    a = np.concatenate([zmp_rows, np.sqrt(JERK_WEIGHT_S6) * d3, REST_WEIGHT * rest])
    b = np.concatenate(
        [zmp[1:-1], np.zeros((num - 3, zmp.shape[1])), REST_WEIGHT * np.concatenate([np.repeat(zmp[:1], 3, 0), np.repeat(zmp[-1:], 3, 0)])]
    )
    return np.linalg.lstsq(a, b, rcond=None)[0]


def cart_table_zmp(times: np.ndarray, com: np.ndarray, height_m: float) -> np.ndarray:
    """(T, D) the cart-table ZMP ``c - (z / g) c''`` of a path ``com`` (T, D) (second differences
    by ``np.gradient``)."""
    acc = np.gradient(np.gradient(com, times, axis=0), times, axis=0)
    return com - (height_m / GRAVITY_M_S2) * acc
