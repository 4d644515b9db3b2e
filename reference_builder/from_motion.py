"""A task built from an existing motion: imported CHOIS / HOI-Diff outputs become tracking tasks.

Neither CHOIS nor HOI-Diff checks its output in a simulator. :func:`task_from_motion` turns any
imported motion with an object into a :class:`~zerohoi_env.tasks.TaskBundle` (retargeted to
skeleton rotations when it is joints-only, resampled to 30 fps), so that
``evaluate(bundle_dir, "pd-playback")``, a trained PPO policy or ``gymnasium.make(
"ZeroHOI/Track-v5", task=bundle_dir)`` can track it; the tracked rollout is the physically
refined motion.
"""

from __future__ import annotations

import os
from pathlib import Path

import trimesh

from reference_builder import templates
from zerohoi_env.formats.retarget import RetargetConfig, retarget_motion
from zerohoi_env.motion import HOIMotion
from zerohoi_env.objects import remesh
from zerohoi_env.tasks import REFERENCE_FPS, TaskBundle, make_bundle

IMPORT_MAX_EDGE_M = 0.02
"""Remesh edge bound of an imported object (metres)."""


def bundle_mesh(source: str | os.PathLike | trimesh.Trimesh) -> trimesh.Trimesh:
    """The bundle's object mesh from ``source`` (a mesh file, repaired to watertight, or a mesh),
    in its own frame and units (the motion's object poses refer to them), remeshed to
    ``IMPORT_MAX_EDGE_M``; a UV texture (OBJ+MTL+image, GLB, or a mesh's ``objects.FaceTexture``) is
    carried onto the remeshed faces, since remeshing (and repair) drop it.

    Raises:
        TemplateError: unreadable or unrepairable mesh file, or one whose named texture is missing
            or undecodable.
    """
    if isinstance(source, trimesh.Trimesh):
        mesh, texture = source, templates.source_texture(source, "object_mesh")
    else:
        mesh, texture = templates.read_user_mesh(source)
    out = remesh(mesh, IMPORT_MAX_EDGE_M)
    if texture is not None:
        templates.attach_texture(out, texture)
    return out


def task_from_motion(
    motion: HOIMotion,
    name: str,
    object_mesh: str | os.PathLike | trimesh.Trimesh | None = None,
    prompt: str = "",
    contact: tuple[str, ...] = ("L_Wrist", "R_Wrist"),
    separate: tuple[str, ...] = (),
    category: str = "imported",
    retarget_config: RetargetConfig = RetargetConfig(),
) -> TaskBundle:
    """A tracking task whose reference is ``motion`` (which must carry an object pose).

    Args:
        object_mesh: the object (mesh or path); defaults to the motion's ``object_mesh`` path. Its
            UV texture, if any, travels into the bundle (:func:`bundle_mesh`).
        contact, separate: the contact labels (LABEL_PARTS names); by default both wrists touch.
    """
    if not motion.has_object:
        raise ValueError("motion: has no object pose; a tracking task needs one (import it with its object meshes)")
    mesh_source = object_mesh if object_mesh is not None else motion.object_mesh
    if mesh_source is None:
        raise ValueError("object_mesh: the motion names no object mesh; pass one")
    mesh = bundle_mesh(mesh_source)
    if abs(motion.fps - REFERENCE_FPS) > 1e-9:
        motion = motion.resample(REFERENCE_FPS)
    if not motion.has_rotations:
        motion = retarget_motion(motion, retarget_config)
    reference = HOIMotion(
        fps=motion.fps,
        root_pos=motion.root_pos,
        local_rot=motion.local_rot,
        object_pos=motion.object_pos,
        object_rot=motion.object_rot,
        meta={**motion.meta, "kind": "imported reference"},
    )
    hands = {"left": "L_Wrist" in contact, "right": "R_Wrist" in contact}
    return make_bundle(
        name=name,
        prompt=prompt or f"imported {motion.meta.get('method', 'motion')}",
        reference=reference,
        object_mesh=mesh,
        object_category=category,
        contact=list(contact),
        separate=list(separate),
        hand_contact=hands,
        provenance={
            "motion": {
                "backend": "import",
                "source": motion.meta.get("source"),
                "method": motion.meta.get("method"),
                "retarget_mpjpe_m": motion.meta.get("retarget_mpjpe_m"),
            },
            "object": {"backend": "import", "mesh": str(mesh_source) if not isinstance(mesh_source, trimesh.Trimesh) else "given"},
            "contacts": {"backend": "manual"},
        },
    )


def save_task_from_motion(motion: HOIMotion, out: str | os.PathLike, **kwargs) -> Path:
    """:func:`task_from_motion` saved as a bundle folder ``out`` (named after the folder)."""
    out = Path(out)
    return task_from_motion(motion, name=out.name, **kwargs).save(out)
