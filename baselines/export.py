"""``zerohoi export chois-waypoints``: a task's object waypoints and initial pose for CHOIS.

CHOIS (Li et al. 2024) generates a motion from a text, the initial human and object state, and
sparse object waypoints (the object's centre every second, in the floor plane, and its final 3D
position). The source paper fed CHOIS from its own milestones; this file gives a CHOIS user the
same conditioning for any zerohoi task, so that CHOIS can be run on our tasks and its result
imported back with ``chois:PATH``.

The JSON (``format: zerohoi-chois-waypoints-v1``, z up, metres, 30 fps, SMPL 24-joint order):

- ``text``, ``seq_len`` (frames), ``fps``, ``object`` (name, category, scale, mesh path);
- ``init``: ``obj_com_pos`` (3,), ``obj_rot_mat`` (3, 3), ``root_trans`` (3,),
  ``root_orient_mat`` (3, 3), ``global_jpos`` (24, 3) of frame 0;
- ``waypoints``: at the task's milestone frames, ``frames`` (K,), ``obj_com_pos`` (K, 3) and
  ``obj_com_pos_xy`` (K, 2); ``final_obj_com_pos`` (3,) of the last frame.

The object centre is its centre of mass (uniform density), as CHOIS conditions on ``obj_com_pos``.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from zerohoi_env import rotations as rot
from zerohoi_env.io import atomic_write_bytes
from zerohoi_env.objects import mass_properties
from zerohoi_env.tasks import find_task, load_task

FORMAT = "zerohoi-chois-waypoints-v1"


def chois_waypoints(task: str | os.PathLike) -> dict:
    """The CHOIS conditioning of ``task`` as a JSON-ready dict (see the module docstring)."""
    path = find_task(task)
    bundle = load_task(path)
    ref = bundle.reference
    com_local = mass_properties(bundle.object_mesh).com
    rotm = rot.to_matrix(ref.object_rot)
    com = np.einsum("tij,j->ti", rotm, com_local) + ref.object_pos
    frames = np.asarray(bundle.milestone_frames, dtype=int)
    return {
        "format": FORMAT,
        "task": bundle.name,
        "text": bundle.prompt,
        "fps": ref.fps,
        "seq_len": ref.num_frames,
        "object": {"category": bundle.object_category, "scale": bundle.object_scale, "mesh": str(path / "object.obj")},
        "init": {
            "obj_com_pos": com[0].tolist(),
            "obj_rot_mat": rotm[0].tolist(),
            "root_trans": ref.root_pos[0].tolist(),
            "root_orient_mat": rot.to_matrix(ref.local_rot[0, 0]).tolist(),
            "global_jpos": ref.joints[0].tolist(),
        },
        "waypoints": {
            "frames": frames.tolist(),
            "obj_com_pos": com[frames].tolist(),
            "obj_com_pos_xy": com[frames, :2].tolist(),
            "final_obj_com_pos": com[-1].tolist(),
        },
    }


def write_chois_waypoints(task: str | os.PathLike, out: str | os.PathLike) -> Path:
    out = Path(out)
    atomic_write_bytes(out, (json.dumps(chois_waypoints(task), indent=2) + "\n").encode())
    out.chmod(0o644)
    return out
