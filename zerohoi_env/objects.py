"""Object templates: loading, watertight repair, remeshing, convex decomposition, mass properties.

An object mesh lives in its own local frame (metres); a pose maps it to the world as
``world = R(q) @ v + p``. Templates are remeshed to a bounded edge length (1 cm by default) so that
vertex-based contact tests (CHOIS's CP) are meaningful, and decomposed into at most 12 convex hulls
for collision (the source paper's limit). Decompositions are cached on disk by content hash.
"""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh

from zerohoi_env.io import atomic_write_bytes, read_npz_file, write_npz_bytes

OBJECT_DENSITY_KG_M3 = 100.0
"""The source paper's object density (its physics table)."""
FLOOR_FRICTION = {"mop": 0.2}
"""Friction of an object category's contacts with the floor where it is not the model's 1.0 (the
paper's, for every contact): a mop's head is a wet pad made to glide (lubricated sliding, 0.1-0.3).
At 1.0 the hands' few centimetres of tracking error press the 0.3 kg mop into the floor with 10-50 N,
and the drag turns it in the hands: root-held PD playback keeps it 32 of 105 frames, at 0.2 the
whole clip (3.3 cm at most; 0.3: 81 frames, 0.1: 2.9 cm; ``benchmarks/README.md``). Used by
``SimConfig.object_floor_friction`` (the v3 env)."""
MAX_HULLS = 12
DEFAULT_MAX_EDGE_M = 0.01
MESH_SUFFIXES = (".obj", ".ply", ".stl", ".glb", ".gltf", ".off")


class ObjectMeshError(ValueError):
    """An object mesh is unreadable, empty, or cannot be made watertight."""


@dataclass(frozen=True)
class MassProperties:
    mass_kg: float
    com: np.ndarray  # (3,) centre of mass in the mesh frame, metres
    inertia: np.ndarray  # (3, 3) about the centre of mass, mesh-frame axes, kg m^2
    volume_m3: float


def cache_dir() -> Path:
    """Where content-hashed caches live: ``$ZEROHOI_CACHE`` or ``~/.cache/zerohoi``."""
    return Path(os.environ.get("ZEROHOI_CACHE", Path.home() / ".cache" / "zerohoi"))


def mesh_hash(mesh: trimesh.Trimesh) -> str:
    """Content hash of a mesh's geometry (vertices at float32 precision and faces)."""
    h = hashlib.sha256()
    h.update(np.ascontiguousarray(mesh.vertices, dtype=np.float32).tobytes())
    h.update(np.ascontiguousarray(mesh.faces, dtype=np.int64).tobytes())
    return h.hexdigest()[:32]


TEXTURE_KEY = "texture"
"""Where a mesh keeps its :class:`FaceTexture`: ``mesh.metadata[TEXTURE_KEY]``."""


@dataclass(frozen=True, eq=False)
class FaceTexture:
    """A UV texture on a solid whose vertices are shared across UV seams.

    A watertight mesh cannot carry one UV per vertex (a vertex on a seam has a UV in each chart it
    borders), so the UVs belong to the face corners, as in an OBJ's ``f v/vt`` indices.
    ``image`` (H, W, 3) uint8 has row 0 at the top, as image files store it; ``face_uv`` (F, 3, 2)
    follows OBJ/OpenGL: u to the right, v up (v = 0 is the bottom row), repeating outside [0, 1].
    """

    image: np.ndarray
    face_uv: np.ndarray

    def __post_init__(self) -> None:
        image = np.asarray(self.image)
        uv = np.asarray(self.face_uv, dtype=np.float64)
        if image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] != 3 or min(image.shape[:2]) < 1:
            raise ObjectMeshError(f"texture image: expected an (H, W, 3) uint8 array, got {image.dtype} {image.shape}")
        if uv.ndim != 3 or uv.shape[1:] != (3, 2):
            raise ObjectMeshError(f"texture face_uv: expected shape (F, 3, 2), got {uv.shape}")
        if not np.all(np.isfinite(uv)):
            raise ObjectMeshError("texture face_uv: contains NaN or inf")
        object.__setattr__(self, "image", image)
        object.__setattr__(self, "face_uv", uv)


def mesh_texture(mesh: trimesh.Trimesh) -> FaceTexture | None:
    """The mesh's :class:`FaceTexture`, or None (vertex colours or no appearance at all)."""
    texture = mesh.metadata.get(TEXTURE_KEY)
    if texture is None:
        return None
    if not isinstance(texture, FaceTexture):
        raise ObjectMeshError(f"mesh.metadata[{TEXTURE_KEY!r}]: expected a FaceTexture, got {type(texture).__name__}")
    if len(texture.face_uv) != len(mesh.faces):
        # a face edit after texturing (remesh, repair) would silently scramble the appearance
        raise ObjectMeshError(f"texture: {len(texture.face_uv)} faces of UVs for a mesh of {len(mesh.faces)} faces")
    return texture


def watertight_problems(mesh: trimesh.Trimesh) -> list[str]:
    """Why a mesh is not a closed, consistently oriented solid (empty list when it is)."""
    problems = []
    if len(mesh.faces) == 0:
        return ["it has no faces"]
    edges = mesh.edges_sorted
    _, counts = np.unique(edges, axis=0, return_counts=True)
    open_edges = int(np.sum(counts == 1))
    if open_edges:
        problems.append(f"{open_edges} boundary edges (holes)")
    if np.any(counts > 2):
        problems.append(f"{int(np.sum(counts > 2))} non-manifold edges")
    if not problems and not mesh.is_winding_consistent:
        problems.append("inconsistent face winding")
    if not problems and mesh.volume <= 0:
        problems.append("faces point inwards (negative volume)")
    return problems


def repair_mesh(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """Merge close vertices, drop duplicate faces, fix non-manifold edges, close holes and
    re-orient faces outwards (pymeshlab, then trimesh for what pymeshlab leaves open)."""
    import pymeshlab

    ms = pymeshlab.MeshSet()
    try:
        ms.add_mesh(
            pymeshlab.Mesh(vertex_matrix=np.asarray(mesh.vertices, dtype=np.float64), face_matrix=np.asarray(mesh.faces, dtype=np.int32))
        )
        ms.meshing_merge_close_vertices(threshold=pymeshlab.PercentageValue(0.01))
        ms.meshing_remove_duplicate_faces()
        ms.meshing_remove_unreferenced_vertices()
        ms.meshing_repair_non_manifold_edges()
        ms.meshing_close_holes(maxholesize=max(30, len(mesh.faces) // 10))
    except pymeshlab.PyMeshLabException as exc:
        raise ObjectMeshError(f"mesh repair failed in pymeshlab: {exc}") from None
    try:
        ms.meshing_re_orient_faces_coherently()
    except pymeshlab.PyMeshLabException:
        pass  # orientation needs a manifold mesh; trimesh's fix_normals below still tries
    out = ms.current_mesh()
    repaired = trimesh.Trimesh(out.vertex_matrix(), out.face_matrix(), process=True)
    # A flat result (a sheet closed onto itself) has zero volume: trimesh's centre-of-mass
    # division then warns; the caller's watertightness check refuses such a mesh with a reason.
    with np.errstate(divide="ignore", invalid="ignore"):
        if not repaired.is_watertight:
            trimesh.repair.fill_holes(repaired)
        trimesh.repair.fix_normals(repaired)
    return repaired


def read_mesh(path: str | os.PathLike, error: type[Exception] = ObjectMeshError, process: bool = True) -> trimesh.Trimesh:
    """The triangle mesh in a file, as stored (``process=False`` keeps vertex order), or ``error``
    saying why there is none (missing, unreadable, no triangles). No repair, no scaling."""
    path = Path(path)
    if not path.is_file():
        raise error(f"{path}: no such mesh file")
    try:
        mesh = trimesh.load(path, force="mesh", process=process)
    except Exception as exc:  # trimesh raises many types for unreadable files
        raise error(f"{path}: cannot read mesh ({type(exc).__name__}: {exc})") from None
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise error(f"{path}: the file holds no triangle geometry")
    return mesh


def load_mesh(path: str | os.PathLike, scale: float = 1.0, repair: bool = True) -> trimesh.Trimesh:
    """Load any mesh trimesh reads (obj, ply, stl, glb, off), scaled by ``scale`` to metres, and make
    sure it is watertight: repaired with pymeshlab when ``repair``, otherwise refused.

    Raises:
        ObjectMeshError: missing or unreadable file, no geometry, or not repairable to watertight.
    """
    if not (np.isfinite(scale) and scale > 0):
        raise ObjectMeshError(f"scale: expected a positive number, got {scale!r}")
    mesh = read_mesh(path)
    mesh.apply_scale(scale)
    return ensure_watertight(mesh, repair=repair, name=str(path))


def ensure_watertight(mesh: trimesh.Trimesh, repair: bool = True, name: str = "mesh") -> trimesh.Trimesh:
    """The mesh itself when it is a closed solid, else its pymeshlab repair, else ObjectMeshError."""
    problems = watertight_problems(mesh)
    if not problems:
        return mesh
    if not repair:
        raise ObjectMeshError(f"{name}: not watertight: {'; '.join(problems)} (repair disabled)")
    repaired = repair_mesh(mesh)
    remaining = watertight_problems(repaired)
    if remaining:
        raise ObjectMeshError(f"{name}: not watertight ({'; '.join(problems)}) and repair failed: {'; '.join(remaining)}")
    return repaired


def remesh(mesh: trimesh.Trimesh, max_edge_m: float = DEFAULT_MAX_EDGE_M) -> trimesh.Trimesh:
    """Subdivide faces until no edge is longer than ``max_edge_m`` (the shape is unchanged)."""
    if not max_edge_m > 0:
        raise ValueError(f"max_edge_m: expected a positive length, got {max_edge_m!r}")
    vertices, faces = trimesh.remesh.subdivide_to_size(mesh.vertices, mesh.faces, max_edge=max_edge_m, max_iter=20)
    return trimesh.Trimesh(vertices, faces, process=True)


def mass_properties(mesh: trimesh.Trimesh, density_kg_m3: float = OBJECT_DENSITY_KG_M3) -> MassProperties:
    """Mass, centre of mass and inertia (about the COM) of a closed mesh at a uniform density."""
    if watertight_problems(mesh):
        raise ObjectMeshError(f"mass_properties: mesh is not watertight ({'; '.join(watertight_problems(mesh))})")
    props = mesh.mass_properties
    return MassProperties(
        mass_kg=float(props["mass"]) * density_kg_m3,
        com=np.asarray(props["center_mass"], dtype=np.float64),
        inertia=np.asarray(props["inertia"], dtype=np.float64) * density_kg_m3,
        volume_m3=float(props["volume"]),
    )


def _hulls_from_arrays(members: dict[str, np.ndarray]) -> list[trimesh.Trimesh]:
    counts_v, counts_f = members["vertex_counts"], members["face_counts"]
    v_split = np.split(members["vertices"].astype(np.float64), np.cumsum(counts_v)[:-1])
    f_split = np.split(members["faces"], np.cumsum(counts_f)[:-1])
    return [trimesh.Trimesh(v, f, process=False) for v, f in zip(v_split, f_split)]


def decomposition_cache_path(mesh: trimesh.Trimesh, max_hulls: int = MAX_HULLS, threshold: float = 0.05) -> Path:
    return cache_dir() / "hulls" / f"{mesh_hash(mesh)}-{max_hulls}-{threshold:g}.npz"


def convex_decomposition(
    mesh: trimesh.Trimesh, max_hulls: int = MAX_HULLS, threshold: float = 0.05, seed: int = 0
) -> list[trimesh.Trimesh]:
    """Approximate convex decomposition into at most ``max_hulls`` hulls (CoACD), cached on disk.

    A mesh that is already convex (volume within 0.1 % of its hull's) is returned as its one hull
    without running CoACD.
    """
    if max_hulls < 1:
        raise ValueError(f"max_hulls: expected at least 1, got {max_hulls}")
    hull = mesh.convex_hull
    if mesh.volume >= 0.999 * hull.volume:
        return [hull]
    path = decomposition_cache_path(mesh, max_hulls, threshold)
    if path.is_file():
        return _hulls_from_arrays(read_npz_file(path, ObjectMeshError))
    import coacd

    coacd.set_log_level("error")
    parts = coacd.run_coacd(
        coacd.Mesh(np.asarray(mesh.vertices), np.asarray(mesh.faces)),
        threshold=threshold,
        max_convex_hull=max_hulls,
        seed=seed,
    )
    hulls = [trimesh.Trimesh(v, f, process=True).convex_hull for v, f in parts]
    atomic_write_bytes(
        path,
        write_npz_bytes(
            {
                "vertices": np.concatenate([h.vertices for h in hulls]).astype(np.float64),
                "faces": np.concatenate([h.faces for h in hulls]).astype(np.int64),
                "vertex_counts": np.array([len(h.vertices) for h in hulls]),
                "face_counts": np.array([len(h.faces) for h in hulls]),
            }
        ),
    )
    return hulls
