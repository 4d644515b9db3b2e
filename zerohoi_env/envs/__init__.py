"""Gymnasium environments of zerohoi; importing this package registers their ids."""

from zerohoi_env.envs.track import HOITrackEnv
from zerohoi_env.registration import register_envs

register_envs()

__all__ = ["HOITrackEnv", "register_envs"]
