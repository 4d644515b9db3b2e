"""The text-to-motion stage: a dense human motion (30 fps) and the object's intended path.

Backends, each ``generate(parsed, labels, template, duration_s, seed) -> PriorResult``:

- :class:`PrimitivePrior` (offline default): the parametric primitives of ``primitives.py``,
  picked from the parsed action (``primitives.ACTION_PRIMITIVE``).
- :class:`FilePrior`: a motion file the user has (BVH, AMASS-style npz, HumanML3D joints; see
  ``zerohoi_env.formats``), resampled to 30 fps; the object is put in the holding hands by the grasp
  heuristic, or, when no hand holds it, on the floor 0.5 m in front of the first frame.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from reference_builder import grasp, primitives
from zerohoi_env import rotations as rot
from zerohoi_env.motion import HOIMotion


@dataclass
class PriorResult:
    motion: HOIMotion
    """Dense 30 fps human motion with the object path."""
    provenance: dict = field(default_factory=dict)


def primitive_for(action: str, category: str, modifiers=()) -> str:
    """The primitive of a parsed action (``primitives.ACTION_PRIMITIVE``; ``from_floor`` picks
    ``primitives.FROM_FLOOR``). Refuses what it cannot do instead of substituting another motion."""
    if action not in primitives.ACTION_PRIMITIVE:
        raise primitives.PrimitiveError(
            f"no motion primitive for the action {action!r}; supported actions: {', '.join(primitives.ACTION_PRIMITIVE)}"
        )
    if "from_floor" in modifiers and action in primitives.FROM_FLOOR:
        return primitives.FROM_FLOOR[action]
    if "onto_table" in modifiers and action in primitives.ONTO_TABLE:
        return primitives.ONTO_TABLE[action]
    name = primitives.ACTION_PRIMITIVE[action]
    if name in ("sit_down", "stand_up"):
        primitives.require_seat(name, category)
    return name


def _notes(parsed, name: str) -> dict:
    out = {}
    if parsed.action in primitives.SUBSTITUTES:
        out["substitute"] = primitives.SUBSTITUTES[parsed.action]
    mods = tuple(getattr(parsed, "modifiers", ()) or ())
    used = [
        m
        for m in mods
        if (m == "from_floor" and name.endswith("_from_floor"))
        or (m == "overhead" and "raise" in name)
        or (m == "onto_table" and name.endswith("_on_table"))
    ]
    if mods:
        out["modifiers"] = list(mods)
    ignored = [m for m in mods if m not in used]
    if ignored:
        out["modifiers_ignored"] = ignored
    return out


class PrimitivePrior:
    name = "primitives"

    def __init__(self, primitive: str | None = None, speed_m_s: float = 0.9):
        if primitive is not None and primitive not in primitives.PRIMITIVES:
            raise primitives.PrimitiveError(f"unknown motion primitive {primitive!r}; primitives: {', '.join(primitives.PRIMITIVES)}")
        self.primitive = primitive
        self.speed_m_s = speed_m_s

    def generate(self, parsed, labels, template, duration_s, seed) -> PriorResult:
        name = self.primitive or primitive_for(parsed.action, parsed.category, tuple(getattr(parsed, "modifiers", ()) or ()))
        res = primitives.generate(
            name,
            template.metadata.get("category", parsed.category),
            template.metadata.get("frame_offset_m", (0.0, 0.0, 0.0)),
            template.metadata.get("size_m", template.extents),
            labels.left_hand,
            labels.right_hand,
            duration_s=duration_s,
            seed=seed,
            speed_m_s=self.speed_m_s,
        )
        return PriorResult(res.motion, {"backend": self.name, "primitive": name, **res.params, **_notes(parsed, name)})


class FilePrior:
    name = "file"

    def __init__(self, path: str | Path, fmt: str | None = None, scale: float | None = None):
        from zerohoi_env import formats

        self.path = Path(path)
        self.motion = formats.load_motion_file(self.path, fmt=fmt, scale=scale)
        self.format = fmt or formats.guess_format(self.path)

    def generate(self, parsed, labels, template, duration_s, seed) -> PriorResult:
        motion = self.motion
        if duration_s is not None:
            num = min(motion.num_frames, max(2, int(round(duration_s * primitives.FPS))))
            motion = HOIMotion(fps=motion.fps, root_pos=motion.root_pos[:num], local_rot=motion.local_rot[:num], meta=motion.meta)
        joints, grot = motion.joints, motion.global_rot
        placed = grasp.place_object(
            joints,
            grot,
            template.metadata.get("category", parsed.category),
            labels.left_hand,
            labels.right_hand,
            template.metadata.get("frame_offset_m", (0, 0, 0)),
        )
        if placed is None:
            heading = rot.rotate(rot.from_yaw(rot.yaw(motion.local_rot[0, 0])), np.array([1.0, 0.0, 0.0]))
            spot = motion.root_pos[0] + 0.5 * heading
            pos = np.broadcast_to([spot[0], spot[1], 0.5 * float(template.extents[2])], (motion.num_frames, 3)).copy()
            placed = (pos, rot.identity((motion.num_frames,)))
        out = motion.replace(object_pos=placed[0], object_rot=placed[1])
        return PriorResult(out, {"backend": self.name, "format": self.format, "file": self.path.name, "frames": out.num_frames})


def make_prior(backend: str = "primitives", **kwargs):
    if backend == "primitives":
        return PrimitivePrior(kwargs.get("primitive"), kwargs.get("speed_m_s", 0.9))
    if backend == "file":
        return FilePrior(kwargs["path"], kwargs.get("fmt"), kwargs.get("scale"))
    raise primitives.PrimitiveError(f"unknown motion-prior backend {backend!r}; choose primitives or file")
