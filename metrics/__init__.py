"""zerohoi metrics: FS, IV and CP as the field computes them, plus the extras a benchmark needs.

Pure functions on joint arrays, object vertices or meshes and :class:`zerohoi_env.motion.HOIMotion`;
:func:`score` gathers them with units and definition versions. Imports only the core
(``zerohoi_env.skeleton``, ``rotations``, ``motion``, ``body``, ``hands``, ``objects``), numpy,
scipy and trimesh, and numba for IV v2's inside test (compiled on first use; scikit-learn only as
the FS floor estimate's test oracle).
"""

_EXPORTS: dict[str, str] = {
    "METRIC_DESCRIPTIONS": "metrics.scoring",
    "METRIC_INFO": "metrics.scoring",
    "SDFGridConfig": "metrics.sdf",
    "ScoreConfig": "metrics.scoring",
    "metric_info": "metrics.scoring",
    "clear_memory_caches": "metrics.sdf",
    "contact_percentage": "metrics.cp",
    "contact_percentage_posed": "metrics.cp",
    "contact_percentage_surface": "metrics.cp",
    "floor_height": "metrics.fs",
    "foot_skating_ratio": "metrics.skating",
    "foot_sliding": "metrics.fs",
    "grid_sdf": "metrics.sdf",
    "hand_surface_signed_distance": "metrics.cp",
    "hand_vertex_distance": "metrics.cp",
    "hand_vertex_distance_posed": "metrics.cp",
    "interpenetration_volume": "metrics.iv",
    "interpenetration_volume_max": "metrics.iv",
    "jitter": "metrics.tracking",
    "mpjpe_mm": "metrics.tracking",
    "object_position_error_cm": "metrics.tracking",
    "object_rotation_error_deg": "metrics.tracking",
    "object_voxels": "metrics.iv",
    "penetration_depth": "metrics.penetration",
    "prepare_object": "metrics.scoring",
    "penetration_per_frame_m": "metrics.penetration",
    "root_error_mm": "metrics.tracking",
    "score": "metrics.scoring",
    "score_with_frames": "metrics.scoring",
    "signed_distance": "metrics.sdf",
}
"""Name -> the submodule that defines it. The submodules are imported on first use (PEP 562), so
that importing one of them (``metrics.fs``, or ``metrics.cli`` for the ``zerohoi`` dispatcher's
help) does not pull in the others (trimesh, the SDF and voxel code)."""


def __getattr__(name: str):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'metrics' has no attribute {name!r}")
    import importlib

    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(list(globals()) + list(_EXPORTS))


__all__ = [
    "METRIC_DESCRIPTIONS",
    "METRIC_INFO",
    "SDFGridConfig",
    "ScoreConfig",
    "metric_info",
    "clear_memory_caches",
    "contact_percentage",
    "contact_percentage_posed",
    "contact_percentage_surface",
    "floor_height",
    "foot_skating_ratio",
    "foot_sliding",
    "grid_sdf",
    "hand_surface_signed_distance",
    "hand_vertex_distance",
    "hand_vertex_distance_posed",
    "intersection_volume_cm3",
    "intersection_volume_exact_cm3",
    "interpenetration_volume",
    "interpenetration_volume_max",
    "iv_per_frame_cm3",
    "jitter",
    "mpjpe_mm",
    "object_position_error_cm",
    "object_rotation_error_deg",
    "object_voxels",
    "penetration_depth",
    "prepare_object",
    "penetration_per_frame_m",
    "root_error_mm",
    "score",
    "score_with_frames",
    "signed_distance",
]
