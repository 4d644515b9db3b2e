"""The ``track`` baseline: training-free sampling-based MPC tracking of a task's reference.

Entry point: :func:`baselines.track.tracker.track`; settings: :class:`TrackerConfig`.
"""

from baselines.track.config import CostWeights, SteppingOverrides, TrackerConfig
from baselines.track.tracker import TrackResult, track

__all__ = ["CostWeights", "SteppingOverrides", "TrackerConfig", "TrackResult", "track"]
