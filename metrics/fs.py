"""Foot sliding (FS) and the floor estimate it uses, exactly as CHOIS computes them.

CHOIS (Li et al., 2024) scores foot sliding on the SMPL joints with two functions of its public
evaluation code, ``determine_floor_height_and_contacts`` and ``compute_foot_sliding_for_smpl``.
:func:`floor_height` and :func:`foot_sliding` reproduce them to float precision on the same joints,
with two deliberate differences that do not change any value: the caller's array is never
modified (CHOIS subtracts the floor in place), and a motion at another frame rate is first
resampled to 30 fps, because the CHOIS value is a per-frame sum at 30 fps.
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
    clustered with DBSCAN (eps 0.005 m, min_samples 3), and the floor is the smallest cluster
    median, DBSCAN's noise label (-1) counting as a cluster of its own (a CHOIS quirk: a few stray
    low static samples can set the floor). Without any static frame the floor is 0. The returned
    value is CHOIS's ``floor_height``, not its ``offset_floor_height`` (which its FS does not use).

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
    from sklearn.cluster import DBSCAN  # imported here: scikit-learn takes ~1 s to import

    labels = DBSCAN(eps=FLOOR_DBSCAN_EPS_M, min_samples=FLOOR_DBSCAN_MIN_SAMPLES).fit(pooled.reshape(-1, 1)).labels_
    return float(min(np.median(pooled[labels == label]) for label in np.unique(labels)))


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
    for joint, thresh in ((L_ANKLE, ANKLE_HEIGHT_THRESHOLD_M), (L_TOE, TOE_HEIGHT_THRESHOLD_M),
                          (R_ANKLE, ANKLE_HEIGHT_THRESHOLD_M), (R_TOE, TOE_HEIGHT_THRESHOLD_M)):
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
