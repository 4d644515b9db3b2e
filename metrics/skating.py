"""Foot-skating ratio, as GMD (Karunratanakul et al., 2023) and HOI-Diff compute it.

Their ``calculate_skating_ratio``: the toes (joints 10, 11) are in ground contact between frames t
and t+1 when their height is below 0.05 m in both; such a frame skates when the toe's horizontal
speed and its 5-frame moving mean both exceed 0.5 m/s; the ratio is the share of the T-1 frame
pairs in which either foot skates. The moving mean is scipy's centred ``uniform_filter1d`` with
zero padding (``mode='constant'``), a quirk kept here: near the ends of the sequence the mean is
pulled down, so skating in the first and last two frame pairs is under-counted. GMD runs at a
fixed 20 fps on y-up data; here the speed uses the motion's own ``fps`` and heights are z above
the world floor (z = 0 unless ``floor_m`` says otherwise).
"""

from __future__ import annotations

import numpy as np
from scipy.ndimage import uniform_filter1d

from metrics._validate import joints_array, positive
from zerohoi_env.skeleton import L_TOE, R_TOE

SKATE_HEIGHT_M = 0.05
SKATE_SPEED_M_S = 0.5
SKATE_WINDOW_FRAMES = 5


def skating_frames(joints: np.ndarray, fps: float = 30.0, floor_m: float = 0.0) -> np.ndarray:
    """(T-1,) bool: frame pairs (t, t+1) in which either toe skates (see module docstring)."""
    joints = joints_array(joints)
    fps = positive(fps, "fps")
    feet = joints[:, [L_TOE, R_TOE]]  # (T, 2, 3)
    speed = np.linalg.norm(feet[1:, :, :2] - feet[:-1, :, :2], axis=-1) * fps  # (T-1, 2)
    speed_mean = uniform_filter1d(speed, size=SKATE_WINDOW_FRAMES, axis=0, mode="constant", origin=0)
    height = feet[:, :, 2] - float(floor_m)
    contact = (height[:-1] < SKATE_HEIGHT_M) & (height[1:] < SKATE_HEIGHT_M)
    skating = contact & (speed > SKATE_SPEED_M_S) & (speed_mean > SKATE_SPEED_M_S)
    return skating.any(axis=1)


def foot_skating_ratio(joints: np.ndarray, fps: float = 30.0, floor_m: float = 0.0) -> float:
    """Share (0..1) of the T-1 frame pairs in which either toe skates, GMD's definition."""
    return float(skating_frames(joints, fps, floor_m).mean())
