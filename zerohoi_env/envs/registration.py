"""Gymnasium ids of the tracking env: ``ZeroHOI/Track-vN`` and one ``ZeroHOI/<Name>-vN`` per task
and version (:data:`ENV_VERSIONS`; :data:`VERSION` is the latest).

``import zerohoi_env`` registers them (Gymnasium 1.x loads no plugin entry points by itself), so
``gym.register_envs(zerohoi_env)`` followed by ``gym.make("ZeroHOI/BoxHold-v5")`` works, as does
``gym.make("zerohoi_env:ZeroHOI/BoxHold-v5")``, which performs the import. Entry points are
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
VERSION = 5
TRACK_ID = f"{NAMESPACE}/Track-v{VERSION}"
"""The id that takes any task: ``gym.make(TRACK_ID, task="name, bundle folder or TaskBundle")``."""


ENV_VERSIONS = (0, 1, 2, 3, 4, 5)
"""Every registered version; ``HOITrackEnv(version=...)`` maps each to its settings."""


def track_id(version: int = VERSION) -> str:
    """``ZeroHOI/Track-v<version>``."""
    return f"{NAMESPACE}/Track-v{version}"


def task_env_id(name: str, version: int = VERSION) -> str:
    """The registered id of a named task, ``ZeroHOI/<Name>-v<version>``."""
    return f"{NAMESPACE}/{name}-v{version}"


def register_envs() -> list[str]:
    """Register ``ZeroHOI/Track-vN`` and ``ZeroHOI/<Name>-vN`` for every version of
    :data:`ENV_VERSIONS` and every bundle of :func:`zerohoi_env.tasks.list_tasks` (built-ins and
    ``ZEROHOI_TASK_PATH`` ones) not yet registered.

    A task id's ``max_episode_steps`` is its reference length minus one: the number of policy
    steps from the first frame to the last. Returns the ids registered by this call.
    """
    from gymnasium.envs.registration import register, registry

    added = []
    for version in ENV_VERSIONS:
        if track_id(version) not in registry:
            register(id=track_id(version), entry_point=ENTRY_POINT, kwargs={"version": version})
            added.append(track_id(version))
    for name, path in list_tasks().items():
        if all(task_env_id(name, v) in registry for v in ENV_VERSIONS):
            continue
        try:
            num_frames = TaskHeader.read(path).num_frames
        except TaskFormatError:
            num_frames = None  # an unreadable bundle fails with its own message at make() time
        for version in ENV_VERSIONS:
            env_id = task_env_id(name, version)
            if env_id in registry:
                continue
            register(
                id=env_id,
                entry_point=ENTRY_POINT,
                kwargs={"task": str(path), "version": version},
                max_episode_steps=None if num_frames is None else max(num_frames - 1, 1),
            )
            added.append(env_id)
    return added


def make_env(
    task, action_mode: str = "residual", init_noise: float = 0.0, render_mode: str | None = None, version: int = VERSION, **kwargs
):
    """``gymnasium.make("ZeroHOI/Track-v<version>", ...)`` for a task name, a bundle folder or a
    loaded ``TaskBundle`` (passed through, so that a job loads its bundle once)."""
    import gymnasium

    if version not in ENV_VERSIONS:
        raise ValueError(f"version: expected one of {ENV_VERSIONS}, got {version!r}")
    register_envs()
    if isinstance(task, (str, os.PathLike, Path)):
        task = str(task)
    return gymnasium.make(track_id(version), task=task, action_mode=action_mode, init_noise=init_noise, render_mode=render_mode, **kwargs)
