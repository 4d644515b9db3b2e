"""The holding hands of a reference: palms shown clear of the object, fingers closed onto it, and
the drive that the body's PD targets follow.

One home for what a build's ``palms`` and ``fingers`` stages do (:func:`reference_builder.pipeline.build`)
and what :func:`reference_builder.suite.add_grasps` redoes on a finished bundle. The arms *as
placed* put the palms on the surface, which the grip needs; with ``clear`` the shown reference moves
them :data:`~zerohoi_env.hands.TOUCH_CLEARANCE_M` off it (:mod:`reference_builder.clearance`) while
the placed arms, with the fingers touching from them, become the bundle's ``drive``. Either way the
elbows first turn so that no arm passes through the object (:func:`~reference_builder.clearance.clear_arms`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh

from zerohoi_env import hands
from zerohoi_env.motion import HOIMotion


@dataclass(frozen=True)
class Hold:
    reference: HOIMotion
    """What a bundle shows and every metric scores: the palms clear with ``clear``, ``hand_rot``
    closed onto the object when the fingers are."""
    grip: np.ndarray | None
    """(T, 30, 4) the squeezed finger PD targets; None without fingers or holding hands."""
    drive: HOIMotion | None
    """The arms as placed with the fingers touching from them; None unless ``clear`` and a hand holds."""
    palms: dict
    fingers: dict
    """Provenance of the two steps (``bundle.provenance["palms"]``, ``["fingers"]``)."""


def _direct(name, fn, *args):
    return fn(*args)


def hold_hands(
    placed: HOIMotion,
    mesh: trimesh.Trimesh,
    sides: tuple[int, ...],
    *,
    clear: bool = True,
    fingers: bool = True,
    key_frames=(),
    squeeze_depth_m: float = 0.006,
    wrap_sides: tuple[int, ...] = (),
    stage=_direct,
) -> Hold:
    """The holding hands ``sides`` (0 left, 1 right) of ``placed`` on ``mesh``.

    ``key_frames``: where to close the fingers (:func:`~reference_builder.finger_grasp.grasp_reference`;
    none: each hand once, at its middle holding frame). ``wrap_sides``: the hands that hold a handle
    (:func:`~reference_builder.grasp.power_sides`), closed in a power grasp. ``stage(name, fn, *args)`` runs the
    ``"palms"`` and ``"fingers"`` steps (the build's timed stage runner; default: a plain call)."""

    def palms():
        from reference_builder.clearance import clear_arms, clear_palms
        from reference_builder.finger_grasp import MeshDistance

        distance = MeshDistance(mesh)  # one hierarchy for the arms and the palms
        arms, arms_prov = clear_arms(placed, mesh, distance=distance)
        if not clear:
            return arms, arms, {"backend": "none (palms as placed)", "arms": arms_prov}
        shown, prov = clear_palms(arms, mesh, sides, distance=distance)
        return arms, shown, {**prov, "arms": arms_prov}

    placed, shown, palms_prov = stage("palms", palms)

    def close():
        if not fingers:
            return shown, None, None, {"backend": "none (relaxed hands)"}
        from reference_builder.finger_grasp import grasp_reference

        g = grasp_reference(
            shown,
            mesh,
            sides,
            key_frames,
            squeeze_depth_m=squeeze_depth_m,
            clearance_m=hands.TOUCH_CLEARANCE_M if clear else 0.0,
            drive=placed if clear else None,
            wrap_sides=wrap_sides,
        )
        return shown.replace(hand_rot=g.hand_rot), (g.grip if sides else None), g.drive_hand_rot, g.provenance

    shown, grip, drive_hand_rot, fingers_prov = stage("fingers", close)
    drive = placed.replace(hand_rot=drive_hand_rot) if clear and sides else None
    return Hold(shown, grip, drive, palms_prov, fingers_prov)
