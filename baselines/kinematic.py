"""The ``kinematic`` method: the task's reference itself, unsimulated.

This is the paper's "w/o physics tracking" row: what the reference builder produced, before any
physics. It sets the bar a tracker is compared with (a tracker inherits the reference's FS and
CP, and physics should lower IV).
"""

from __future__ import annotations

from zerohoi_env.motion import HOIMotion
from zerohoi_env.tasks import TaskBundle


def kinematic_motion(bundle: TaskBundle) -> HOIMotion:
    """The bundle's reference, with ``meta["method"] = "kinematic"`` and the task recorded."""
    ref = bundle.reference
    meta = dict(ref.meta)
    meta.update(method="kinematic", task=bundle.name)
    return ref.replace(meta=meta)
