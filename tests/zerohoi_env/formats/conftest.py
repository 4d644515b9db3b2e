"""Shared fixtures: a known pose sequence made by our own skeleton, and an asymmetric object."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from zerohoi_env import rotations as rot
from zerohoi_env.skeleton import forward_kinematics, rest_pose


def known_motion(num_frames: int = 12, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Root (T, 3), local rotations (T, 24, 4) and FK joints (T, 24, 3) of a smooth random motion."""
    rng = np.random.default_rng(seed)
    root, _ = rest_pose(num_frames)
    t = np.linspace(0.0, 1.0, num_frames)[:, None, None]
    aa = rng.normal(0.0, 0.35, (1, 24, 3)) * (0.5 + t)
    local = rot.from_axis_angle(aa)
    root = root + np.linspace(0.0, 0.3, num_frames)[:, None] * np.array([1.0, 0.2, 0.0])
    joints, _ = forward_kinematics(root, local)
    return root, local, joints


def asymmetric_object() -> trimesh.Trimesh:
    """Two boxes, no rotational symmetry (so a registered pose is unique)."""
    a = trimesh.creation.box((0.30, 0.20, 0.10))
    b = trimesh.creation.box((0.10, 0.10, 0.20))
    b.apply_translation((0.10, 0.05, 0.10))
    return trimesh.util.concatenate([a, b])


def object_track(num_frames: int, seed: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Smoothly moving object poses: positions (T, 3) and wxyz rotations (T, 4)."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 1.0, num_frames)[:, None]
    pos = np.array([0.4, 0.0, 1.0]) + t * np.array([0.1, -0.2, 0.3])
    quat = rot.from_axis_angle(t * rng.normal(0.0, 0.8, 3))
    return pos, quat


@pytest.fixture
def known():
    return known_motion()
