"""Signed distance to an object mesh: an exact point query and a cached grid for fast lookups.

Sign convention: negative inside the object, positive outside, metres, in the mesh's own frame.

:func:`signed_distance` is exact for a closed, consistently oriented mesh: the nearest triangle is
found among candidates from a KD-tree of triangle centroids, widening the candidate set until the
answer is certified by the bound |p - centroid| - circumradius. Certification is required only
within ``exact_band_m`` of the surface (3 cm by default, deeper than hands penetrate); farther
out the best of the 16 nearest-centroid triangles is taken, which errs by at most the largest
triangle circumradius and in practice by far less. The closest point on the triangle is
classified as lying in a face, on an edge or on a vertex, and the sign comes from the matching
angle-weighted pseudo-normal (Baerentzen & Aanaes, 2005), which is exact where a face normal alone
fails at edges and corners. It is vectorised, but trimesh's ray-based inside test is far too slow
for hundreds of frames; hence :class:`GridSDF`, the approach of CHOIS's penetration metric: the
exact distances are sampled once per object on a regular grid, cached on disk by content hash,
and looked up by trilinear interpolation. Outside the grid the border value is used (CHOIS's
``padding_mode='border'``); the grid is padded so that its border lies outside the object, hence
such points read as outside.
"""

from __future__ import annotations

import os
import tempfile
from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.ndimage import map_coordinates
from scipy.spatial import cKDTree

from zerohoi_env import objects

GRID_SDF_VERSION = 1


def check_mesh(mesh, name: str = "object_mesh"):
    """``mesh`` if it is a non-empty closed trimesh; a ``ValueError`` naming ``name`` otherwise."""
    import trimesh

    if not isinstance(mesh, trimesh.Trimesh):
        raise ValueError(f"{name} must be a trimesh.Trimesh, got {type(mesh).__name__}")
    if len(mesh.faces) == 0 or len(mesh.vertices) == 0:
        raise ValueError(f"{name} is empty (no faces)")
    if not np.all(np.isfinite(mesh.vertices)):
        raise ValueError(f"{name} has NaN or inf vertices")
    if not mesh.is_watertight:
        raise ValueError(f"{name} must be closed (watertight); repair it with zerohoi_env.objects.load_mesh")
    return mesh


def cache_dir() -> Path:
    """Where metric caches live: ``metrics/`` under the project's cache (:func:`objects.cache_dir`)."""
    return objects.cache_dir() / "metrics"


_ALL_CACHES: list = []


def clear_memory_caches() -> None:
    """Forget every in-memory metric cache (voxels, grid SDFs, distance structures, loaded meshes);
    the disk caches stay."""
    for cache in _ALL_CACHES:
        cache.clear()


class LRUCache(OrderedDict):
    """A small in-memory cache that forgets the least recently used entry beyond ``maxsize``."""

    def __init__(self, maxsize: int = 32):
        super().__init__()
        self.maxsize = maxsize
        _ALL_CACHES.append(self)

    def get(self, key, default=None):
        if key in self:
            self.move_to_end(key)
            return self[key]
        return default

    def put(self, key, value) -> None:
        self[key] = value
        self.move_to_end(key)
        while len(self) > self.maxsize:
            self.popitem(last=False)


def atomic_save_npz(path: Path, **arrays: np.ndarray) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".npz.tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            np.savez(f, **arrays)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


# --------------------------------------------------------------------------- exact queries
def _closest_on_triangles(p: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray):
    """Closest points on triangles (Ericson, Real-Time Collision Detection 5.1.5), batched.

    Returns the closest points (..., 3) and the feature each lies on: 0 face interior, 1/2/3 the
    vertices a/b/c, 4/5/6 the edges ab/bc/ca.
    """
    def dot(u, v):
        return np.einsum("...i,...i->...", u, v)

    ab, ac, ap = b - a, c - a, p - a
    d1, d2 = dot(ab, ap), dot(ac, ap)
    bp = p - b
    d3, d4 = dot(ab, bp), dot(ac, bp)
    cp = p - c
    d5, d6 = dot(ab, cp), dot(ac, cp)
    vc = d1 * d4 - d3 * d2
    vb = d5 * d2 - d1 * d6
    va = d3 * d6 - d5 * d4

    q = np.empty(np.broadcast_shapes(p.shape, a.shape))
    feature = np.zeros(q.shape[:-1], dtype=np.int8)
    done = np.zeros(q.shape[:-1], dtype=bool)

    def assign(mask, point, code):
        m = mask & ~done
        q[m] = point[m] if point.shape == q.shape else np.broadcast_to(point, q.shape)[m]
        feature[m] = code
        done[m] = True

    with np.errstate(divide="ignore", invalid="ignore"):
        assign((d1 <= 0) & (d2 <= 0), a, 1)
        assign((d3 >= 0) & (d4 <= d3), b, 2)
        v = d1 / (d1 - d3)
        assign((vc <= 0) & (d1 >= 0) & (d3 <= 0), a + v[..., None] * ab, 4)
        assign((d6 >= 0) & (d5 <= d6), c, 3)
        w = d2 / (d2 - d6)
        assign((vb <= 0) & (d2 >= 0) & (d6 <= 0), a + w[..., None] * ac, 6)
        w = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        assign((va <= 0) & ((d4 - d3) >= 0) & ((d5 - d6) >= 0), b + w[..., None] * (c - b), 5)
        denom = 1.0 / (va + vb + vc)
        face = a + ab * (vb * denom)[..., None] + ac * (vc * denom)[..., None]
    assign(np.ones_like(done), face, 0)
    return q, feature


class MeshDistance:
    """Exact signed distance queries against one closed mesh (its own frame, metres)."""

    def __init__(self, mesh, name: str = "object_mesh", exact_band_m: float = 0.03):
        mesh = check_mesh(mesh, name)
        self.exact_band_m = float(exact_band_m)
        self.triangles = np.asarray(mesh.triangles, dtype=np.float64)  # (F, 3, 3)
        faces = np.asarray(mesh.faces)
        normals = np.asarray(mesh.face_normals, dtype=np.float64)
        centroids = self.triangles.mean(axis=1)
        self.radius_max = float(np.linalg.norm(self.triangles - centroids[:, None], axis=-1).max())
        self.tree = cKDTree(centroids)
        vertex_normals = np.zeros((len(mesh.vertices), 3))
        np.add.at(vertex_normals, faces.ravel(), (normals[:, None, :] * np.asarray(mesh.face_angles)[:, :, None]).reshape(-1, 3))
        edges = np.asarray(mesh.faces_unique_edges)  # (F, 3): edges (0,1), (1,2), (2,0) of each face
        edge_normals = np.zeros((len(mesh.edges_unique), 3))
        np.add.at(edge_normals, edges.ravel(), np.repeat(normals, 3, axis=0))
        # Pseudo-normal per (face, feature code) in the order of _closest_on_triangles' codes.
        self.pseudo = np.stack(
            [normals, vertex_normals[faces[:, 0]], vertex_normals[faces[:, 1]], vertex_normals[faces[:, 2]],
             edge_normals[edges[:, 0]], edge_normals[edges[:, 1]], edge_normals[edges[:, 2]]],
            axis=1,
        )

    def signed_distance(self, points: np.ndarray, chunk: int = 8192) -> np.ndarray:
        """(N,) signed distances of points (N, 3); negative inside."""
        points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        out = np.empty(points.shape[0])
        for start in range(0, points.shape[0], chunk):
            out[start:start + chunk] = self._chunk(points[start:start + chunk])
        return out

    def _chunk(self, points: np.ndarray) -> np.ndarray:
        num_faces = self.triangles.shape[0]
        result = np.empty(points.shape[0])
        todo = np.arange(points.shape[0])
        k = min(16, num_faces)
        while todo.size:
            dist_c, idx = self.tree.query(points[todo], k=k)
            dist_c, idx = dist_c.reshape(todo.size, k), idx.reshape(todo.size, k)
            p = points[todo][:, None, :]
            tri = self.triangles[idx]
            q, feature = _closest_on_triangles(p, tri[:, :, 0], tri[:, :, 1], tri[:, :, 2])
            d = np.linalg.norm(p - q, axis=-1)
            best = np.argmin(d, axis=1)
            rows = np.arange(todo.size)
            d_best = d[rows, best]
            # No triangle outside the k candidates can be nearer than this bound.
            certified = (k >= num_faces) | (dist_c[:, -1] - self.radius_max >= d_best) | (d_best > self.exact_band_m)
            normal = self.pseudo[idx[rows, best], feature[rows, best]]
            side = np.einsum("ni,ni->n", points[todo] - q[rows, best], normal)
            sd = np.where(side < 0, -d_best, d_best)
            result[todo[certified]] = sd[certified]
            todo = todo[~certified]
            k = min(4 * k, num_faces)
        return result


_DISTANCE = LRUCache(maxsize=16)


def mesh_distance(mesh) -> MeshDistance:
    """The :class:`MeshDistance` of ``mesh``, kept in memory by content hash."""
    key = objects.mesh_hash(check_mesh(mesh))
    found = _DISTANCE.get(key)
    if found is None:
        found = MeshDistance(mesh)
        _DISTANCE.put(key, found)
    return found


def signed_distance(mesh, points: np.ndarray) -> np.ndarray:
    """Exact signed distances (N,) of points (N, 3) to a closed mesh, metres, negative inside."""
    points = np.asarray(points, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 3 or not np.all(np.isfinite(points)):
        raise ValueError(f"points must be a finite (N, 3) array, got shape {points.shape}")
    return mesh_distance(mesh).signed_distance(points)


# --------------------------------------------------------------------------- grid
@dataclass(frozen=True)
class SDFGridConfig:
    """Resolution of the cached grid SDF.

    ``spacing_m`` is the wanted node spacing; it grows when the object would need more than
    ``max_nodes_per_axis`` nodes along its longest side (CHOIS samples 256 nodes over the object
    offline; 64 keeps the cold build to seconds here). ``pad_cells`` empty cells surround the
    object so that the border lies outside it.
    """

    spacing_m: float = 0.005
    max_nodes_per_axis: int = 64
    pad_cells: int = 2


@dataclass(frozen=True)
class GridSDF:
    """A signed-distance grid in the object's frame: node (i, j, k) is at ``origin + spacing * (i, j, k)``."""

    origin: np.ndarray
    spacing_m: float
    values: np.ndarray

    def __call__(self, points: np.ndarray) -> np.ndarray:
        """Trilinear signed distances of points (..., 3) in the object frame; border value outside."""
        points = np.asarray(points, dtype=np.float64)
        coords = ((points.reshape(-1, 3) - self.origin) / self.spacing_m).T
        return map_coordinates(self.values, coords, order=1, mode="nearest").reshape(points.shape[:-1])

    @classmethod
    def build(cls, mesh, config: SDFGridConfig = SDFGridConfig()) -> "GridSDF":
        mesh = check_mesh(mesh)
        lo, hi = np.asarray(mesh.bounds[0], float), np.asarray(mesh.bounds[1], float)
        inner = max(config.max_nodes_per_axis - 1 - 2 * config.pad_cells, 1)
        spacing = max(config.spacing_m, float((hi - lo).max()) / inner)
        counts = np.ceil((hi - lo) / spacing).astype(int) + 1 + 2 * config.pad_cells
        origin = lo - config.pad_cells * spacing
        axes = [origin[i] + spacing * np.arange(counts[i]) for i in range(3)]
        nodes = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
        values = MeshDistance(mesh).signed_distance(nodes).reshape(tuple(counts))
        return cls(origin=origin, spacing_m=float(spacing), values=values)


_MEMORY = LRUCache(maxsize=32)


def grid_sdf(mesh, config: SDFGridConfig = SDFGridConfig(), use_disk_cache: bool = True) -> GridSDF:
    """The grid SDF of ``mesh``, from memory, the disk cache (keyed by content hash) or built."""
    key = (objects.mesh_hash(check_mesh(mesh)), config, GRID_SDF_VERSION)
    if key in _MEMORY:
        return _MEMORY.get(key)
    path = cache_dir() / f"sdf_v{GRID_SDF_VERSION}_{key[0]}_{config.spacing_m:g}_{config.max_nodes_per_axis}_{config.pad_cells}.npz"
    sdf = None
    if use_disk_cache and path.exists():
        try:
            with np.load(path, allow_pickle=False) as data:
                sdf = GridSDF(origin=data["origin"], spacing_m=float(data["spacing_m"]), values=data["values"])
        except (OSError, ValueError, KeyError):
            sdf = None  # a corrupt or foreign cache file is rebuilt below
    if sdf is None:
        sdf = GridSDF.build(mesh, config)
        if use_disk_cache:
            atomic_save_npz(path, origin=sdf.origin, spacing_m=np.float64(sdf.spacing_m), values=sdf.values)
    _MEMORY.put(key, sdf)
    return sdf
