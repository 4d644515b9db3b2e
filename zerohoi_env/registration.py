"""Gymnasium registration of the tracking env: ``ZeroHOI/Track-v0`` and one id per task bundle.

``import zerohoi_env.envs`` calls :func:`register_envs`; Gymnasium 1.x no longer loads plugin
entry points by itself, so that import (or ``gymnasium.make("zerohoi_env.envs:ZeroHOI/BoxHold-v0")``,
which performs it) is what a user needs before ``gymnasium.make``. Entry points are strings, so
registering imports neither MuJoCo nor the env module.
"""

from __future__ import annotations

import json

from zerohoi_env.tasks import list_tasks

ENTRY_POINT = "zerohoi_env.envs.track:HOITrackEnv"
NAMESPACE = "ZeroHOI"
TRACK_ID = f"{NAMESPACE}/Track-v0"


def task_env_id(name: str) -> str:
    return f"{NAMESPACE}/{name}-v0"


def register_envs() -> list[str]:
    """Register ``ZeroHOI/Track-v0`` and ``ZeroHOI/<Name>-v0`` for every bundle of
    :func:`zerohoi_env.tasks.list_tasks` (built-ins and ``ZEROHOI_TASK_PATH``) not yet registered.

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
            num_frames = int(json.loads((path / "task.json").read_text())["num_frames"])
        except (OSError, ValueError, KeyError, TypeError):
            num_frames = None  # an unreadable bundle fails with its own message at make() time
        register(
            id=env_id, entry_point=ENTRY_POINT, kwargs={"task": str(path)},
            max_episode_steps=None if num_frames is None else max(num_frames - 1, 1),
        )
        added.append(env_id)
    return added
