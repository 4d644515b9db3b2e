"""Signed distance to an object mesh: an exact point query and a cached grid for fast lookups.

Sign convention: negative inside the object, positive outside, metres, in the mesh's own frame.

:func:`signed_distance` is exact for a closed, consistently oriented mesh wherever the point is
within ``exact_within_m`` of the surface (3 cm by default, deeper than hands penetrate): the
nearest triangle is found among the 8 with the nearest centroids (a KD-tree), and where the bound
|p - centroid| - largest circumradius cannot rule out the others, among every triangle whose
centroid lies within reach. Farther out the distance is the best of those 8 (an upper bound, off
by at most the largest circumradius) and the sign comes from a solid voxelisation. Within range,
the closest point on the triangle is classified as lying in a face, on an edge or on a vertex,
and the sign comes from the matching angle-weighted pseudo-normal (Baerentzen & Aanaes, 2005),
which is exact where a face normal alone fails at edges and corners.

The query is vectorised, and trimesh's ray-based inside test is far too slow for hundreds of
frames, but a few hundred thousand points still take seconds; hence :class:`GridSDF`, the
approach of CHOIS's penetration metric: distances are sampled once per object on a regular grid,
cached on disk by content hash, and looked up by trilinear interpolation. Outside the grid the border value is used (CHOIS's
``padding_mode='border'``); the grid is padded so that its border lies outside the object, hence
such points read as outside.
"""

from __future__ import annotations

import itertools
from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh
from scipy.ndimage import map_coordinates
from scipy.spatial import cKDTree

from metrics._validate import positive
from zerohoi_env import objects
from zerohoi_env.io import atomic_write_bytes, write_npz_bytes

GRID_SDF_VERSION = 2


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
    """Save arrays as a deterministic, pickle-free ``.npz``, atomically (the core's writers)."""
    atomic_write_bytes(path, write_npz_bytes(arrays))


def load_or_build_npz(path: Path, names: tuple[str, ...], build, use_disk_cache: bool = True) -> dict[str, np.ndarray]:
    """The arrays ``names`` from the cache file ``path``, or, where it is missing, corrupt or
    lacks one of them, ``build()`` (a dict of them), saved there atomically."""
    if use_disk_cache and path.exists():
        try:
            with np.load(path, allow_pickle=False) as data:
                return {name: data[name] for name in names}
        except (OSError, ValueError, KeyError):
            pass  # rebuilt below
    arrays = build()
    if use_disk_cache:
        atomic_save_npz(path, **arrays)
    return arrays


# --------------------------------------------------------------------------- exact queries
def closest_on_triangles(p: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray):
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
    # Regions in Ericson's order of tests (np.select takes the first that holds); the closest
    # point is a + v * ab + w * ac with (v, w) per region.
    conditions = [
        (d1 <= 0) & (d2 <= 0),  # vertex a
        (d3 >= 0) & (d4 <= d3),  # vertex b
        (vc <= 0) & (d1 >= 0) & (d3 <= 0),  # edge ab
        (d6 >= 0) & (d5 <= d6),  # vertex c
        (vb <= 0) & (d2 >= 0) & (d6 <= 0),  # edge ca
        (va <= 0) & ((d4 - d3) >= 0) & ((d5 - d6) >= 0),  # edge bc
    ]
    with np.errstate(divide="ignore", invalid="ignore"):
        t_ab = d1 / (d1 - d3)
        t_ac = d2 / (d2 - d6)
        t_bc = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        denom = 1.0 / (va + vb + vc)
        v = np.select(conditions, [0.0, 1.0, t_ab, 0.0, 0.0, 1.0 - t_bc], vb * denom)
        w = np.select(conditions, [0.0, 0.0, 0.0, 1.0, t_ac, t_bc], vc * denom)
    feature = np.select(conditions, [1, 2, 4, 3, 6, 5], 0).astype(np.int8)
    return a + v[..., None] * ab + w[..., None] * ac, feature


def pseudo_normals(mesh: trimesh.Trimesh) -> np.ndarray:
    """(F, 7, 3) angle-weighted pseudo-normals (Baerentzen & Aanaes, 2005) of each face's features,
    in the order of :func:`closest_on_triangles`' codes (face, vertices a/b/c, edges ab/bc/ca): for
    a closed, consistently oriented mesh, ``(p - q) . n`` at the feature holding p's closest
    surface point q is negative exactly when p is inside."""
    faces = np.asarray(mesh.faces)
    normals = np.asarray(mesh.face_normals, dtype=np.float64)
    vertex_normals = np.zeros((len(mesh.vertices), 3))
    np.add.at(vertex_normals, faces.ravel(), (normals[:, None, :] * np.asarray(mesh.face_angles)[:, :, None]).reshape(-1, 3))
    edges = np.asarray(mesh.faces_unique_edges)  # (F, 3): edges (0,1), (1,2), (2,0) of each face
    edge_normals = np.zeros((len(mesh.edges_unique), 3))
    np.add.at(edge_normals, edges.ravel(), np.repeat(normals, 3, axis=0))
    return np.stack(
        [
            normals,
            vertex_normals[faces[:, 0]],
            vertex_normals[faces[:, 1]],
            vertex_normals[faces[:, 2]],
            edge_normals[edges[:, 0]],
            edge_normals[edges[:, 1]],
            edge_normals[edges[:, 2]],
        ],
        axis=1,
    )


class MeshDistance:
    """Signed distance queries against one closed mesh (its own frame, metres).

    Exact (distance and sign) for every point whose distance to the surface is at most
    ``exact_within_m``; farther points get an upper bound of their distance (the nearest of the 8
    nearest-centroid triangles, off by at most the largest triangle circumradius) and their sign
    from a solid voxelisation at a quarter of that range, which cannot misclassify a point so far
    from the surface. Meshes with edges longer than ``max_edge_m`` are first split (the surface is
    unchanged), which keeps the centroid bounds tight.
    """

    def __init__(self, mesh, name: str = "object_mesh", exact_within_m: float = 0.03, max_edge_m: float = 0.02):
        self.mesh = check_mesh(mesh, name)
        self.exact_within_m = positive(exact_within_m, "exact_within_m")
        if float(mesh.edges_unique_length.max()) > max_edge_m:
            # Long thin triangles (fans, CAD meshes) would make every centroid bound loose; split
            # them (the surface is unchanged) so that the candidate searches stay local.
            vertices, faces = trimesh.remesh.subdivide_to_size(mesh.vertices, mesh.faces, max_edge=max_edge_m, max_iter=20)
            mesh = trimesh.Trimesh(vertices, faces, process=True)
        self.triangles = np.asarray(mesh.triangles, dtype=np.float64)  # (F, 3, 3)
        centroids = self.triangles.mean(axis=1)
        self.radius_max = float(np.linalg.norm(self.triangles - centroids[:, None], axis=-1).max())
        self.tree = cKDTree(centroids)
        self.pseudo = pseudo_normals(mesh)
        self._solid: dict[float, object] = {}

    def signed_distance(self, points: np.ndarray, exact_within_m: float | None = None, chunk: int = 8192) -> np.ndarray:
        """(N,) signed distances of points (N, 3); negative inside. ``exact_within_m`` overrides
        the range of exact answers for this call."""
        within = self.exact_within_m if exact_within_m is None else positive(exact_within_m, "exact_within_m")
        points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        out = np.empty(points.shape[0])
        for start in range(0, points.shape[0], chunk):
            out[start : start + chunk] = self._chunk(points[start : start + chunk], within)
        return out

    def _nearest(self, points: np.ndarray, tri_idx: np.ndarray, owner: np.ndarray, per_point: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """Signed and plain distance of each point to its nearest candidate triangle.

        ``tri_idx`` and ``owner`` list (triangle, point) candidate pairs, grouped by point; every
        point has at least one candidate.
        """
        p = points[owner]
        tri = self.triangles[tri_idx]
        q, feature = closest_on_triangles(p, tri[:, 0], tri[:, 1], tri[:, 2])
        d = np.linalg.norm(p - q, axis=-1)
        if per_point:  # a regular layout: ``per_point`` candidates for every point in turn
            first = np.arange(0, len(d), per_point) + d.reshape(-1, per_point).argmin(axis=1)
        else:
            order = np.lexsort((d, owner))
            first = order[np.flatnonzero(np.r_[True, owner[order][1:] != owner[order][:-1]])]
        side = np.einsum("ni,ni->n", p[first] - q[first], self.pseudo[tri_idx[first], feature[first]])
        return np.where(side < 0, -d[first], d[first]), d[first]

    def _chunk(self, points: np.ndarray, within: float) -> np.ndarray:
        num_faces = self.triangles.shape[0]
        k = min(8, num_faces)
        dist_c, idx = self.tree.query(points, k=k)
        dist_c, idx = dist_c.reshape(len(points), k), idx.reshape(len(points), k)
        sd, dist = self._nearest(points, idx.ravel(), np.repeat(np.arange(len(points)), k), per_point=k)
        # A triangle beyond the k nearest centroids is at least |p - c| - radius_max away. Where
        # that bound leaves room for one nearer than both the best found and ``within``, search
        # every triangle whose centroid lies within that reach.
        reach = np.minimum(dist, within)
        redo = np.flatnonzero((k < num_faces) & (dist_c[:, -1] - self.radius_max < reach))
        if redo.size:
            lists = self.tree.query_ball_point(points[redo], r=reach[redo] + self.radius_max)
            lengths = np.fromiter(map(len, lists), dtype=np.int64, count=len(lists))
            flat = np.fromiter(itertools.chain.from_iterable(lists), dtype=np.int64, count=int(lengths.sum()))
            # Never empty: the k nearest centroids lie within the reach by the condition above.
            sd[redo], dist[redo] = self._nearest(points[redo], flat, np.repeat(np.arange(redo.size), lengths))
        far = dist > within
        if far.any():
            sd[far] = np.where(self._inside_solid(points[far], within), -dist[far], dist[far])
        return sd

    def _inside_solid(self, points: np.ndarray, within: float) -> np.ndarray:
        """Inside test for points farther than ``within`` from the surface: a voxel of a quarter of
        that size cannot straddle the surface there, so the filled voxelisation decides."""
        pitch = within / 4.0
        if pitch not in self._solid:
            self._solid[pitch] = self.mesh.voxelized(pitch).fill()
        return np.asarray(self._solid[pitch].is_filled(points), dtype=bool)


_DISTANCE = LRUCache(maxsize=16)


def mesh_distance(mesh) -> MeshDistance:
    """The :class:`MeshDistance` of ``mesh``, kept in memory by content hash."""
    key = objects.mesh_hash(check_mesh(mesh))
    found = _DISTANCE.get(key)
    if found is None:
        found = MeshDistance(mesh)
        _DISTANCE.put(key, found)
    return found


def signed_distance(mesh, points: np.ndarray, exact_within_m: float = 0.03) -> np.ndarray:
    """Signed distances (N,) of points (N, 3) to a closed mesh, metres, negative inside; exact for
    points within ``exact_within_m`` of the surface (see :class:`MeshDistance`)."""
    points = np.asarray(points, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 3 or not np.all(np.isfinite(points)):
        raise ValueError(f"points must be a finite (N, 3) array, got shape {points.shape}")
    return mesh_distance(mesh).signed_distance(points, exact_within_m)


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

    def __post_init__(self):
        positive(self.spacing_m, "spacing_m")
        if int(self.max_nodes_per_axis) < 8 or int(self.pad_cells) < 1:
            raise ValueError(f"SDFGridConfig needs max_nodes_per_axis >= 8 and pad_cells >= 1, got {self}")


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
    def build(cls, mesh, config: SDFGridConfig = SDFGridConfig()) -> GridSDF:
        mesh = check_mesh(mesh)
        lo, hi = np.asarray(mesh.bounds[0], float), np.asarray(mesh.bounds[1], float)
        inner = max(config.max_nodes_per_axis - 1 - 2 * config.pad_cells, 1)
        spacing = max(config.spacing_m, float((hi - lo).max()) / inner)
        counts = np.ceil((hi - lo) / spacing).astype(int) + 1 + 2 * config.pad_cells
        origin = lo - config.pad_cells * spacing
        axes = [origin[i] + spacing * np.arange(counts[i]) for i in range(3)]
        nodes = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
        values = mesh_distance(mesh).signed_distance(nodes).reshape(tuple(counts))
        return cls(origin=origin, spacing_m=float(spacing), values=values)


_MEMORY = LRUCache(maxsize=32)


def grid_sdf(mesh, config: SDFGridConfig = SDFGridConfig(), use_disk_cache: bool = True) -> GridSDF:
    """The grid SDF of ``mesh``, from memory, the disk cache (keyed by content hash) or built."""
    key = (objects.mesh_hash(check_mesh(mesh)), config, GRID_SDF_VERSION)
    if key in _MEMORY:
        return _MEMORY.get(key)
    path = cache_dir() / f"sdf_v{GRID_SDF_VERSION}_{key[0]}_{config.spacing_m:g}_{config.max_nodes_per_axis}_{config.pad_cells}.npz"

    def build() -> dict[str, np.ndarray]:
        grid = GridSDF.build(mesh, config)
        return {"origin": grid.origin, "spacing_m": np.float64(grid.spacing_m), "values": grid.values}

    arrays = load_or_build_npz(path, ("origin", "spacing_m", "values"), build, use_disk_cache)
    sdf = GridSDF(origin=arrays["origin"], spacing_m=float(arrays["spacing_m"]), values=arrays["values"])
    _MEMORY.put(key, sdf)
    return sdf
