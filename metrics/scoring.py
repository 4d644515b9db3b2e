"""``score()``: every metric of a motion with its unit and definition version, in one dict.

Each entry is ``{"value": float or None, "unit": str, "definition": "NAME@source-vN",
"higher_is_better": bool}``; ``None`` means "not available" (object metrics without an object pose
or mesh, tracking errors without a reference, jitter of a motion shorter than 4 frames). Every key
of :data:`METRIC_INFO` is always present, so tables have a fixed schema. A definition version names
the rule that produced the number (``@chois`` = CHOIS's evaluation code, ``@gmd`` = GMD's,
``@zerohoi`` = ours, ``-hand`` = our hand volumes in place of MANO); a stored result can be checked
against it, and a change to a rule must bump its version. ``IV``/``IV_max`` are
``@zerohoi-hand-v2`` (the articulated hands, fingers posed by ``hand_rot``); ``IV_v1``/``IV_max_v1``
keep the rigid-box ``@zerohoi-hand-v1`` rule, so that results scored before it stay comparable.

Tracking errors compare the motion with ``reference`` frame by frame over the frames both have
(a rollout that ends early is scored on its frames); a reference at another frame rate is first
resampled to the motion's.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np

from metrics import cp, fs, iv, penetration, skating, tracking
from metrics._validate import positive
from metrics.cp import CONTACT_THRESHOLD_M
from metrics.iv import IV_PITCH_M
from metrics.sdf import LRUCache, SDFGridConfig, check_mesh, grid_sdf
from zerohoi_env.motion import HOIMotion

METRIC_INFO: dict[str, dict] = {
    "FS": {"unit": "mm/frame", "definition": "FS@chois-v1", "higher_is_better": False},
    "IV": {"unit": "cm^3", "definition": "IV@zerohoi-hand-v2", "higher_is_better": False},
    "IV_max": {"unit": "cm^3", "definition": "IV_max@zerohoi-hand-v2", "higher_is_better": False},
    "IV_v1": {"unit": "cm^3", "definition": "IV@zerohoi-hand-v1", "higher_is_better": False},
    "IV_max_v1": {"unit": "cm^3", "definition": "IV_max@zerohoi-hand-v1", "higher_is_better": False},
    "CP": {"unit": "%", "definition": "CP@chois-v1", "higher_is_better": True},
    "CP_surface": {"unit": "%", "definition": "CP_surface@zerohoi-v1", "higher_is_better": True},
    "penetration_depth": {"unit": "m", "definition": "penetration@zerohoi-hand-sdf-v1", "higher_is_better": False},
    "skating_ratio": {"unit": "ratio", "definition": "skating@gmd-v1", "higher_is_better": False},
    "jitter": {"unit": "m/s^3", "definition": "jitter@zerohoi-v1", "higher_is_better": False},
    "MPJPE": {"unit": "mm", "definition": "MPJPE@zerohoi-global-v1", "higher_is_better": False},
    "root_error": {"unit": "mm", "definition": "root_error@zerohoi-v1", "higher_is_better": False},
    "object_pos_error": {"unit": "cm", "definition": "object_pos_error@zerohoi-v1", "higher_is_better": False},
    "object_rot_error": {"unit": "deg", "definition": "object_rot_error@zerohoi-v1", "higher_is_better": False},
}
"""Name -> unit, definition version and direction of every metric ``score()`` returns."""

METRIC_DESCRIPTIONS: dict[str, str] = {
    "FS": "foot sliding of ankles and toes near the estimated floor (CHOIS)",
    "IV": "mean hand-object interpenetration volume, object surface voxels inside the articulated hands (ObMan rule)",
    "IV_max": "largest per-frame IV",
    "IV_v1": "IV with the rigid v1 hand boxes (palm and finger box), for results scored before the fingered hands",
    "IV_max_v1": "largest per-frame IV_v1",
    "CP": "frames with a hand point within 5 cm of an object vertex (CHOIS)",
    "CP_surface": "frames with a hand point within 5 cm of (or inside) the object surface",
    "penetration_depth": "mean depth of hand surface points inside the object",
    "skating_ratio": "share of frame pairs with a toe in floor contact moving faster than 0.5 m/s (GMD)",
    "jitter": "mean joint jerk",
    "MPJPE": "mean global joint position error against the reference",
    "root_error": "pelvis position error against the reference",
    "object_pos_error": "object position error against the reference",
    "object_rot_error": "object orientation error against the reference",
}


@dataclass(frozen=True)
class ScoreConfig:
    """Parameters of the metrics; the defaults are the published definitions.

    A non-default value is written into the definition of every metric it affects (e.g.
    ``CP@chois-v1+contact_threshold_m=0.1``), so such numbers never pass for the standard ones.
    """

    iv_pitch_m: float = IV_PITCH_M
    contact_threshold_m: float = CONTACT_THRESHOLD_M
    sdf: SDFGridConfig = field(default_factory=SDFGridConfig)

    def __post_init__(self):
        positive(self.iv_pitch_m, "iv_pitch_m")
        positive(self.contact_threshold_m, "contact_threshold_m")


_AFFECTS = {
    "iv_pitch_m": ("IV", "IV_max", "IV_v1", "IV_max_v1"),
    "contact_threshold_m": ("CP", "CP_surface"),
    "sdf": ("penetration_depth",),
}


def metric_info(config: ScoreConfig = ScoreConfig()) -> dict[str, dict]:
    """:data:`METRIC_INFO` with the definitions that ``config`` gives."""
    info = {name: dict(entry) for name, entry in METRIC_INFO.items()}
    default = ScoreConfig()
    for f in fields(ScoreConfig):
        value = getattr(config, f.name)
        if value != getattr(default, f.name):
            text = f"{value:g}" if isinstance(value, float) else ",".join(f"{k.name}={getattr(value, k.name)}" for k in fields(value))
            for name in _AFFECTS[f.name]:
                info[name]["definition"] += f"+{f.name}={text}"
    return info


def prepare_object(object_mesh, config: ScoreConfig = ScoreConfig()) -> None:
    """Build an object's voxels and grid SDF into the caches (seconds, once per object), so that
    later ``score`` calls, in this process or in parallel workers sharing the disk cache, are fast.
    Call it before fanning out many scoring jobs on the same objects."""
    mesh = check_mesh(object_mesh)
    iv.object_voxels(mesh, config.iv_pitch_m)
    grid_sdf(mesh, config.sdf)


_LOADED = LRUCache(maxsize=16)


def resolve_object_mesh(motion: HOIMotion, object_mesh=None):
    """The object mesh to score with: the argument (a trimesh or a path), else the motion's
    ``object_mesh`` path, else None. Paths are loaded with :func:`zerohoi_env.objects.load_mesh`."""
    if object_mesh is None:
        object_mesh = motion.object_mesh
    if object_mesh is None:
        return None
    if isinstance(object_mesh, (str, os.PathLike)):
        path = Path(object_mesh)
        if not path.is_file():
            raise ValueError(f"object_mesh: no mesh file at {str(path)!r}; pass object_mesh= with the object's mesh")
        from zerohoi_env import objects

        stat = path.stat()
        key = (str(path.resolve()), stat.st_mtime_ns, stat.st_size)
        if key not in _LOADED:
            _LOADED.put(key, objects.load_mesh(path))
        return _LOADED.get(key)
    return object_mesh


def _aligned_reference(motion: HOIMotion, reference: HOIMotion) -> tuple[HOIMotion, int]:
    if not isinstance(reference, HOIMotion):
        raise ValueError(f"reference must be an HOIMotion, got {type(reference).__name__}")
    if reference.fps != motion.fps:
        reference = reference.resample(motion.fps)
    return reference, min(motion.num_frames, reference.num_frames)


def score_with_frames(
    motion: HOIMotion, object_mesh=None, reference: HOIMotion | None = None, config: ScoreConfig = ScoreConfig()
) -> tuple[dict[str, float | None], dict[str, np.ndarray]]:
    """Summary values (every key of :data:`METRIC_INFO`) and per-frame arrays of a motion.

    Per-frame arrays have one row per frame of the motion (NaN where a metric has no value for
    that frame, e.g. the last frame of the frame-pair metrics); FS, which CHOIS defines on the
    30 fps sequence as a whole, has no per-frame series.
    """
    if not isinstance(motion, HOIMotion):
        raise ValueError(f"motion must be an HOIMotion, got {type(motion).__name__}")
    num = motion.num_frames
    joints = motion.joints
    values: dict[str, float | None] = dict.fromkeys(METRIC_INFO)
    frames: dict[str, np.ndarray] = {}

    def padded(x: np.ndarray, start: int = 0) -> np.ndarray:
        out = np.full(num, np.nan)
        out[start : start + len(x)] = x
        return out

    values["FS"] = fs.foot_sliding(joints, motion.fps)
    skate = skating.skating_frames(joints, motion.fps)
    values["skating_ratio"] = float(skate.mean())
    frames["skating"] = padded(skate.astype(float))
    if num >= 4:
        jerk = tracking.jerk_per_frame(joints, motion.fps)
        values["jitter"] = float(jerk.mean())
        frames["jerk_m_s3"] = padded(jerk, start=2)  # a 4-frame window t-2..t+1, centred at t

    mesh = resolve_object_mesh(motion, object_mesh)
    if motion.has_object and mesh is not None:
        iv_frames = iv.iv_per_frame_cm3(motion, mesh, config.iv_pitch_m, hand_model="v2")
        values["IV"], values["IV_max"] = float(iv_frames.mean()), float(iv_frames.max())
        frames["IV_cm3"] = iv_frames
        iv_v1 = iv.iv_per_frame_cm3(motion, mesh, config.iv_pitch_m, hand_model="v1")
        values["IV_v1"], values["IV_max_v1"] = float(iv_v1.mean()), float(iv_v1.max())
        frames["IV_v1_cm3"] = iv_v1
        vertex_dist = cp.hand_vertex_distance_posed(joints, np.asarray(mesh.vertices), motion.object_pos, motion.object_rot)
        contact = cp.contact_frames(vertex_dist, config.contact_threshold_m)
        values["CP"] = float(100.0 * contact.mean())
        frames["contact"] = contact.astype(float)
        surface = cp.hand_surface_signed_distance(
            joints, mesh, motion.object_pos, motion.object_rot, exact_within_m=max(2 * config.contact_threshold_m, 0.03)
        )
        contact_surface = cp.contact_frames(surface, config.contact_threshold_m)
        values["CP_surface"] = float(100.0 * contact_surface.mean())
        frames["contact_surface"] = contact_surface.astype(float)
        depth = penetration.penetration_per_frame_m(motion, mesh, sdf_config=config.sdf)
        values["penetration_depth"] = float(depth.mean())
        frames["penetration_m"] = depth

    if reference is not None:
        ref, n = _aligned_reference(motion, reference)
        mpjpe = tracking.mpjpe_mm(joints[:n], ref.joints[:n])
        root = tracking.root_error_mm(joints[:n], ref.joints[:n])
        values["MPJPE"], values["root_error"] = float(mpjpe.mean()), float(root.mean())
        frames["MPJPE_mm"], frames["root_error_mm"] = padded(mpjpe), padded(root)
        if motion.has_object and ref.has_object:
            pos = tracking.object_position_error_cm(motion.object_pos[:n], ref.object_pos[:n])
            ang = tracking.object_rotation_error_deg(motion.object_rot[:n], ref.object_rot[:n])
            values["object_pos_error"], values["object_rot_error"] = float(pos.mean()), float(ang.mean())
            frames["object_pos_error_cm"], frames["object_rot_error_deg"] = padded(pos), padded(ang)
    return values, frames


def score(motion: HOIMotion, object_mesh=None, reference: HOIMotion | None = None, config: ScoreConfig = ScoreConfig()) -> dict[str, dict]:
    """Every metric of ``motion``: ``{name: {"value", "unit", "definition", "higher_is_better"}}``.

    Args:
        motion: the motion to judge.
        object_mesh: the object as a closed ``trimesh.Trimesh`` or a mesh path; defaults to the
            motion's ``object_mesh`` path. Without a mesh or without an object pose the object
            metrics (IV, IV_max, IV_v1, IV_max_v1, CP, CP_surface, penetration_depth) are None.
        reference: the motion it should have followed; enables MPJPE, root and object errors.
        config: metric parameters (defaults: the published definitions).
    """
    values, _ = score_with_frames(motion, object_mesh, reference, config)
    return {name: {"value": values[name], **info} for name, info in metric_info(config).items()}
