"""Hand-built motions for the metrics tests (joint arrays with known foot and hand paths)."""

from __future__ import annotations

import numpy as np

from zerohoi_env.skeleton import L_ANKLE, L_TOE, R_ANKLE, R_TOE, rest_joints


def standing(num_frames: int) -> np.ndarray:
    """(T, 24, 3) the zero pose standing still at the origin."""
    return np.repeat(rest_joints()[None], num_frames, axis=0)


def set_foot(joints: np.ndarray, side: str, xy: np.ndarray, toe_z, ankle_z) -> None:
    """Place one foot's ankle and toe: xy (T, 2) path of the toe, the ankle 12 cm behind it."""
    toe, ankle = (L_TOE, L_ANKLE) if side == "L" else (R_TOE, R_ANKLE)
    joints[:, toe, :2] = xy
    joints[:, toe, 2] = toe_z
    joints[:, ankle, :2] = xy - np.array([0.12, 0.0])
    joints[:, ankle, 2] = ankle_z


def sliding_xy(num_frames: int, fps: float, speed_m_s: float, y: float) -> np.ndarray:
    """(T, 2) a straight path along +x at a constant speed."""
    t = np.arange(num_frames) / fps
    return np.stack([speed_m_s * t, np.full(num_frames, y)], axis=1)
