"""Gymnasium environments of zerohoi (their ids are registered by ``import zerohoi_env``).

``HOITrackEnv`` is imported on first use, so that registering ids never loads MuJoCo.
"""

from zerohoi_env.envs.registration import TRACK_ID, make_env, register_envs, task_env_id

__all__ = ["TRACK_ID", "HOITrackEnv", "make_env", "register_envs", "task_env_id"]


def __getattr__(name: str):
    if name == "HOITrackEnv":
        from zerohoi_env.envs.track import HOITrackEnv

        return HOITrackEnv
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
