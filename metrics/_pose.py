"""Object poses: validation and the map from world points into the object's frame.

A pose ``(object_pos (3,), object_rot (4,) wxyz)`` maps object-local points to the world as
``world = R(q) @ local + t``; its inverse, used to look world points up in object-frame data
(voxels, SDF grids, vertex trees), is ``local = R(q)^T @ (world - t)``.
"""

from __future__ import annotations

import numpy as np

from metrics._validate import finite_array
from zerohoi_env import rotations as rot


def to_object_frame(points: np.ndarray, object_pos: np.ndarray, object_rot: np.ndarray) -> np.ndarray:
    """World points (T, N, 3) into the object's frame of each frame: ``R(q)^T (p - t)``."""
    return np.einsum("tji,tnj->tni", rot.to_matrix(object_rot), points - object_pos[:, None, :])


def object_pose_arrays(object_pos, object_rot, num_frames: int) -> tuple[np.ndarray, np.ndarray]:
    """Validated object pose arrays (T, 3), (T, 4) for a motion of ``num_frames`` frames."""
    pos = finite_array(object_pos, "object_pos", (num_frames, 3))
    q = finite_array(object_rot, "object_rot", (num_frames, 4))
    norms = np.linalg.norm(q, axis=1)
    if np.any(np.abs(norms - 1.0) > 1e-3):
        raise ValueError(f"object_rot must hold unit wxyz quaternions (first bad frame {int(np.argmax(np.abs(norms - 1.0) > 1e-3))})")
    return pos, q / norms[:, None]
