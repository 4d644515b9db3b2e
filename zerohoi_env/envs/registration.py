"""Gymnasium ids of the tracking env: ``ZeroHOI/Track-v0`` and one ``ZeroHOI/<Name>-v0`` per task.

``import zerohoi_env`` registers them (Gymnasium 1.x loads no plugin entry points by itself), so
``gym.register_envs(zerohoi_env)`` followed by ``gym.make("ZeroHOI/BoxHold-v0")`` works, as does
``gym.make("zerohoi_env:ZeroHOI/BoxHold-v0")``, which performs the import. Entry points are
strings and bundles are read only as far as their header, so registering imports neither MuJoCo
nor the env module.

The version suffix changes whenever observation, action, reward or physics change (the history
is in :class:`zerohoi_env.envs.track.HOITrackEnv`'s docstring).
"""

from __future__ import annotations

import os
from pathlib import Path

from zerohoi_env.task_index import TaskFormatError, TaskHeader, list_tasks

ENTRY_POINT = "zerohoi_env.envs.track:HOITrackEnv"
NAMESPACE = "ZeroHOI"
VERSION = 0
TRACK_ID = f"{NAMESPACE}/Track-v{VERSION}"
"""The id that takes any task: ``gym.make(TRACK_ID, task="name, bundle folder or TaskBundle")``."""


def task_env_id(name: str) -> str:
    """The registered id of a named task, ``ZeroHOI/<Name>-v<VERSION>``."""
    return f"{NAMESPACE}/{name}-v{VERSION}"


def register_envs() -> list[str]:
    """Register :data:`TRACK_ID` and ``ZeroHOI/<Name>-v<VERSION>`` for every bundle of
    :func:`zerohoi_env.tasks.list_tasks` (built-ins and ``ZEROHOI_TASK_PATH`` ones) not yet
    registered.

    A task id's ``max_episode_steps`` is its reference length minus one: the number of policy
    steps from the first frame to the last. Returns the ids registered by this call.
    """
    from gymnasium.envs.registration import register, registry

    added = []
    if TRACK_ID not in registry:
        register(id=TRACK_ID, entry_point=ENTRY_POINT)
        added.append(TRACK_ID)
    for name, path in list_tasks().items():
        env_id = task_env_id(name)
        if env_id in registry:
            continue
        try:
            num_frames = TaskHeader.read(path).num_frames
        except TaskFormatError:
            num_frames = None  # an unreadable bundle fails with its own message at make() time
        register(
            id=env_id,
            entry_point=ENTRY_POINT,
            kwargs={"task": str(path)},
            max_episode_steps=None if num_frames is None else max(num_frames - 1, 1),
        )
        added.append(env_id)
    return added


def make_env(task, action_mode: str = "residual", init_noise: float = 0.0, render_mode: str | None = None, **kwargs):
    """``gymnasium.make(TRACK_ID, ...)`` for a task name, a bundle folder or a loaded ``TaskBundle``
    (passed through, so that a job loads its bundle once)."""
    import gymnasium

    register_envs()
    if isinstance(task, (str, os.PathLike, Path)):
        task = str(task)
    return gymnasium.make(TRACK_ID, task=task, action_mode=action_mode, init_noise=init_noise, render_mode=render_mode, **kwargs)
