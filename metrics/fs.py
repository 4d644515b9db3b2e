"""Foot sliding (FS) and the floor estimate it uses, exactly as CHOIS computes them.

CHOIS (Li et al., 2024) scores foot sliding on the SMPL joints with two functions of its public
evaluation code, ``determine_floor_height_and_contacts`` and ``compute_foot_sliding_for_smpl``.
:func:`floor_height` and :func:`foot_sliding` reproduce them to float precision on the same joints,
with two deliberate differences that do not change any value: the caller's array is never
modified (CHOIS subtracts the floor in place), and a motion at another frame rate is first
resampled to 30 fps, because the CHOIS value is a per-frame sum at 30 fps. The DBSCAN clustering
of the floor estimate is computed by an exact 1-D equivalent (:func:`dbscan_labels_1d`, the same
labels as scikit-learn's DBSCAN): when every static toe height lies in one neighbourhood,
DBSCAN's neighbour lists grow with the square of the motion's length, a sort does not.
"""

from __future__ import annotations

import numpy as np

from metrics._validate import joints_array, positive
from zerohoi_env.motion import HOIMotion
from zerohoi_env.skeleton import L_ANKLE, L_TOE, R_ANKLE, R_TOE

FS_FPS = 30.0
"""Frame rate at which FS is defined (CHOIS evaluates its 30 fps sequences)."""
FLOOR_STATIC_SPEED_M_PER_FRAME = 0.005
FLOOR_DBSCAN_EPS_M = 0.005
FLOOR_DBSCAN_MIN_SAMPLES = 3
ANKLE_HEIGHT_THRESHOLD_M = 0.08
TOE_HEIGHT_THRESHOLD_M = 0.04


def resample_joints(joints: np.ndarray, fps: float, target_fps: float = FS_FPS) -> np.ndarray:
    """Joints (T, 24, 3) at ``fps`` resampled to ``target_fps`` with :meth:`HOIMotion.resample`.

    Linear interpolation, not the cubic default: a spline rings around a foot plant and would
    add sliding that the motion does not have.
    """
    if fps == target_fps:
        return joints
    return HOIMotion(fps=fps, joints=joints).resample(target_fps, "linear").joints


def floor_height(joints: np.ndarray) -> float:
    """Floor height (z, metres) estimated from the toes, CHOIS's ``determine_floor_height_and_contacts``.

    The per-frame speed of each toe (joints 10, 11) is the norm of its 3D displacement to the next
    frame, the last frame repeating the previous speed. Frames where a toe moves less than
    0.005 m per frame are static; the heights of both toes over their static frames are pooled and
    clustered with DBSCAN (eps 0.005 m, min_samples 3, :func:`dbscan_labels_1d`), and the floor is
    the smallest cluster median, DBSCAN's noise label (-1) counting as a cluster of its own (a
    CHOIS quirk: a few stray low static samples can set the floor). Without any static frame the
    floor is 0. The returned value is CHOIS's ``floor_height``, not its ``offset_floor_height``
    (which its FS does not use).

    Args:
        joints: (T, 24, 3) SMPL-order joint positions, metres, z up, T >= 2. Expected at 30 fps,
            since the static threshold is per frame (:func:`foot_sliding` resamples first).
    """
    joints = joints_array(joints)
    return _floor_height(joints)


def _floor_height(joints: np.ndarray) -> float:
    heights, speeds = [], []
    for toe in (L_TOE, R_TOE):
        seq = joints[:, toe]
        speed = np.linalg.norm(seq[1:] - seq[:-1], axis=1)
        speeds.append(np.append(speed, speed[-1]))
        heights.append(seq[:, 2])
    static = [h[s < FLOOR_STATIC_SPEED_M_PER_FRAME] for h, s in zip(heights, speeds)]
    pooled = np.concatenate(static)
    if pooled.shape[0] == 0:
        return 0.0
    return lowest_group_median(pooled, dbscan_labels_1d(pooled))


def dbscan_labels_1d(values: np.ndarray, eps: float = FLOOR_DBSCAN_EPS_M, min_samples: int = FLOOR_DBSCAN_MIN_SAMPLES) -> np.ndarray:
    """(n,) DBSCAN labels of 1-D values (metres), those of scikit-learn's ``DBSCAN(eps, min_samples)``.

    Two values are neighbours when ``|a - b| <= eps`` as computed in float64, scikit-learn's
    KD-tree test, which it uses from 12 samples on (below that, its brute-force distance
    ``sqrt(a^2 - 2ab + b^2)`` can put a gap equal to eps to within rounding, ~1e-16 m at toe
    heights, on the other side). A value is core when at least ``min_samples`` values, itself
    included, are its neighbours; a cluster is a chain of neighbouring core values, and a
    non-core neighbour of a core value (a border value) joins that core's cluster; the rest is
    noise, -1. Labels are numbered as scikit-learn does, in the order of each cluster's first
    core value in ``values``, and a border value next to two clusters joins the one numbered
    first (the one scikit-learn's search reaches first; with min_samples <= 3 no value can be
    one, it would be core). On sorted values each of these is a window or a run, hence
    O(n log n) time and O(n) memory.
    """
    x = np.asarray(values, dtype=np.float64).ravel()
    labels = np.full(x.size, -1, dtype=np.intp)
    order = np.argsort(x, kind="stable")
    s = x[order]
    first, last = _neighbour_windows(s, eps)
    core = np.flatnonzero(last - first >= min_samples)  # sorted positions of the core values
    if core.size == 0:
        return labels
    # Along the sorted axis a core value's core neighbours are contiguous, so a cluster is a run
    # of cores with no gap above eps.
    run = np.cumsum(np.r_[True, s[core[1:]] - s[core[:-1]] > eps]) - 1
    num_runs = run[-1] + 1
    first_index = np.full(num_runs, x.size)
    np.minimum.at(first_index, run, order[core])
    rank = np.empty(num_runs, dtype=np.intp)
    rank[np.argsort(first_index)] = np.arange(num_runs)
    sorted_labels = np.full(x.size, -1, dtype=np.intp)
    sorted_labels[core] = rank[run]
    # A non-core value can only join the nearest core below or above it: cores on one side that
    # are within eps of it are within eps of each other, hence in one cluster.
    rest = np.setdiff1d(np.arange(x.size), core, assume_unique=True)
    k = np.searchsorted(core, rest)  # core[k - 1] < rest < core[k], where those exist
    below, above = core[np.maximum(k - 1, 0)], core[np.minimum(k, core.size - 1)]
    unset = np.iinfo(np.intp).max
    from_below = np.where((k > 0) & (s[rest] - s[below] <= eps), sorted_labels[below], unset)
    from_above = np.where((k < core.size) & (s[above] - s[rest] <= eps), sorted_labels[above], unset)
    joined = np.minimum(from_below, from_above)
    sorted_labels[rest] = np.where(joined == unset, -1, joined)
    labels[order] = sorted_labels
    return labels


def _neighbour_windows(s: np.ndarray, eps: float) -> tuple[np.ndarray, np.ndarray]:
    """For sorted values ``s``, the window ``first[i]:last[i]`` of those with ``|s[j] - s[i]| <= eps``.

    The windows are found by a bisection on that very test, not by ``searchsorted(s, s +- eps)``:
    rounding ``s[i] - eps`` differs from rounding ``s[i] - s[j]`` where a gap is eps to the last
    bit, and scikit-learn rounds the difference.
    """
    idx = np.arange(s.size)
    lo, hi = np.zeros_like(idx), idx.copy()  # first lies in lo..hi
    while np.any(lo < hi):
        mid = (lo + hi) // 2
        near = s - s[mid] <= eps
        lo, hi = np.where(near, lo, mid + 1), np.where(near, mid, hi)
    first = lo
    lo, hi = idx.copy(), np.full_like(idx, s.size - 1)  # the last neighbour lies in lo..hi
    while np.any(lo < hi):
        mid = (lo + hi + 1) // 2
        near = s[mid] - s <= eps
        lo, hi = np.where(near, mid, lo), np.where(near, hi, mid - 1)
    return first, lo + 1


def lowest_group_median(values: np.ndarray, labels: np.ndarray) -> float:
    """The smallest of ``np.median(values[labels == label])`` over the labels present, noise
    (-1) counting as one group (CHOIS's rule), with one sort instead of a pass per label."""
    order = np.lexsort((values, labels))
    v, lab = values[order], labels[order]
    start = np.flatnonzero(np.r_[True, lab[1:] != lab[:-1]])
    end = np.r_[start[1:], v.size]
    # np.median's value: the middle element, or the mean of the two middle ones.
    return float(np.min((v[(start + end - 1) // 2] + v[(start + end) // 2]) / 2.0))


def sliding_per_joint(joints: np.ndarray, floor_m: float) -> dict[int, float]:
    """CHOIS sliding value of each foot joint (7, 8 ankles; 10, 11 toes) above a given floor.

    For each joint with threshold H (0.08 m ankles, 0.04 m toes) and each t in 0..T-2: d_t is
    the horizontal (xy) distance between frames t and t+1 and h_t the height above the floor at
    frame t; the value is ``sum(|d_t * (2 - 2**(h_t / H))| for h_t < H) / T * 1000`` (divided by T,
    not T - 1, as CHOIS does). Joints must already be at 30 fps.
    """
    joints = joints_array(joints)
    heights = joints[:, :, 2] - float(floor_m)
    out = {}
    for joint, thresh in (
        (L_ANKLE, ANKLE_HEIGHT_THRESHOLD_M),
        (L_TOE, TOE_HEIGHT_THRESHOLD_M),
        (R_ANKLE, ANKLE_HEIGHT_THRESHOLD_M),
        (R_TOE, TOE_HEIGHT_THRESHOLD_M),
    ):
        xy = joints[:, joint, :2]
        disp = np.linalg.norm(xy[1:] - xy[:-1], axis=1)
        h = heights[:-1, joint]
        stats = np.abs(disp * (2.0 - 2.0 ** (h / thresh)))[h < thresh]
        out[joint] = float(np.sum(stats) / joints.shape[0] * 1000.0)
    return out


def foot_sliding(joints: np.ndarray, fps: float = FS_FPS) -> float:
    """FS, CHOIS's ``compute_foot_sliding_for_smpl`` on its own floor estimate (unit: see below).

    The motion is first resampled linearly to 30 fps when ``fps`` differs. The floor is
    :func:`floor_height`; FS is the mean of :func:`sliding_per_joint` over the two ankles and two
    toes. Its unit is CHOIS's: height-weighted horizontal displacement in millimetres per frame
    at 30 fps. A joint that slides at v m/s at floor height (weight 1) contributes
    ``1000 v / 30`` times the fraction of frame pairs it slides in, and FS averages the four
    joints. The input array is never modified.

    Args:
        joints: (T, 24, 3) SMPL-order joint positions, metres, z up, T >= 2.
        fps: frame rate of ``joints``.
    """
    joints = joints_array(joints)
    fps = positive(fps, "fps")
    joints = resample_joints(joints, fps)
    per_joint = sliding_per_joint(joints, _floor_height(joints))
    return float(sum(per_joint.values()) / 4.0)
