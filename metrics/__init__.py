"""zerohoi metrics: FS, IV and CP as the field computes them, plus the extras a benchmark needs.

Pure functions on joint arrays, object vertices or meshes and :class:`zerohoi_env.motion.HOIMotion`;
:func:`score` gathers them with units and definition versions. Imports only the core
(``zerohoi_env.skeleton``, ``rotations``, ``motion``, ``body``, ``objects``), numpy, scipy,
scikit-learn and trimesh.
"""

from metrics.cp import (
    contact_percentage,
    contact_percentage_posed,
    contact_percentage_surface,
    hand_surface_signed_distance,
    hand_vertex_distance,
    hand_vertex_distance_posed,
)
from metrics.fs import floor_height, foot_sliding
from metrics.iv import (
    interpenetration_volume,
    interpenetration_volume_max,
    intersection_volume_cm3,
    intersection_volume_exact_cm3,
    iv_per_frame_cm3,
    object_voxels,
)
from metrics.penetration import penetration_depth, penetration_per_frame_m
from metrics.scoring import METRIC_DESCRIPTIONS, METRIC_INFO, ScoreConfig, metric_info, prepare_object, score, score_with_frames
from metrics.sdf import SDFGridConfig, clear_memory_caches, grid_sdf, signed_distance
from metrics.skating import foot_skating_ratio
from metrics.tracking import jitter, mpjpe_mm, object_position_error_cm, object_rotation_error_deg, root_error_mm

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
