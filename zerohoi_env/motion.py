"""``HOIMotion``: what happened, frame by frame (a human, optionally an object), and its file format.

Everything that moves between the packages as "a motion" is an ``HOIMotion``: a kinematic
reference, a simulated rollout, an imported CHOIS or HOI-Diff result. The metrics never care where
it came from.

File format: one ``.npz`` (a zip of ``.npy`` members, no pickles) with ``schema_version``, ``fps``,
the arrays as float32, and ``meta`` as a JSON string. It is written atomically (temp file + rename)
and deterministically (fixed zip timestamps), so saving the same motion twice gives identical bytes.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from zerohoi_env import rotations as rot
from zerohoi_env.hands import NUM_FINGER_JOINTS, relaxed_hand_rot
from zerohoi_env.io import atomic_write_bytes, read_npz_file, write_npz_bytes
from zerohoi_env.skeleton import NUM_BODIES, forward_kinematics

SCHEMA_VERSION = 1
UNIT_QUAT_TOLERANCE = 1e-3
"""Largest accepted | |q| - 1 | (float32 storage keeps unit quaternions within ~1e-7)."""


class MotionFormatError(ValueError):
    """A motion's arrays or file are malformed. The message names the field and the first bad frame."""


def _is_mesh(value: Any) -> bool:
    # Duck-typed so that the core does not import trimesh for a type check.
    return hasattr(value, "vertices") and hasattr(value, "faces") and not isinstance(value, (str, os.PathLike))


def _scalar(members: dict, key: str, path: Path, kind: type):
    """A 0-d (or one-element) member as ``kind`` (float, int or str), else a MotionFormatError."""
    value = np.asarray(members[key])
    if value.size != 1:
        raise MotionFormatError(f"{path}: {key}: expected a scalar, got an array of shape {_shape_str(value.shape)}")
    item = value.reshape(-1)[0]
    if kind is str:
        if value.dtype.kind != "U":
            raise MotionFormatError(f"{path}: {key}: expected a string, got dtype {value.dtype}")
        return str(item)
    if value.dtype.kind not in "biuf" or (kind is int and value.dtype.kind == "f" and item != int(item)):
        raise MotionFormatError(f"{path}: {key}: expected {'an integer' if kind is int else 'a number'}, got {item!r}")
    return kind(item)


def _shape_str(shape: tuple) -> str:
    return "(" + ", ".join(str(s) for s in shape) + ")"


def _check_array(name: str, value: Any, tail: tuple[int, ...], num_frames: int | None) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise MotionFormatError(f"{name}: not a numeric array ({exc})") from None
    expected = ("T",) + tail
    if arr.ndim != len(expected) or arr.shape[1:] != tail:
        raise MotionFormatError(f"{name}: expected shape {_shape_str(expected)}, got {_shape_str(arr.shape)}")
    if num_frames is not None and arr.shape[0] != num_frames:
        raise MotionFormatError(f"{name}: has {arr.shape[0]} frames, expected {num_frames} like the other fields")
    bad = ~np.isfinite(arr).reshape(arr.shape[0], -1).all(axis=1)
    if bad.any():
        raise MotionFormatError(f"{name}: non-finite value (NaN or inf) at frame {int(np.argmax(bad))}")
    return arr


def _check_quats(name: str, q: np.ndarray) -> np.ndarray:
    err = np.abs(np.linalg.norm(q, axis=-1) - 1.0).reshape(q.shape[0], -1).max(axis=1)
    bad = err > UNIT_QUAT_TOLERANCE
    if bad.any():
        f = int(np.argmax(bad))
        raise MotionFormatError(f"{name}: non-unit quaternion at frame {f} (norm off by {err[f]:.3g}); expected unit wxyz quaternions")
    # Values already unit to float32 precision are kept bit for bit, so that a save/load round
    # trip reproduces the same file bytes.
    return q if err.max() <= 1e-6 else rot.normalize(q)


class HOIMotion:
    """A human (and optionally an object) motion at a fixed frame rate.

    Args:
        fps: frames per second (> 0).
        root_pos: (T, 3) pelvis position, metres.
        local_rot: (T, 24, 4) wxyz rotation of each body relative to its parent (index 0: global root).
        joints: (T, 24, 3) global joint positions, metres. Derived by forward kinematics when
            rotations are given; the only human data for joints-only methods. When both are given
            (a retargeted import) the given joints are what the metrics score.
        object_pos, object_rot: (T, 3) and (T, 4) object pose, ``world = R(q) @ v_local + p``.
        object_mesh: the object mesh the pose refers to: its path, or a ``trimesh.Trimesh`` held in
            memory (the Python API's meshes; not written by :meth:`save`), or None.
        contact_forces: (T, 24, 3) force in newtons that the object exerts on each body (simulated
            rollouts only).
        hand_rot: (T, 30, 4) wxyz finger-joint rotations relative to their parents, SMPL-X/MANO
            order (:data:`zerohoi_env.hands.FINGER_JOINT_NAMES`); needs body rotations. None means
            the relaxed default hand (:attr:`hand_rot_or_relaxed`). The 24 body joints, and so FS
            and CP, do not depend on it.
        meta: JSON-serialisable provenance (method, prompt, seed, source file, versions).
    """

    def __init__(
        self,
        fps: float,
        root_pos: np.ndarray | None = None,
        local_rot: np.ndarray | None = None,
        joints: np.ndarray | None = None,
        object_pos: np.ndarray | None = None,
        object_rot: np.ndarray | None = None,
        object_mesh: str | None = None,
        contact_forces: np.ndarray | None = None,
        meta: dict | None = None,
        hand_rot: np.ndarray | None = None,
    ):
        try:
            fps = float(fps)
        except (TypeError, ValueError):
            raise MotionFormatError(f"fps: expected a positive number, got {fps!r}") from None
        if not math.isfinite(fps) or fps <= 0.0:
            raise MotionFormatError(f"fps: expected a positive number, got {fps!r}")
        if (root_pos is None) != (local_rot is None):
            raise MotionFormatError("root_pos and local_rot: give both or neither")
        if root_pos is None and joints is None:
            raise MotionFormatError("joints: a motion needs root_pos + local_rot or joints")
        if (object_pos is None) != (object_rot is None):
            raise MotionFormatError("object_pos and object_rot: give both or neither")

        num_frames = None
        if root_pos is not None:
            root_pos = _check_array("root_pos", root_pos, (3,), None)
            local_rot = _check_array("local_rot", local_rot, (NUM_BODIES, 4), None)
            if len(root_pos) != len(local_rot):
                # Neither is known to be the right one (a file truncated in either): name both.
                raise MotionFormatError(
                    f"root_pos and local_rot: {len(root_pos)} and {len(local_rot)} frames; every field needs the same frame count"
                )
            num_frames = root_pos.shape[0]
            local_rot = _check_quats("local_rot", local_rot)
        if joints is not None:
            joints = _check_array("joints", joints, (NUM_BODIES, 3), num_frames)
            num_frames = joints.shape[0]
        if object_pos is not None:
            object_pos = _check_array("object_pos", object_pos, (3,), num_frames)
            object_rot = _check_quats("object_rot", _check_array("object_rot", object_rot, (4,), num_frames))
        if contact_forces is not None:
            contact_forces = _check_array("contact_forces", contact_forces, (NUM_BODIES, 3), num_frames)
        if hand_rot is not None:
            if local_rot is None:
                raise MotionFormatError("hand_rot: finger rotations need the body rotations (root_pos + local_rot)")
            hand_rot = _check_quats("hand_rot", _check_array("hand_rot", hand_rot, (NUM_FINGER_JOINTS, 4), num_frames))
        if num_frames < 2:
            raise MotionFormatError(f"T: a motion needs at least 2 frames, got {num_frames}")
        if object_mesh is not None and not isinstance(object_mesh, (str, os.PathLike)) and not _is_mesh(object_mesh):
            raise MotionFormatError(f"object_mesh: expected a path, a trimesh.Trimesh or None, got {type(object_mesh).__name__}")
        meta = dict(meta or {})
        try:
            json.dumps(meta)
        except (TypeError, ValueError) as exc:
            raise MotionFormatError(f"meta: not JSON-serialisable ({exc})") from None

        self.fps = fps
        self.root_pos = root_pos
        self.local_rot = local_rot
        self._joints = joints
        self._fk: tuple[np.ndarray, np.ndarray] | None = None
        self.object_pos = object_pos
        self.object_rot = object_rot
        self.object_mesh = object_mesh if object_mesh is None or _is_mesh(object_mesh) else str(object_mesh)
        self.contact_forces = contact_forces
        self.hand_rot = hand_rot
        self.meta = meta

    # ------------------------------------------------------------------ derived values
    @property
    def num_frames(self) -> int:
        return (self.root_pos if self.root_pos is not None else self._joints).shape[0]

    def __len__(self) -> int:
        return self.num_frames

    @property
    def duration_s(self) -> float:
        return (self.num_frames - 1) / self.fps

    @property
    def has_rotations(self) -> bool:
        return self.local_rot is not None

    @property
    def has_object(self) -> bool:
        return self.object_pos is not None

    @property
    def hand_rot_or_relaxed(self) -> np.ndarray:
        """(T, 30, 4) the finger rotations, or the relaxed default hand where the motion has none."""
        return self.hand_rot if self.hand_rot is not None else relaxed_hand_rot(self.num_frames)

    def _forward(self) -> tuple[np.ndarray, np.ndarray]:
        if self._fk is None:
            self._fk = forward_kinematics(self.root_pos, self.local_rot)
        return self._fk

    @property
    def joints(self) -> np.ndarray:
        """(T, 24, 3) global joint positions in metres."""
        if self._joints is not None:
            return self._joints
        return self._forward()[0]

    @property
    def global_rot(self) -> np.ndarray | None:
        """(T, 24, 4) global body rotations, or None for a joints-only motion."""
        return self._forward()[1] if self.has_rotations else None

    def object_vertices(self, vertices: np.ndarray) -> np.ndarray:
        """Object-local vertices (V, 3) posed in every frame: (T, V, 3) world metres."""
        if not self.has_object:
            raise MotionFormatError("object_pos: this motion has no object pose")
        vertices = np.asarray(vertices, dtype=np.float64)
        if vertices.ndim != 2 or vertices.shape[1] != 3:
            raise ValueError(f"vertices: expected shape (V, 3), got {_shape_str(vertices.shape)}")
        return np.einsum("tij,vj->tvi", rot.to_matrix(self.object_rot), vertices) + self.object_pos[:, None]

    # ------------------------------------------------------------------ copies
    def _fields(self) -> dict[str, Any]:
        return dict(
            fps=self.fps,
            root_pos=self.root_pos,
            local_rot=self.local_rot,
            joints=self._joints,
            object_pos=self.object_pos,
            object_rot=self.object_rot,
            object_mesh=self.object_mesh,
            contact_forces=self.contact_forces,
            meta=self.meta,
            hand_rot=self.hand_rot,
        )

    def replace(self, **changes: Any) -> HOIMotion:
        """A validated copy with some fields changed (e.g. ``m.replace(object_pos=None, object_rot=None)``)."""
        fields = self._fields()
        unknown = set(changes) - set(fields)
        if unknown:
            raise TypeError(f"replace: unknown fields {sorted(unknown)}")
        fields.update(changes)
        return HOIMotion(**fields)

    def slice(self, start: int, stop: int) -> HOIMotion:
        """Frames ``start:stop`` as a new motion."""
        s = slice(start, stop)
        fields = self._fields()
        for key in ("root_pos", "local_rot", "joints", "object_pos", "object_rot", "contact_forces", "hand_rot"):
            if fields[key] is not None:
                fields[key] = fields[key][s]
        return HOIMotion(**fields)

    def resample(self, fps: float, method: str = "cubic") -> HOIMotion:
        """The same motion at another frame rate over the same duration.

        ``"cubic"`` (default) passes C2 splines through every frame: not-a-knot cubic splines for
        positions (root, joints, object) and scipy's ``RotationSpline`` for rotations, so a 20 -> 30
        -> 20 fps round trip of a smooth motion is exact to ~1e-5 m. ``"linear"`` interpolates
        positions linearly and slerps rotations between neighbouring frames (no overshoot, but
        velocity kinks at the frames). Contact forces are always linear. The new frame count is
        ``floor(duration * fps) + 1``, starting at t = 0.
        """
        if not (isinstance(fps, (int, float)) and math.isfinite(fps) and fps > 0):
            raise MotionFormatError(f"fps: expected a positive number, got {fps!r}")
        if method not in ("cubic", "linear"):
            raise ValueError(f"method: expected 'cubic' or 'linear', got {method!r}")
        cubic = method == "cubic" and self.num_frames >= 4
        num_new = int(math.floor(self.duration_s * fps + 1e-6)) + 1
        if num_new < 2:
            raise MotionFormatError(f"fps: {fps} leaves fewer than 2 frames of a {self.duration_s:.3f} s motion")
        t_old = np.arange(self.num_frames) / self.fps
        t_new = np.minimum(np.arange(num_new) / fps, t_old[-1])
        u = t_new * self.fps
        i0 = np.clip(np.floor(u).astype(int), 0, self.num_frames - 2)
        frac = u - i0

        def linear(x: np.ndarray | None) -> np.ndarray | None:
            if x is None:
                return None
            w = frac.reshape((-1,) + (1,) * (x.ndim - 1))
            return x[i0] * (1.0 - w) + x[i0 + 1] * w

        def positions(x: np.ndarray | None) -> np.ndarray | None:
            if x is not None and cubic:
                from scipy.interpolate import CubicSpline

                return CubicSpline(t_old, x, axis=0)(t_new)
            return linear(x)

        def rotations(q: np.ndarray | None) -> np.ndarray | None:
            if q is None:
                return None
            if cubic:
                from scipy.spatial.transform import RotationSpline

                flat = q.reshape(self.num_frames, -1, 4)
                out = [rot.from_scipy(RotationSpline(t_old, rot.to_scipy(flat[:, k]))(t_new)) for k in range(flat.shape[1])]
                return rot.positive_w(np.stack(out, axis=1)).reshape((num_new,) + q.shape[1:])
            shape = (-1,) + (1,) * (q.ndim - 2)
            return rot.slerp(q[i0], q[i0 + 1], frac.reshape(shape))

        meta = dict(self.meta)
        meta.setdefault("resampled_from_fps", self.fps)
        return HOIMotion(
            fps=float(fps),
            root_pos=positions(self.root_pos),
            local_rot=rotations(self.local_rot),
            joints=positions(self._joints),
            object_pos=positions(self.object_pos),
            object_rot=rotations(self.object_rot),
            object_mesh=self.object_mesh,
            contact_forces=linear(self.contact_forces),
            meta=meta,
            hand_rot=rotations(self.hand_rot),
        )

    # ------------------------------------------------------------------ file format
    _ARRAY_FIELDS = ("root_pos", "local_rot", "joints", "object_pos", "object_rot", "contact_forces", "hand_rot")

    def to_bytes(self) -> bytes:
        """The ``.npz`` file's bytes (deterministic: same motion, same bytes)."""
        members: dict[str, np.ndarray] = {
            "schema_version": np.array(SCHEMA_VERSION, dtype=np.int32),
            "fps": np.array(self.fps, dtype=np.float64),
            "meta": np.array(json.dumps(self.meta, sort_keys=True)),
        }
        if isinstance(self.object_mesh, str):
            members["object_mesh"] = np.array(self.object_mesh)
        for key in self._ARRAY_FIELDS:
            value = self._joints if key == "joints" else getattr(self, key)
            if value is not None:
                members[key] = value.astype(np.float32)
        return write_npz_bytes(members)

    def save(self, path: str | os.PathLike) -> Path:
        """Write the motion to ``path`` (.npz) atomically. Returns the path."""
        path = Path(path)
        atomic_write_bytes(path, self.to_bytes())
        return path

    @classmethod
    def load(cls, path: str | os.PathLike) -> HOIMotion:
        """Read and validate a motion file; any defect raises ``MotionFormatError``."""
        path = Path(path)
        if not path.is_file():
            raise MotionFormatError(f"{path}: no such file")
        members = read_npz_file(path, MotionFormatError)
        if "schema_version" not in members:
            raise MotionFormatError(f"{path}: schema_version: missing (not a zerohoi motion file)")
        version = _scalar(members, "schema_version", path, int)
        if version != SCHEMA_VERSION:
            raise MotionFormatError(f"{path}: schema_version: unknown version {version} (this zerohoi reads {SCHEMA_VERSION})")
        if "fps" not in members:
            raise MotionFormatError(f"{path}: fps: missing")
        fps = _scalar(members, "fps", path, float)
        try:
            meta = json.loads(_scalar(members, "meta", path, str)) if "meta" in members else {}
        except json.JSONDecodeError as exc:
            raise MotionFormatError(f"{path}: meta: invalid JSON ({exc})") from None
        if not isinstance(meta, dict):
            raise MotionFormatError(f"{path}: meta: expected a JSON object, got {type(meta).__name__}")
        arrays = {k: members[k] for k in cls._ARRAY_FIELDS if k in members}
        mesh = _scalar(members, "object_mesh", path, str) if "object_mesh" in members else None
        try:
            return cls(fps=fps, object_mesh=mesh, meta=meta, **arrays)
        except MotionFormatError as exc:
            raise MotionFormatError(f"{path}: {exc}") from None

    def summary(self) -> dict[str, Any]:
        """Frames, fps, duration and bounding box of the joints (for ``zerohoi motion inspect``)."""
        j = self.joints
        out = {
            "frames": self.num_frames,
            "fps": self.fps,
            "duration_s": round(self.duration_s, 4),
            "has_rotations": self.has_rotations,
            "has_object": self.has_object,
            "has_contact_forces": self.contact_forces is not None,
            "has_hand_rot": self.hand_rot is not None,
            "joints_bbox_min_m": np.round(j.reshape(-1, 3).min(axis=0), 4).tolist(),
            "joints_bbox_max_m": np.round(j.reshape(-1, 3).max(axis=0), 4).tolist(),
        }
        if self.has_object:
            out["object_bbox_min_m"] = np.round(self.object_pos.min(axis=0), 4).tolist()
            out["object_bbox_max_m"] = np.round(self.object_pos.max(axis=0), 4).tolist()
        out["meta"] = self.meta
        return out
