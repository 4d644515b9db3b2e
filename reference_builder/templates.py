"""Procedural object templates at metric scale, and user meshes scaled to their category.

Every template is built from trimesh primitives united with manifold3d into one watertight solid,
remeshed to edges of at most ``max_edge_m`` (1 cm by default, so vertex-based contact tests such
as CHOIS's CP are meaningful) and coloured per vertex with a procedural texture: Voronoi cells of
random shades of the category's colour with dark borders, so that the 6-DoF matcher's SIFT finds
stable features on every side.

A user mesh (``load_user_template``) with a UV texture (OBJ+MTL+image, GLB/GLTF: what text-to-3D
tools and retrieval deliver) keeps that texture instead, at full resolution. The design: repair and
remeshing move, merge and split vertices, so the UVs are not pushed through them; the image is
kept as it is, and each finished face takes its three corner UVs from the nearest triangle of the
file's own surface (``transfer_uv``), stored as a ``zerohoi_env.objects.FaceTexture`` in
``mesh.metadata["texture"]`` (UVs per face corner, so the solid keeps one vertex per point across
seams). The rasteriser, the 6-DoF feature path and the bundle (``object.obj`` with ``vt`` corners,
``object.mtl``, ``texture.png``) read it from there; the vertex colours are the texture sampled at
the vertices, for readers of vertex colours only. A texture the file names but that cannot be read
is an error, never a silent fallback to the procedural texture.

Local frame of every template (stated once): metres, origin at the centre of the axis-aligned
bounding box, +z is the object's "up" where it has one, and the axes below per category.

| category   | size (metres)                                   | local axes                           | symmetry |
|------------|-------------------------------------------------|--------------------------------------|----------|
| guitar     | 1.03 long, body 0.38 wide, 0.10 thick           | neck towards +x, top face +z         | none (found: C2 about x) |
| barbell    | bar 1.80 x dia 0.03, plates dia 0.36 x 0.06     | bar along x                          | axial x + flip |
| umbrella   | 0.90 tall, canopy dia 0.85                      | shaft along z, canopy at +z          | axial z |
| microphone | 0.22 long, head dia 0.06                        | handle along z, head at +z           | axial z |
| chair      | 0.46 x 0.46 seat at 0.38 m, back to 0.83 m      | sitter faces +x, backrest at -x      | none |
| yoga_ball  | dia 0.55                                        |                                      | spherical |
| wooden_box | 0.45 x 0.35 x 0.30                              | longest side along x                 | D2 (4) |
| flag       | pole 1.50 x dia 0.03, cloth 0.60 x 0.40 at top  | pole along z, cloth towards +x       | none |
| mop        | pole 1.30 x dia 0.025, head 0.35 x 0.12 x 0.06  | pole along z, head at -z             | C2 about z |
| camera     | body 0.07 x 0.13 x 0.09, lens dia 0.07          | lens towards +x, width along y       | none |
| volleyball | dia 0.21                                        |                                      | spherical |
| box        | 0.30 cube                                       |                                      | octahedral (24) |
| cylinder   | dia 0.20 x 0.30                                 | axis along z                         | axial z + flip |
| sphere     | dia 0.30                                        |                                      | spherical |

``mesh.metadata["symmetry"]`` is a dict (the TaskBundle's ``symmetry`` field): ``type`` is ``"none"``, ``"axial"``, ``"discrete"`` or
``"spherical"``; ``axis`` (3,) is the continuous rotation axis of an axial object; ``rotations`` is
the list of wxyz quaternions of the finite group of proper rotations that map the shape onto itself
(identity first; for an axial object, the rotations besides those about ``axis``, such as the
half-turn flip of a barbell). The texture is not symmetric; symmetry here is geometric, which is
what symmetry-aware pose errors need. ``mesh.metadata["size_m"]`` is the bounding-box extent and
``mesh.metadata["category"]`` the category name; ``mesh.metadata["frame_offset_m"]`` is the
translation from the builder's construction frame to the centred one (grasp points are written in
the construction frame).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh

from reference_builder import symmetry
from reference_builder.raster import sample_texture
from zerohoi_env import objects
from zerohoi_env import rotations as rot

CATEGORIES: tuple[str, ...] = (
    "guitar",
    "barbell",
    "umbrella",
    "microphone",
    "chair",
    "yoga_ball",
    "wooden_box",
    "flag",
    "mop",
    "camera",
    "volleyball",
    "box",
    "cylinder",
    "sphere",
)

_COLOURS: dict[str, tuple[int, int, int]] = {
    "guitar": (176, 112, 52),
    "barbell": (150, 150, 160),
    "umbrella": (40, 70, 170),
    "microphone": (110, 110, 125),
    "chair": (150, 100, 60),
    "yoga_ball": (90, 160, 200),
    "wooden_box": (190, 140, 80),
    "flag": (200, 40, 40),
    "mop": (120, 160, 90),
    "camera": (110, 105, 120),
    "volleyball": (230, 220, 120),
    "box": (180, 120, 70),
    "cylinder": (120, 140, 200),
    "sphere": (200, 120, 160),
}


class TemplateError(ValueError):
    """An unknown category or a user mesh that cannot serve as a template."""


@dataclass(frozen=True)
class Symmetry:
    type: str
    axis: tuple[float, float, float] | None = None
    rotations: tuple[tuple[float, float, float, float], ...] = ((1.0, 0.0, 0.0, 0.0),)
    group: str | None = None

    def as_dict(self) -> dict:
        out: dict = {"type": self.type, "rotations": [list(q) for q in self.rotations]}
        if self.axis is not None:
            out["axis"] = list(self.axis)
        if self.group is not None:
            out["group"] = self.group
        return out


def _half_turn(axis: tuple[float, float, float]) -> tuple[float, float, float, float]:
    q = rot.from_axis_angle(np.pi * np.asarray(axis, dtype=float))
    return tuple(float(x) for x in rot.positive_w(q))


_IDENTITY = (1.0, 0.0, 0.0, 0.0)
_D2 = (_IDENTITY, _half_turn((1, 0, 0)), _half_turn((0, 1, 0)), _half_turn((0, 0, 1)))


def octahedral_rotations() -> np.ndarray:
    """The 24 proper rotations of the cube as (24, 4) wxyz quaternions (identity first)."""
    mats = []
    for perm in ((0, 1, 2), (1, 2, 0), (2, 0, 1), (1, 0, 2), (0, 2, 1), (2, 1, 0)):
        for signs in np.ndindex(2, 2, 2):
            m = np.zeros((3, 3))
            for row, col in enumerate(perm):
                m[row, col] = 1.0 if signs[row] == 0 else -1.0
            if np.linalg.det(m) > 0:
                mats.append(m)
    return rot.positive_w(rot.from_matrix(np.array(mats)))


_SYMMETRY: dict[str, Symmetry] = {
    "guitar": Symmetry("none"),
    "barbell": Symmetry("axial", (1.0, 0.0, 0.0), (_IDENTITY, _half_turn((0, 0, 1))), "Dinf"),
    "umbrella": Symmetry("axial", (0.0, 0.0, 1.0), group="Cinf"),
    "microphone": Symmetry("axial", (0.0, 0.0, 1.0), group="Cinf"),
    "chair": Symmetry("none"),
    "yoga_ball": Symmetry("spherical"),
    "wooden_box": Symmetry("discrete", None, _D2, "D2"),
    "flag": Symmetry("none"),
    "mop": Symmetry("discrete", None, (_IDENTITY, _half_turn((0, 0, 1))), "C2"),
    "camera": Symmetry("none"),
    "volleyball": Symmetry("spherical"),
    "box": Symmetry("discrete", None, tuple(tuple(float(x) for x in q) for q in octahedral_rotations()), "O"),
    "cylinder": Symmetry("axial", (0.0, 0.0, 1.0), (_IDENTITY, _half_turn((1, 0, 0))), "Dinf"),
    "sphere": Symmetry("spherical"),
}


def _box(extents, center=(0, 0, 0)) -> trimesh.Trimesh:
    return trimesh.creation.box(extents=extents, transform=trimesh.transformations.translation_matrix(center))


def _cylinder(radius, height, center=(0, 0, 0), axis="z", sections=48) -> trimesh.Trimesh:
    mesh = trimesh.creation.cylinder(radius=radius, height=height, sections=sections)
    return _orient(mesh, axis, center)


def _cone(radius, height, base_z, sections=48) -> trimesh.Trimesh:
    mesh = trimesh.creation.cone(radius=radius, height=height, sections=sections)
    mesh.apply_translation((0.0, 0.0, base_z))
    return mesh


def _orient(mesh: trimesh.Trimesh, axis: str, center) -> trimesh.Trimesh:
    if axis == "x":
        mesh.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, (0, 1, 0)))
    elif axis == "y":
        mesh.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, (1, 0, 0)))
    mesh.apply_translation(center)
    return mesh


def _sphere(radius, center=(0, 0, 0), subdivisions=3) -> trimesh.Trimesh:
    mesh = trimesh.creation.icosphere(subdivisions=subdivisions, radius=radius)
    mesh.apply_translation(center)
    return mesh


def _union(parts: list[trimesh.Trimesh]) -> trimesh.Trimesh:
    if len(parts) == 1:
        return parts[0]
    return trimesh.boolean.union(parts, engine="manifold")


def _guitar() -> trimesh.Trimesh:
    thick = 0.10
    lower = _cylinder(0.19, thick, (-0.25, 0.0, 0.0))
    upper = _cylinder(0.145, thick, (-0.02, 0.0, 0.0))
    neck = _box((0.36, 0.05, 0.035), (0.27, 0.0, 0.0))
    head = _box((0.14, 0.085, 0.025), (0.52, 0.0, 0.0))
    return _union([lower, upper, neck, head])


def _barbell() -> trimesh.Trimesh:
    parts = [_cylinder(0.015, 1.80, axis="x")]
    for x in (-0.68, -0.62, 0.62, 0.68):
        parts.append(_cylinder(0.18 if abs(x) < 0.65 else 0.14, 0.06, (x, 0.0, 0.0), axis="x"))
    return _union(parts)


def _umbrella() -> trimesh.Trimesh:
    # The canopy is a thin spherical dome (a 5 mm shell), so the umbrella weighs what one does
    # (0.38 kg at the objects' 100 kg/m^3; a 1.5 cm shell made it 1.02 kg, with its centre of mass
    # 0.8 m above the grip: an inverted pendulum a one-handed grip could not hold upright).
    outer = _sphere(0.55, (0.0, 0.0, -0.2), subdivisions=4)
    inner = _sphere(0.545, (0.0, 0.0, -0.2), subdivisions=4)
    shell = trimesh.boolean.difference([outer, inner], engine="manifold")
    canopy = trimesh.boolean.intersection([shell, _box((1.2, 1.2, 0.4), (0.0, 0.0, 0.35))], engine="manifold")
    shaft = _cylinder(0.01, 0.90, (0.0, 0.0, -0.1), sections=16)
    grip = _cylinder(0.018, 0.14, (0.0, 0.0, -0.48), sections=16)
    return _union([canopy, shaft, grip])


def _microphone() -> trimesh.Trimesh:
    handle = trimesh.creation.cone(radius=0.022, height=0.30, sections=40)
    handle.apply_transform(trimesh.transformations.rotation_matrix(np.pi, (1, 0, 0)))
    handle.apply_translation((0.0, 0.0, 0.10))
    handle = trimesh.boolean.intersection([handle, _box((0.1, 0.1, 0.18), (0.0, 0.0, 0.01))], engine="manifold")
    head = _sphere(0.03, (0.0, 0.0, 0.11))
    return _union([handle, head])


CHAIR_SEAT_M = 0.38
"""Seat height of the chair template. The body's seated knee is at 0.458 m (its shin and foot) and
its thigh capsules are 7.5 cm thick, so a seat at the usual 0.45 m held the thighs 4.3 cm inside
its front edge; at 0.38 m they rest on it (``tests/reference_builder/test_primitives.py``)."""


def _chair() -> trimesh.Trimesh:
    seat = CHAIR_SEAT_M
    parts = [_box((0.46, 0.46, 0.04), (0.0, 0.0, seat - 0.02))]
    for x in (-0.2, 0.2):
        for y in (-0.2, 0.2):
            parts.append(_box((0.035, 0.035, seat - 0.02), (x, y, (seat - 0.02) / 2)))
    parts.append(_box((0.035, 0.46, 0.45), (-0.2125, 0.0, seat + 0.225)))
    return _union(parts)


def _flag() -> trimesh.Trimesh:
    pole = _cylinder(0.015, 1.50, (0.0, 0.0, 0.75))
    cloth = _box((0.60, 0.006, 0.40), (0.31, 0.0, 1.27))
    return _union([pole, cloth])


def _mop() -> trimesh.Trimesh:
    pole = _cylinder(0.0125, 1.30, (0.0, 0.0, 0.70))
    head = _box((0.35, 0.12, 0.06), (0.0, 0.0, 0.03))
    return _union([pole, head])


def _camera() -> trimesh.Trimesh:
    body = _box((0.07, 0.13, 0.09))
    lens = _cylinder(0.035, 0.08, (0.07, 0.02, 0.0), axis="x")
    grip = _box((0.03, 0.035, 0.09), (0.045, -0.05, 0.0))
    return _union([body, lens, grip])


_BUILDERS = {
    "guitar": _guitar,
    "barbell": _barbell,
    "umbrella": _umbrella,
    "microphone": _microphone,
    "chair": _chair,
    "yoga_ball": lambda: _sphere(0.275, subdivisions=4),
    "wooden_box": lambda: _box((0.45, 0.35, 0.30)),
    "flag": _flag,
    "mop": _mop,
    "camera": _camera,
    "volleyball": lambda: _sphere(0.105, subdivisions=3),
    "box": lambda: _box((0.30, 0.30, 0.30)),
    "cylinder": lambda: _cylinder(0.10, 0.30),
    "sphere": lambda: _sphere(0.15, subdivisions=3),
}


def procedural_colours(vertices: np.ndarray, base_rgb: tuple[int, int, int], seed: int, cell_m: float | None = None) -> np.ndarray:
    """(V, 4) uint8 RGBA: Voronoi cells of random shades of ``base_rgb`` with dark borders.

    Cell sites are drawn uniformly in the vertices' bounding box (padded by one cell) at about one
    site per ``cell_m``^3 (default: a twelfth of the largest extent, between 1.5 and 4 cm, so small
    objects get features too); the shades are seeded, so a category always looks the same.
    """
    vertices = np.asarray(vertices, dtype=np.float64)
    if cell_m is None:
        cell_m = float(np.clip(np.ptp(vertices, axis=0).max() / 12.0, 0.015, 0.04))
    rng = np.random.default_rng(seed)
    lo = vertices.min(axis=0) - cell_m
    hi = vertices.max(axis=0) + cell_m
    num_sites = int(np.clip(np.prod((hi - lo) / cell_m), 16, 20000))
    sites = rng.uniform(lo, hi, size=(num_sites, 3))
    shades = rng.uniform(0.35, 1.15, size=(num_sites, 1))
    hues = rng.normal(0.0, 25.0, size=(num_sites, 3))
    from scipy.spatial import cKDTree

    dist, idx = cKDTree(sites).query(vertices, k=2)
    colour = np.asarray(base_rgb, dtype=np.float64)[None] * shades[idx[:, 0]] + hues[idx[:, 0]]
    border = (dist[:, 1] - dist[:, 0]) < 0.12 * cell_m
    colour[border] *= 0.25
    rgba = np.empty((len(vertices), 4), dtype=np.uint8)
    rgba[:, :3] = np.clip(colour, 0, 255).astype(np.uint8)
    rgba[:, 3] = 255
    return rgba


def _category_seed(category: str) -> int:
    return int.from_bytes(category.encode("utf-8")[:8].ljust(8, b"\0"), "little") % (2**32)


def _refine(mesh: trimesh.Trimesh, max_edge_m: float) -> trimesh.Trimesh:
    """Split long edges with manifold3d first: the primitives' long sliver triangles (a 1.8 m bar
    side) would otherwise be split 4-to-1 over and over by ``objects.remesh`` (hundreds of
    thousands of faces); manifold's edge refinement grows linearly with the edge length."""
    import manifold3d

    solid = manifold3d.Manifold(
        manifold3d.Mesh(vert_properties=np.asarray(mesh.vertices, dtype=np.float32), tri_verts=np.asarray(mesh.faces, dtype=np.uint32))
    )
    out = solid.refine_to_length(max_edge_m).to_mesh()
    return trimesh.Trimesh(np.asarray(out.vert_properties)[:, :3].astype(np.float64), np.asarray(out.tri_verts), process=False)


@dataclass(frozen=True)
class SourceTexture:
    """A mesh's texture on its own surface (a file's, in the file's frame) and the corners' UVs."""

    vertices: np.ndarray  # (V, 3)
    faces: np.ndarray  # (F, 3)
    face_uv: np.ndarray  # (F, 3, 2)
    image: np.ndarray  # (H, W, 3) uint8


def _finish(
    mesh: trimesh.Trimesh, category: str, max_edge_m: float, source: SourceTexture | None = None, scale: float = 1.0
) -> trimesh.Trimesh:
    """Centre on the bounding box, remesh, colour and attach the metadata; with a ``source``
    texture (on the file's surface, which ``scale`` brings to the mesh's size), carry its UVs onto
    the remeshed faces."""
    mesh = trimesh.Trimesh(vertices=np.asarray(mesh.vertices, dtype=np.float64), faces=mesh.faces, process=False)
    offset = -mesh.bounds.mean(axis=0)
    mesh.apply_translation(offset)
    mesh = objects.remesh(_refine(mesh, max_edge_m), max_edge_m=max_edge_m)
    if source is None:
        colours = procedural_colours(mesh.vertices, _COLOURS.get(category, (160, 160, 160)), _category_seed(category))
        mesh.visual = trimesh.visual.ColorVisuals(mesh=mesh, vertex_colors=colours)
    else:
        attach_texture(mesh, source, scale, offset)
    mesh.metadata["category"] = category
    # the table's declaration plus the near-symmetries the finished shape shows (the guitar's
    # half-turn about its neck; any user mesh's own)
    mesh.metadata["symmetry"] = symmetry.with_geometric(_SYMMETRY.get(category, Symmetry("none")).as_dict(), mesh.vertices, mesh.faces)
    mesh.metadata["size_m"] = [float(x) for x in mesh.extents]
    mesh.metadata["frame_offset_m"] = [float(x) for x in offset]
    return mesh


def attach_texture(mesh: trimesh.Trimesh, source: SourceTexture, scale: float = 1.0, offset=(0.0, 0.0, 0.0)) -> None:
    """Give ``mesh`` (a repaired, remeshed copy of the ``source`` surface, which ``scale`` and then
    ``offset`` bring into the mesh's frame) the source's texture: the image as it is, each face's
    corner UVs from :func:`transfer_uv`, and the vertex colours that texture at the vertices."""
    face_uv = transfer_uv(source.vertices * scale + np.asarray(offset, np.float64), source.faces, source.face_uv, mesh)
    mesh.metadata[objects.TEXTURE_KEY] = objects.FaceTexture(source.image, face_uv)
    mesh.visual = trimesh.visual.ColorVisuals(mesh=mesh, vertex_colors=vertex_colours_from_texture(mesh))


def transfer_uv(source_vertices: np.ndarray, source_faces: np.ndarray, source_face_uv: np.ndarray, target: trimesh.Trimesh) -> np.ndarray:
    """(F, 3, 2) corner UVs of ``target`` (a repaired, remeshed copy of the source surface).

    Each target face takes its UVs from the one source triangle nearest its centroid, so that no
    face straddles a UV seam; its corners get that triangle's UVs at their barycentric coordinates
    (extrapolated a little for a corner just outside it, e.g. where repair moved a vertex).
    """
    src = trimesh.Trimesh(np.asarray(source_vertices, np.float64), np.asarray(source_faces, np.int64), process=False)
    _, _, tri = trimesh.proximity.closest_point(src, target.triangles_center)
    tri = np.repeat(tri, 3)
    with np.errstate(divide="ignore", invalid="ignore"):
        bary = trimesh.triangles.points_to_barycentric(src.triangles[tri], target.triangles.reshape(-1, 3))
    # a zero-area source triangle has no barycentrics: its corners' mean UV is as good as any
    bary[~np.all(np.isfinite(bary), axis=1)] = 1.0 / 3.0
    return np.einsum("nk,nkc->nc", bary, np.asarray(source_face_uv, np.float64)[tri]).reshape(-1, 3, 2)


def vertex_colours_from_texture(mesh: trimesh.Trimesh) -> np.ndarray:
    """(V, 4) uint8 RGBA: the texture at one corner's UV of every vertex (for readers of vertex
    colours only; a vertex on a seam takes the colour of one of its charts)."""
    texture = objects.mesh_texture(mesh)
    uv = np.zeros((len(mesh.vertices), 2))
    uv[np.asarray(mesh.faces).ravel()] = texture.face_uv.reshape(-1, 2)
    rgba = np.full((len(mesh.vertices), 4), 255, dtype=np.uint8)
    rgba[:, :3] = np.clip(sample_texture(texture.image, uv) + 0.5, 0, 255).astype(np.uint8)
    return rgba


def make_template(category: str, max_edge_m: float = 0.01) -> trimesh.Trimesh:
    """The procedural template of ``category`` (see the module table), watertight and textured."""
    if category not in _BUILDERS:
        raise TemplateError(f"unknown object category {category!r}; known categories: {', '.join(CATEGORIES)}")
    if not max_edge_m > 0:
        raise TemplateError(f"max_edge_m must be > 0, got {max_edge_m}")
    mesh = _BUILDERS[category]()
    if not mesh.is_watertight:
        raise TemplateError(f"internal error: the {category} template is not watertight")
    return _finish(mesh, category, max_edge_m)


def category_size_m(category: str) -> float:
    """The documented largest extent of a category's template, metres (bounding-box diagonal rule:
    a user mesh is scaled so that its largest extent matches this)."""
    if category not in _BUILDERS:
        raise TemplateError(f"unknown object category {category!r}; known categories: {', '.join(CATEGORIES)}")
    return float(max(_BUILDERS[category]().extents))


USER_SIZE_RANGE_M = (0.02, 3.0)
"""Plausible largest extent of a user mesh kept at its own scale (metres)."""


def source_texture(mesh: trimesh.Trimesh, path: str) -> SourceTexture | None:
    """The UV texture of a mesh on its own surface: an ``objects.FaceTexture`` (a finished template,
    a bundle's mesh) or, for a mesh as loaded from a file, trimesh's ``TextureVisuals``; None
    without one.

    The image is the base colour as it is; material tints (an MTL's ``Kd``, a glTF
    ``baseColorFactor``) are not applied.
    """
    texture = objects.mesh_texture(mesh)
    if texture is not None:
        return SourceTexture(np.asarray(mesh.vertices, np.float64).copy(), np.asarray(mesh.faces, np.int64), texture.face_uv, texture.image)
    visual = mesh.visual
    if getattr(visual, "kind", None) != "texture":
        return None
    material = visual.material
    image = getattr(material, "baseColorTexture", None) if hasattr(material, "baseColorTexture") else getattr(material, "image", None)
    if image is None:
        return None
    uv = np.asarray(visual.uv, dtype=np.float64)
    if uv.shape != (len(mesh.vertices), 2) or not np.all(np.isfinite(uv)):
        raise TemplateError(f"{path}: its texture coordinates are not one finite (u, v) per vertex (shape {uv.shape})")
    try:
        rgb = np.asarray(image.convert("RGB"), dtype=np.uint8)
    except OSError as exc:
        raise TemplateError(f"{path}: cannot decode its texture image ({exc})") from None
    faces = np.asarray(mesh.faces, np.int64)
    return SourceTexture(np.asarray(mesh.vertices, np.float64).copy(), faces, uv[faces], rgb)


def check_texture_files(path: str | Path) -> int:
    """How many texture images a mesh file names; raises TemplateError where an OBJ's material
    library or texture image is missing or unreadable (trimesh would load the mesh untextured
    with only a log line, and the fit would then match the wrong appearance)."""
    from PIL import Image, UnidentifiedImageError

    path = Path(path)
    suffix = path.suffix.lower()
    if suffix in (".glb", ".gltf"):
        return len(_gltf_json(path).get("images", []))
    if suffix != ".obj":
        return 0
    with open(path, errors="replace") as f:
        libs = [line.split(None, 1)[1].strip() for line in f if line.startswith("mtllib ") and len(line.split()) > 1]
    count = 0
    for lib in libs:
        mtl = path.parent / lib
        if not mtl.is_file():
            raise TemplateError(
                f"{path}: its material library {lib!r} is missing (looked for {mtl}); put it beside the OBJ or remove the mtllib line"
            )
        with open(mtl, errors="replace") as f:
            maps = [line.split()[-1] for line in f if line.strip().startswith("map_Kd ")]
        for name in maps:
            try:
                with Image.open(mtl.parent / name) as img:
                    img.verify()
            except (OSError, UnidentifiedImageError) as exc:
                raise TemplateError(f"{path}: texture {name!r} named by {mtl.name} cannot be read ({type(exc).__name__}: {exc})") from None
        count += len(maps)
    return count


def _gltf_json(path: Path) -> dict:
    """The JSON of a .gltf, or of a .glb's first chunk ({} where it cannot be read: the mesh
    loader then reports the file)."""
    import json
    import struct

    try:
        data = path.read_bytes()
        if path.suffix.lower() == ".glb":
            (length,) = struct.unpack("<I", data[12:16])
            data = data[20 : 20 + length]
        return json.loads(data)
    except (OSError, ValueError, struct.error):
        return {}


def read_user_mesh(path: str | Path) -> tuple[trimesh.Trimesh, SourceTexture | None]:
    """A user mesh file made watertight by ``objects.ensure_watertight``, in the file's frame and
    units, and its UV texture on the file's own surface (None without one; repair drops the UVs,
    so carry it onto the final surface with :func:`attach_texture`).

    Raises:
        TemplateError: unreadable or unrepairable mesh, or a texture the file names that is
            missing or cannot be decoded (never a silent untextured load).
    """
    named = check_texture_files(path)
    try:
        raw = objects.read_mesh(path)
        source = source_texture(raw, str(path))
        if named and source is None:
            raise TemplateError(f"{path}: names {named} texture image(s) but none could be decoded (corrupt or unsupported image data)")
        return objects.ensure_watertight(raw, name=str(path)), source
    except objects.ObjectMeshError as exc:
        raise TemplateError(f"cannot use {path} as an object mesh: {exc}") from None
    except TemplateError:
        raise
    except Exception as exc:  # trimesh and pymeshlab raise many types for unreadable files
        raise TemplateError(f"cannot read object mesh {path}: {type(exc).__name__}: {exc}".replace("\n", " ")) from None


def load_user_template(path: str, category: str | None = None, keep_scale: bool = False, max_edge_m: float = 0.01) -> trimesh.Trimesh:
    """A user mesh as a template: repaired by ``objects.ensure_watertight``, scaled so that its
    largest extent matches its category's template (unless ``keep_scale``), centred and remeshed.

    Appearance: a mesh with a UV texture (OBJ+MTL+image, GLB/GLTF) keeps it at full resolution as
    an ``objects.FaceTexture``. Repair and remeshing move and split vertices, so the UVs are not
    carried through them: the texture's image is kept as it is and each remeshed face takes its
    corner UVs from the nearest triangle of the file's own surface (``transfer_uv``); the vertex
    colours are that texture at the vertices. A mesh without one gets the procedural texture.
    """
    mesh, source = read_user_mesh(path)
    scale = "file"
    factor = 1.0
    if category is not None and not keep_scale and category in _BUILDERS:
        target = category_size_m(category)
        factor = target / float(max(mesh.extents))
        mesh.apply_scale(factor)
        scale = f"the {category} template's largest extent ({target:.3f} m)"
    elif not keep_scale:
        # No template to scale to (any category name goes with a mesh): the file's own scale,
        # which must then be a plausible size in metres (--keep-scale takes it as it is).
        largest = float(max(mesh.extents))
        if not USER_SIZE_RANGE_M[0] <= largest <= USER_SIZE_RANGE_M[1]:
            what = f"category {category!r} has no template to scale it to"
            raise TemplateError(
                f"{path}: its largest extent is {largest:.4g} units and {what}; save the mesh in metres "
                f"(largest extent {USER_SIZE_RANGE_M[0]}..{USER_SIZE_RANGE_M[1]} m) or name a known --category to scale it to"
            )
    finished = _finish(mesh, category or "user", max_edge_m, source, factor)
    finished.metadata["source"] = str(path)
    finished.metadata["scale_source"] = scale
    finished.metadata["appearance"] = "file texture" if source is not None else "procedural"
    return finished
