"""``TaskBundle``: what should happen (a 30 fps reference, its milestones, the object, the contact
labels), as a folder on disk, and the registry of bundles.

Folder layout::

    task.json        name, prompt, object category/scale/symmetry, contact labels, hand flags,
                     milestone frames, provenance of every stage, schema_version; optional
                     ``supports``: static boxes the object can rest on (a table), see :class:`Support`
    reference.npz    HOIMotion at 30 fps (human + object pose)
    milestones.npz   HOIMotion of the sparse keyframes before interpolation
    object.obj       visual mesh (watertight, remeshed), vertex colours when coloured; when the
                     object has a UV texture, also ``vt`` lines, ``f v/vt`` corners and
                     ``mtllib object.mtl`` (the vertices stay shared: UVs belong to face corners)
    object.mtl       optional, with a texture: one material whose ``map_Kd`` is texture.png
    texture.png      optional: the UV texture at its full resolution (bundles without one load
                     with vertex colours, as before)
    collision/       hull_00.obj ... convex hulls (at most 12)
    grip.npz         optional: ``hand_rot`` (T, 30, 4), the finger PD targets of a fingered body:
                     the reference's finger pose pressed a stated depth into the object on the
                     frames a hand holds it (the squeeze that makes friction hold), the reference's
                     own finger pose elsewhere
    drive.npz        optional: HOIMotion, the reference as the body's PD targets drive it: the
                     holding arms as placed, palms on the object's surface, and the fingers'
                     touching closure on them, where the shown reference keeps the hands
                     ``zerohoi_env.hands.TOUCH_CLEARANCE_M`` off it (its root and object are the
                     reference's); episodes start in it
    build_log.json   optional: timings, host, versions (not part of the bundle's identity)

Bundles are found in the package's ``zerohoi_env/data/tasks/`` and in every folder listed in
``ZEROHOI_TASK_PATH`` (``os.pathsep``-separated). Saving is atomic (a temp folder, then a rename) and
deterministic, so the same bundle always has the same ``content_hash()``.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import trimesh

from zerohoi_env.io import atomic_write_folder, read_npz_file, write_npz_bytes
from zerohoi_env.motion import HOIMotion, MotionFormatError
from zerohoi_env.objects import (
    TEXTURE_KEY,
    FaceTexture,
    ObjectMeshError,
    convex_decomposition,
    mesh_hash,
    mesh_texture,
    read_mesh,
    watertight_problems,
)
from zerohoi_env.skeleton import LABEL_PARTS
from zerohoi_env.task_index import (  # noqa: F401  (the bundle API in one import)
    REFERENCE_FPS,
    SCHEMA_VERSION,
    TASK_PATH_ENV,
    TaskFormatError,
    TaskHeader,
    builtin_tasks_dir,
    find_task,
    list_tasks,
    task_search_path,
)

_IDENTITY_FILES = ("task.json", "reference.npz", "milestones.npz", "object.obj")


TEXTURE_MTL = "object.mtl"
TEXTURE_PNG = "texture.png"
_MATERIAL = "object_texture"


@dataclass(frozen=True)
class Support:
    """A static, axis-aligned box in the scene that the object can rest on (a table): its centre
    and half extents in metres, world frame. It collides like the floor and stands on it."""

    name: str
    center_m: tuple[float, float, float]
    half_size_m: tuple[float, float, float]

    def __post_init__(self) -> None:
        c, h = np.asarray(self.center_m, dtype=float), np.asarray(self.half_size_m, dtype=float)
        if not self.name or not self.name.replace("_", "").isalnum():
            raise TaskFormatError(f"supports: name: expected letters, digits or '_', got {self.name!r}")
        if c.shape != (3,) or h.shape != (3,) or not (np.all(np.isfinite(c)) and np.all(np.isfinite(h))):
            raise TaskFormatError(f"supports[{self.name}]: center_m and half_size_m need 3 finite numbers each")
        if np.any(h <= 0):
            raise TaskFormatError(f"supports[{self.name}]: half_size_m must be positive, got {h.tolist()}")
        if abs(c[2] - h[2]) > 1e-6:
            raise TaskFormatError(
                f"supports[{self.name}]: must stand on the floor (centre z = half height), got z {c[2]:g} m, half height {h[2]:g} m"
            )
        object.__setattr__(self, "center_m", tuple(float(x) for x in c))
        object.__setattr__(self, "half_size_m", tuple(float(x) for x in h))

    @property
    def top_m(self) -> float:
        """Height of its top face."""
        return self.center_m[2] + self.half_size_m[2]

    @property
    def bounds_m(self) -> tuple[np.ndarray, np.ndarray]:
        """Its lowest and highest corners, (3,) each."""
        c, h = np.asarray(self.center_m), np.asarray(self.half_size_m)
        return c - h, c + h

    def as_dict(self) -> dict[str, Any]:
        return {"name": self.name, "center_m": list(self.center_m), "half_size_m": list(self.half_size_m)}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Support:
        try:
            return cls(str(d["name"]), tuple(d["center_m"]), tuple(d["half_size_m"]))
        except (KeyError, TypeError) as exc:
            raise TaskFormatError(f"supports: expected name, center_m and half_size_m, got {d!r}") from exc


def _obj_bytes(mesh: trimesh.Trimesh) -> bytes:
    """A minimal, deterministic OBJ (``v x y z [r g b]`` and ``f``), vertex colours kept; with a
    :class:`FaceTexture`, ``vt`` lines and ``f v/vt`` corners after ``mtllib object.mtl``."""
    lines = []
    colors = None
    if getattr(mesh.visual, "kind", None) == "vertex":
        colors = np.asarray(mesh.visual.vertex_colors)[:, :3] / 255.0
    texture = mesh_texture(mesh)
    if texture is not None:
        lines += [f"mtllib {TEXTURE_MTL}", f"usemtl {_MATERIAL}"]
    # float32 values printed with 9 significant digits parse back to the same float32, so a loaded
    # bundle serialises to the same bytes (and hash) as the one that was saved.
    for i, v in enumerate(np.asarray(mesh.vertices, dtype=np.float32)):
        xyz = f"v {v[0]:.9g} {v[1]:.9g} {v[2]:.9g}"
        lines.append(xyz if colors is None else xyz + " {:.4f} {:.4f} {:.4f}".format(*colors[i]))
    faces = np.asarray(mesh.faces) + 1
    if texture is None:
        lines += [f"f {a} {b} {c}" for a, b, c in faces]
    else:
        uv, corner = np.unique(texture.face_uv.reshape(-1, 2).astype(np.float32), axis=0, return_inverse=True)
        lines += [f"vt {u:.9g} {w:.9g}" for u, w in uv]
        corner = corner.reshape(-1, 3) + 1
        lines += [f"f {a}/{ta} {b}/{tb} {c}/{tc}" for (a, b, c), (ta, tb, tc) in zip(faces, corner)]
    return ("\n".join(lines) + "\n").encode()


def _texture_files(mesh: trimesh.Trimesh) -> dict[str, bytes]:
    """``object.mtl`` and ``texture.png`` of a textured mesh (none for an untextured one)."""
    texture = mesh_texture(mesh)
    if texture is None:
        return {}
    from PIL import Image

    png = io.BytesIO()
    Image.fromarray(texture.image).save(png, format="PNG")
    mtl = f"newmtl {_MATERIAL}\nKa 1 1 1\nKd 1 1 1\nKs 0 0 0\nmap_Kd {TEXTURE_PNG}\n"
    return {TEXTURE_MTL: mtl.encode(), TEXTURE_PNG: png.getvalue()}


def _read_grip(path: Path) -> np.ndarray | None:
    if not path.is_file():
        return None
    members = read_npz_file(path, TaskFormatError)
    if "hand_rot" not in members:
        raise TaskFormatError(f"{path}: missing array 'hand_rot' (the finger PD targets, (T, 30, 4))")
    return members["hand_rot"]


def _load_obj(path: Path) -> trimesh.Trimesh:
    return read_mesh(path, TaskFormatError, process=False)


def _load_object(path: Path) -> trimesh.Trimesh:
    """``object.obj`` with its texture when it has ``vt`` corners (``texture.png`` beside it).

    trimesh would split every seam vertex in two (one per UV), which opens the solid; so the
    geometry is read from the OBJ without its UV parts and the corners' UVs are parsed here.
    """
    text = path.read_text() if path.is_file() else ""
    if not re.search(r"^vt ", text, re.MULTILINE):
        return _load_obj(path)
    kept, uv, corner = [], [], []
    for line in text.splitlines():
        if line.startswith("v "):
            kept.append(line)
        elif line.startswith("vt "):
            uv.append(line.split()[1:3])
        elif line.startswith("f "):
            pairs = [token.split("/") for token in line.split()[1:]]
            if len(pairs) != 3 or any(len(p) != 2 for p in pairs):
                raise TaskFormatError(f"{path}: expected triangles 'f v/vt v/vt v/vt', got {line!r}")
            kept.append("f " + " ".join(p[0] for p in pairs))
            corner.append([p[1] for p in pairs])
    try:
        uv_arr = np.asarray(uv, dtype=np.float64)
        corner_arr = np.asarray(corner, dtype=np.int64) - 1
    except ValueError as exc:
        raise TaskFormatError(f"{path}: unreadable vt or f line ({exc})") from None
    if corner_arr.size and (corner_arr.min() < 0 or corner_arr.max() >= len(uv_arr)):
        raise TaskFormatError(f"{path}: a face corner names a vt outside the file's {len(uv_arr)}")
    mesh = trimesh.load(io.BytesIO(("\n".join(kept) + "\n").encode()), file_type="obj", force="mesh", process=False)
    png = path.parent / TEXTURE_PNG
    if not png.is_file():
        raise TaskFormatError(f"{path}: has texture coordinates but {png} is missing")
    try:
        mesh.metadata[TEXTURE_KEY] = FaceTexture(_read_png(png), uv_arr[corner_arr])
    except ObjectMeshError as exc:
        raise TaskFormatError(f"{path}: {exc}") from None
    return mesh


def _read_png(path: Path) -> np.ndarray:
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(path) as img:
            return np.asarray(img.convert("RGB"), dtype=np.uint8)
    except (OSError, UnidentifiedImageError) as exc:
        raise TaskFormatError(f"{path}: unreadable texture image ({exc})") from None


@dataclass
class TaskBundle:
    """One HOI task: a reference to track, its object and contact labels, and their provenance."""

    name: str
    prompt: str
    object_category: str
    reference: HOIMotion
    milestones: HOIMotion
    milestone_frames: np.ndarray
    object_mesh: trimesh.Trimesh
    collision: list[trimesh.Trimesh]
    contact: list[str] = field(default_factory=list)
    separate: list[str] = field(default_factory=list)
    hand_contact: dict[str, bool] = field(default_factory=lambda: {"left": True, "right": True})
    object_scale: float = 1.0
    symmetry: dict[str, Any] = field(default_factory=lambda: {"type": "none"})
    provenance: dict[str, Any] = field(default_factory=dict)
    grip: np.ndarray | None = None
    """(T, 30, 4) finger PD targets (``grip.npz``); None: the reference's finger pose."""
    drive: HOIMotion | None = None
    """The body's PD targets and episode start (``drive.npz``): the reference with its holding
    palms on the object and the fingers touching it, where the shown reference keeps them clear
    (IV counts the surface voxels a touching palm encloses; a grip needs the touch); None: the
    reference itself."""
    supports: tuple[Support, ...] = ()
    """Static boxes the object rests on (``task.json`` ``supports``; a put down onto a table)."""

    def __post_init__(self) -> None:
        self.supports = tuple(self.supports)
        self.milestone_frames = np.asarray(self.milestone_frames, dtype=np.int64)
        self.validate()

    # ------------------------------------------------------------------ validation
    def validate(self) -> None:
        if not self.name or not self.name.replace("_", "").replace("-", "").isalnum():
            raise TaskFormatError(f"name: expected letters, digits, '-' or '_', got {self.name!r}")
        for key in ("contact", "separate"):
            unknown = [p for p in getattr(self, key) if p not in LABEL_PARTS]
            if unknown:
                raise TaskFormatError(f"{key}: unknown body parts {unknown}; labelled parts are {', '.join(LABEL_PARTS)}")
        both = sorted(set(self.contact) & set(self.separate))
        if both:
            raise TaskFormatError(f"contact/separate: parts labelled both ways: {both}")
        if set(self.hand_contact) != {"left", "right"} or not all(isinstance(v, bool) for v in self.hand_contact.values()):
            raise TaskFormatError(f"hand_contact: expected {{'left': bool, 'right': bool}}, got {self.hand_contact!r}")
        if abs(self.reference.fps - REFERENCE_FPS) > 1e-9:
            raise TaskFormatError(f"reference: expected {REFERENCE_FPS:g} fps, got {self.reference.fps:g}")
        if not self.reference.has_rotations or not self.reference.has_object:
            raise TaskFormatError("reference: needs body rotations and an object pose")
        frames = self.milestone_frames
        if frames.ndim != 1 or len(frames) != self.milestones.num_frames:
            raise TaskFormatError(f"milestone_frames: expected {self.milestones.num_frames} frame indices, got shape {frames.shape}")
        if len(frames) and (frames.min() < 0 or frames.max() >= self.reference.num_frames or np.any(np.diff(frames) <= 0)):
            raise TaskFormatError(f"milestone_frames: must increase within 0..{self.reference.num_frames - 1}, got {frames.tolist()}")
        problems = watertight_problems(self.object_mesh)
        if problems:
            raise TaskFormatError(f"object.obj: not watertight ({'; '.join(problems)})")
        try:
            mesh_texture(self.object_mesh)
        except ObjectMeshError as exc:
            raise TaskFormatError(f"object.obj: {exc}") from None
        if not 1 <= len(self.collision) <= 12:
            raise TaskFormatError(f"collision: expected 1 to 12 convex hulls, got {len(self.collision)}")
        if self.grip is not None:
            try:
                self.reference.replace(hand_rot=self.grip)
            except MotionFormatError as exc:
                raise TaskFormatError(f"grip.npz: {str(exc).replace('hand_rot: ', '', 1)}") from None
        if self.drive is not None:
            self._validate_drive()

    def _validate_drive(self) -> None:
        d, r = self.drive, self.reference
        if d.num_frames != r.num_frames or abs(d.fps - r.fps) > 1e-9 or not d.has_rotations:
            raise TaskFormatError(
                f"drive.npz: expected {r.num_frames} frames at {r.fps:g} fps with rotations, got {d.num_frames} at {d.fps:g}"
            )
        for key in ("root_pos", "object_pos", "object_rot"):
            if getattr(d, key) is None or not np.allclose(getattr(d, key), getattr(r, key), atol=1e-5):
                raise TaskFormatError(f"drive.npz: {key} differs from the reference's (the drive moves the body's hinges only)")

    @property
    def drive_or_reference(self) -> HOIMotion:
        """The motion the body's PD targets follow and episodes start in: ``drive`` where given, else the reference."""
        return self.drive if self.drive is not None else self.reference

    @property
    def finger_targets(self) -> np.ndarray:
        """(T, 30, 4) the finger PD targets: ``grip`` where given, else the reference's finger pose."""
        return self.grip if self.grip is not None else self.reference.hand_rot_or_relaxed

    # ------------------------------------------------------------------ serialisation
    def task_json(self) -> dict[str, Any]:
        return {
            "schema_version": SCHEMA_VERSION,
            "name": self.name,
            "prompt": self.prompt,
            "object": {
                "category": self.object_category,
                "scale": float(self.object_scale),
                "symmetry": self.symmetry,
                "mesh_hash": mesh_hash(self.object_mesh),
                "num_hulls": len(self.collision),
            },
            "contact": list(self.contact),
            "separate": list(self.separate),
            "hand_contact": dict(self.hand_contact),
            "fps": self.reference.fps,
            "num_frames": self.reference.num_frames,
            "milestone_frames": self.milestone_frames.tolist(),
            "provenance": self.provenance,
            # written only when there are any, so a bundle without keeps its content hash
            **({"supports": [b.as_dict() for b in self.supports]} if self.supports else {}),
        }

    def files(self) -> dict[str, bytes]:
        """Every identity file of the bundle, relative path -> bytes, as ``save`` writes them."""
        out = {
            "task.json": (json.dumps(self.task_json(), indent=2, sort_keys=True) + "\n").encode(),
            "reference.npz": self.reference.to_bytes(),
            "milestones.npz": self.milestones.to_bytes(),
            **({"drive.npz": self.drive.to_bytes()} if self.drive is not None else {}),
            "object.obj": _obj_bytes(self.object_mesh),
            **_texture_files(self.object_mesh),
        }
        for i, hull in enumerate(self.collision):
            out[f"collision/hull_{i:02d}.obj"] = _obj_bytes(hull)
        if self.grip is not None:
            out["grip.npz"] = write_npz_bytes({"hand_rot": np.asarray(self.grip, dtype=np.float32)})
        return out

    def content_hash(self) -> str:
        """SHA-256 over the bundle's identity files (everything but ``build_log.json``)."""
        h = hashlib.sha256()
        for rel, data in sorted(self.files().items()):
            h.update(rel.encode() + b"\0" + hashlib.sha256(data).digest())
        return h.hexdigest()[:32]

    def save(self, path: str | os.PathLike, build_log: dict | None = None) -> Path:
        """Write the bundle folder atomically (temp folder + rename); replaces an existing bundle."""
        files = dict(self.files())
        if build_log is not None:
            files["build_log.json"] = (json.dumps(build_log, indent=2, sort_keys=True) + "\n").encode()
        return atomic_write_folder(path, files)

    @classmethod
    def load(cls, path_or_name: str | os.PathLike) -> TaskBundle:
        """Load and validate a bundle from a folder or a registered task name."""
        path = find_task(path_or_name)
        meta = TaskHeader.read(path).raw
        motions = {}
        for key in ("reference", "milestones", "drive"):
            if key == "drive" and not (path / "drive.npz").is_file():
                continue
            try:
                motions[key] = HOIMotion.load(path / f"{key}.npz")
            except MotionFormatError as exc:
                raise TaskFormatError(str(exc)) from None
        hull_files = sorted((path / "collision").glob("hull_*.obj"))
        if not hull_files:
            raise TaskFormatError(f"{path / 'collision'}: no convex hulls (hull_00.obj ...)")
        obj = meta["object"]
        named = obj.get("num_hulls")
        if named is not None and named != len(hull_files):
            # A folder copied over an older build keeps that build's extra hulls, which would
            # collide as parts of the old object.
            raise TaskFormatError(
                f"{path / 'collision'}: task.json names {named} convex hulls, the folder holds {len(hull_files)} "
                f"({', '.join(f.name for f in hull_files)}); rebuild the bundle or remove the stale files"
            )
        try:
            return cls(
                name=meta["name"],
                prompt=meta["prompt"],
                object_category=obj.get("category", "unknown"),
                reference=motions["reference"],
                milestones=motions["milestones"],
                milestone_frames=np.asarray(meta["milestone_frames"], dtype=np.int64),
                object_mesh=_load_object(path / "object.obj"),
                collision=[_load_obj(f) for f in hull_files],
                contact=list(meta["contact"]),
                separate=list(meta["separate"]),
                hand_contact=dict(meta["hand_contact"]),
                object_scale=float(obj.get("scale", 1.0)),
                symmetry=obj.get("symmetry", {"type": "none"}),
                provenance=meta.get("provenance", {}),
                grip=_read_grip(path / "grip.npz"),
                drive=motions.get("drive"),
                supports=tuple(Support.from_dict(d) for d in meta.get("supports", [])),
            )
        except TaskFormatError as exc:
            raise TaskFormatError(f"{path}: {exc}") from None


def load_task(path_or_name: str | os.PathLike) -> TaskBundle:
    return TaskBundle.load(path_or_name)


def make_bundle(
    name: str,
    prompt: str,
    reference: HOIMotion,
    object_mesh: trimesh.Trimesh,
    object_category: str,
    contact: list[str],
    separate: list[str],
    hand_contact: dict[str, bool],
    num_milestones: int = 4,
    symmetry: dict[str, Any] | None = None,
    provenance: dict[str, Any] | None = None,
    grip: np.ndarray | None = None,
) -> TaskBundle:
    """A bundle from a reference motion and an object mesh: the general constructor (procedural
    tasks, tasks built from imported motions, tests).

    The milestones are ``num_milestones`` frames sampled uniformly from the reference; the hulls
    come from :func:`zerohoi_env.objects.convex_decomposition`.
    """
    if watertight_problems(object_mesh):
        raise ObjectMeshError(f"object_mesh: not watertight ({'; '.join(watertight_problems(object_mesh))})")
    frames = np.unique(np.linspace(0, reference.num_frames - 1, max(2, num_milestones)).round().astype(np.int64))
    milestones = HOIMotion(
        fps=reference.fps * (len(frames) - 1) / max(frames[-1] - frames[0], 1),
        root_pos=reference.root_pos[frames],
        local_rot=reference.local_rot[frames],
        object_pos=reference.object_pos[frames],
        object_rot=reference.object_rot[frames],
        meta={"kind": "milestones"},
    )
    return TaskBundle(
        name=name,
        prompt=prompt,
        object_category=object_category,
        reference=reference,
        milestones=milestones,
        milestone_frames=frames,
        object_mesh=object_mesh,
        collision=convex_decomposition(object_mesh),
        contact=contact,
        separate=separate,
        hand_contact=hand_contact,
        symmetry=symmetry or {"type": "none"},
        provenance=provenance or {"motion": {"backend": "procedural"}, "object": {"backend": "primitive"}},
        grip=grip,
    )
