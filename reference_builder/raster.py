"""A small z-buffered triangle rasteriser in pure numpy (no GL): RGB, depth and label images.

Conventions, stated once:
- The camera is a pinhole in the OpenCV camera frame: x right, y down, z forward (depth).
  ``x_cam = R_cw @ x_world + t_cw``; pixel ``(u, v) = (fx x/z + cx, fy y/z + cy)``.
- Pixel centres sit at integer coordinates (OpenCV's convention), so the pixel ``(row, col)`` of
  an image samples the point ``(u, v) = (col, row)``; ``cv2.projectPoints`` lands on the same pixels.
- Depth is metric distance along ``z_cam`` (not along the ray), 0 marks background.
- Colour: a mesh with a UV texture (``RenderMesh.texture`` and ``face_uv``, as
  ``zerohoi_env.objects.FaceTexture`` keeps them) is sampled per pixel: its perspective-correct
  barycentrics interpolate the face corners' UVs and the image is read bilinearly (texel centres
  at half-integers, repeating outside [0, 1]) from its mipmap, at the full resolution wherever a
  pixel covers at most one texel and from the two levels bracketing the face's texels per pixel
  elsewhere. A point sample of a finer texture aliases: a cube with a 1536 x 1024 texture seen at
  30 to 90 px, against its 8x supersampled render, got 9 to 33 % fewer correct SIFT matches that
  way than from the mipmap. Any other mesh interpolates its vertex colours (grey without them).
- Faces are two-sided (no culling); the nearest face wins per pixel. Faces with a vertex closer
  than ``NEAR_M`` to the camera plane are dropped rather than clipped (scenes here keep the camera
  metres away from every mesh).

The rasteriser is vectorised over (face, pixel) candidates: every face's pixel bounding box is
enumerated at once, barycentrics are computed with edge functions, and the z-test is a sort. With
~1 cm template edges the boxes are a few pixels each, so a 5k-face scene at 256 px costs a few
milliseconds (``benchmarks/render_speed.py`` measures it).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from zerohoi_env import objects

NEAR_M = 1e-3
_AMBIENT = 0.35  # share of the colour lit regardless of the surface's angle to the camera
_GREY = np.array([180, 180, 180], dtype=np.float64)


def _identity3() -> np.ndarray:
    return np.eye(3)


def _zeros3() -> np.ndarray:
    return np.zeros(3)


@dataclass(frozen=True, eq=False)
class Camera:
    """A pinhole camera; see the module docstring for the frame and pixel conventions."""

    width: int = 512
    height: int = 512
    fx: float = 700.0
    fy: float = 700.0
    cx: float = 256.0
    cy: float = 256.0
    R_cw: np.ndarray = field(default_factory=_identity3)
    t_cw: np.ndarray = field(default_factory=_zeros3)

    def __post_init__(self) -> None:
        if int(self.width) <= 0 or int(self.height) <= 0:
            raise ValueError(f"camera width/height must be positive, got {self.width}x{self.height}")
        if not (self.fx > 0 and self.fy > 0):
            raise ValueError(f"camera fx, fy must be positive, got {self.fx}, {self.fy}")
        R = np.asarray(self.R_cw, dtype=np.float64)
        t = np.asarray(self.t_cw, dtype=np.float64)
        if R.shape != (3, 3) or not np.all(np.isfinite(R)):
            raise ValueError(f"R_cw must be a finite (3,3) rotation, got shape {R.shape}")
        if not np.allclose(R @ R.T, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
            raise ValueError("R_cw must be a proper rotation matrix")
        if t.shape != (3,) or not np.all(np.isfinite(t)):
            raise ValueError(f"t_cw must be a finite (3,) vector, got shape {t.shape}")
        object.__setattr__(self, "width", int(self.width))
        object.__setattr__(self, "height", int(self.height))
        object.__setattr__(self, "R_cw", R)
        object.__setattr__(self, "t_cw", t)

    @property
    def K(self) -> np.ndarray:
        """The (3,3) intrinsic matrix."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def position_world(self) -> np.ndarray:
        """The camera centre in world coordinates, (3,)."""
        return -self.R_cw.T @ self.t_cw

    def to_camera(self, points_world: np.ndarray) -> np.ndarray:
        """World points (N,3) to camera-frame points (N,3)."""
        p = _as_points(points_world, "points_world")
        return p @ self.R_cw.T + self.t_cw

    def project(self, points_world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World points (N,3) to pixels (N,2) and depth along z_cam (N,) in metres.

        Points at or behind the camera plane get NaN pixels (their depth is returned as is).
        """
        pc = self.to_camera(points_world)
        z = pc[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            zs = np.where(z > NEAR_M, z, np.nan)
            uv = np.stack([self.fx * pc[:, 0] / zs + self.cx, self.fy * pc[:, 1] / zs + self.cy], axis=1)
        return uv, z

    def scaled(self, size: int) -> Camera:
        """The same view at width ``size`` (the height keeps the aspect ratio)."""
        if int(size) <= 0:
            raise ValueError(f"size must be positive, got {size}")
        s = int(size) / self.width
        return replace(
            self,
            width=int(size),
            height=max(1, int(round(self.height * s))),
            fx=self.fx * s,
            fy=self.fy * s,
            cx=self.cx * s,
            cy=self.cy * s,
        )

    @staticmethod
    def look_at(eye, target, up=(0.0, 0.0, 1.0), **intrinsics) -> Camera:
        """A camera at ``eye`` looking at ``target`` with image-up along ``up`` (world z by default)."""
        eye = np.asarray(eye, dtype=np.float64)
        fwd = np.asarray(target, dtype=np.float64) - eye
        if np.linalg.norm(fwd) < 1e-9:
            raise ValueError("look_at: eye and target coincide")
        fwd /= np.linalg.norm(fwd)
        right = np.cross(fwd, np.asarray(up, dtype=np.float64))
        if np.linalg.norm(right) < 1e-9:
            raise ValueError("look_at: up is parallel to the viewing direction")
        right /= np.linalg.norm(right)
        down = np.cross(fwd, right)
        R = np.stack([right, down, fwd])  # rows: camera axes expressed in world
        return Camera(R_cw=R, t_cw=-R @ eye, **intrinsics)


@dataclass
class RenderMesh:
    """One mesh to draw: world vertices (V,3) m, faces (F,3), optional per-vertex uint8 colours,
    optional UV texture (``texture`` (H,W,3) uint8 or its ``Mipmap``, and ``face_uv`` (F,3,2),
    which win over the vertex colours)."""

    vertices: np.ndarray
    faces: np.ndarray
    vertex_colors: np.ndarray | None = None
    label: int = 1
    two_sided: bool = True  # False for closed outward-wound meshes: back faces are culled (faster)
    texture: np.ndarray | Mipmap | None = None
    face_uv: np.ndarray | None = None

    @classmethod
    def from_trimesh(cls, mesh, label: int = 1, transform: np.ndarray | None = None) -> RenderMesh:
        """Wrap a trimesh (its UV texture or per-vertex colours when it has them); ``transform``
        is a 4x4 pose."""
        v = np.asarray(mesh.vertices, dtype=np.float64)
        if transform is not None:
            T = np.asarray(transform, dtype=np.float64)
            v = v @ T[:3, :3].T + T[:3, 3]
        return cls(
            vertices=v,
            faces=np.asarray(mesh.faces),
            label=label,
            two_sided=not bool(mesh.is_watertight and mesh.is_winding_consistent and mesh.volume > 0),
            **appearance(mesh),
        )


def appearance(mesh) -> dict:
    """A trimesh's colour as ``RenderMesh`` keywords: its ``FaceTexture`` (``texture``, ``face_uv``)
    when it has one, plus its vertex colours (``vertex_colors``) when it has them."""
    out = {}
    visual = getattr(mesh, "visual", None)
    if visual is not None and getattr(visual, "kind", None) == "vertex":
        out["vertex_colors"] = np.asarray(visual.vertex_colors)[:, :3].astype(np.uint8)
    texture = objects.mesh_texture(mesh)
    if texture is not None:
        out["texture"], out["face_uv"] = mipmap(texture.image), texture.face_uv
    return out


@dataclass(frozen=True, eq=False)
class Mipmap:
    """A texture image and its successive half-size area averages (``levels[0]`` the image, the
    last 1 x 1), uint8, built once per texture by :func:`mipmap` rather than on every render."""

    levels: tuple[np.ndarray, ...]


def mipmap(image: np.ndarray) -> Mipmap:
    """The :class:`Mipmap` of an (H,W,3) uint8 image; odd sizes round up, the UV frame is kept."""
    levels = [np.asarray(image, dtype=np.uint8)]
    while max(levels[-1].shape[:2]) > 1:
        levels.append(np.clip(_half(levels[-1].astype(np.float32)) + 0.5, 0, 255).astype(np.uint8))
    return Mipmap(tuple(levels))


def _half(img: np.ndarray) -> np.ndarray:
    """Area average onto ceil(n/2) cells per axis: each new cell averages exactly its share
    n/ceil(n/2) of the old texels (fractional where n is odd, through the running sum)."""
    for axis in (0, 1):
        n = img.shape[axis]
        m = (n + 1) // 2
        if n % 2 == 0:  # the common case, and much faster: pairs of texels
            a = np.moveaxis(img, axis, 0)
            img = np.moveaxis(a.reshape(m, 2, *a.shape[1:]).mean(axis=1), 0, axis)
            continue
        edges = np.arange(m + 1) * (n / m)
        i = np.minimum(np.floor(edges).astype(np.int64), n - 1)
        shape = [1, 1, 1]
        shape[axis] = m + 1
        zero = np.zeros_like(np.take(img, [0], axis=axis))
        run = np.concatenate([zero, np.cumsum(img, axis=axis, dtype=np.float64)], axis=axis)
        at_edges = np.take(run, i, axis=axis) + (edges - i).reshape(shape) * np.take(img, i, axis=axis)
        img = np.diff(at_edges, axis=axis) / (n / m)
    return img


def _mip_level(face_uv: np.ndarray, pixels: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """(F,) mip level per face: half the log2 of its texel area over its pixel area (>= 0)."""

    def area(t: np.ndarray) -> np.ndarray:
        return 0.5 * np.abs((t[:, 1, 0] - t[:, 0, 0]) * (t[:, 2, 1] - t[:, 0, 1]) - (t[:, 1, 1] - t[:, 0, 1]) * (t[:, 2, 0] - t[:, 0, 0]))

    texels = area(face_uv * [size[1], size[0]])
    with np.errstate(divide="ignore", invalid="ignore"):
        level = 0.5 * np.log2(texels / area(pixels))
    return np.nan_to_num(np.maximum(level, 0.0), nan=0.0, posinf=64.0)


def sample_mipmap(mip: Mipmap, uv: np.ndarray, level: np.ndarray) -> np.ndarray:
    """(N,3) float colours at (N,2) UVs and (N,) fractional mip levels (trilinear)."""
    top = len(mip.levels) - 1
    level = np.clip(np.asarray(level, dtype=np.float64), 0.0, top)
    lo = np.floor(level).astype(np.int64)
    out = np.empty((len(uv), 3))
    for k in np.unique(lo):
        sel = lo == k
        colour = sample_texture(mip.levels[k], uv[sel])
        if k < top:
            f = (level[sel] - k)[:, None]
            colour = colour * (1.0 - f) + sample_texture(mip.levels[k + 1], uv[sel]) * f
        out[sel] = colour
    return out


def sample_texture(image: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """(N,3) float colours of an (H,W,3) image at (N,2) UVs, bilinear and repeating.

    UVs follow OBJ/OpenGL (v up, v = 0 at the image's bottom row); texel ``(row, col)`` is centred
    at ``u = (col + 0.5) / W``, ``v = 1 - (row + 0.5) / H``, so a UV at a texel centre reads that
    texel exactly.
    """
    img = np.asarray(image)
    H, W = img.shape[:2]
    uv = np.asarray(uv, dtype=np.float64)
    x = uv[:, 0] * W - 0.5
    y = (1.0 - uv[:, 1]) * H - 0.5
    x0, y0 = np.floor(x), np.floor(y)
    fx, fy = (x - x0)[:, None], (y - y0)[:, None]
    c0, r0 = x0.astype(np.int64) % W, y0.astype(np.int64) % H
    c1, r1 = (c0 + 1) % W, (r0 + 1) % H
    top = img[r0, c0] * (1.0 - fx) + img[r0, c1] * fx
    bottom = img[r1, c0] * (1.0 - fx) + img[r1, c1] * fx
    return top * (1.0 - fy) + bottom * fy


@dataclass
class RenderOutput:
    rgb: np.ndarray  # (H,W,3) uint8
    depth: np.ndarray  # (H,W) float32 metres along z_cam, 0 = background
    label: np.ndarray  # (H,W) uint8, 0 = background

    def mask(self, label: int) -> np.ndarray:
        """The (H,W) bool mask of one label."""
        return self.label == label


@dataclass
class Fragments:
    """The visible face per pixel: the rasteriser's raw output before shading."""

    pixel: np.ndarray  # (P,) flat pixel indices (row * W + col) that a face covers
    face: np.ndarray  # (P,) index into the concatenated faces of all meshes
    bary: np.ndarray  # (P,3) perspective-correct barycentric weights
    depth: np.ndarray  # (P,) metres along z_cam


def _as_points(points, name: str) -> np.ndarray:
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"{name} must have shape (N,3), got {p.shape}")
    return p


def _check_mesh(m: RenderMesh, i: int) -> tuple[np.ndarray, np.ndarray]:
    v = _as_points(m.vertices, f"meshes[{i}].vertices")
    f = np.asarray(m.faces)
    if f.ndim != 2 or f.shape[1] != 3 or not np.issubdtype(f.dtype, np.integer):
        raise ValueError(f"meshes[{i}].faces must be an integer (F,3) array, got {f.dtype} {f.shape}")
    if f.size and (f.min() < 0 or f.max() >= len(v)):
        raise ValueError(f"meshes[{i}].faces index outside its {len(v)} vertices")
    if not np.all(np.isfinite(v)):
        raise ValueError(f"meshes[{i}].vertices contain NaN or inf")
    if not 0 <= int(m.label) <= 255:
        raise ValueError(f"meshes[{i}].label must be in 0..255, got {m.label}")
    if m.vertex_colors is not None and np.asarray(m.vertex_colors).shape[:1] != (len(v),):
        raise ValueError(f"meshes[{i}].vertex_colors must have one row per vertex")
    if (m.texture is None) != (m.face_uv is None):
        raise ValueError(f"meshes[{i}]: texture and face_uv come together")
    if m.texture is not None:
        tex = m.texture.levels[0] if isinstance(m.texture, Mipmap) else np.asarray(m.texture)
        if tex.ndim != 3 or tex.shape[2] != 3 or min(tex.shape[:2]) < 1:
            raise ValueError(f"meshes[{i}].texture must be an (H,W,3) image, got shape {tex.shape}")
        if np.asarray(m.face_uv).shape != (len(f), 3, 2):
            raise ValueError(f"meshes[{i}].face_uv must have shape ({len(f)},3,2), got {np.asarray(m.face_uv).shape}")
    return v, f.astype(np.int64)


def rasterize(uv: np.ndarray, z: np.ndarray, faces: np.ndarray, width: int, height: int, one_sided: np.ndarray | None = None) -> Fragments:
    """Visible-surface determination for projected vertices.

    ``uv`` (V,2) pixels and ``z`` (V,) depths of the vertices, ``faces`` (F,3). Returns one fragment
    per covered pixel: the nearest face there with its perspective-correct barycentrics.
    ``one_sided`` (F,) bool marks faces of closed, outward-wound meshes whose back faces are skipped.
    """
    empty = Fragments(np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros((0, 3)), np.zeros(0))
    if len(faces) == 0:
        return empty
    zf = z[faces]  # (F,3)
    keep = np.all(zf > NEAR_M, axis=1)
    tri = uv[faces]  # (F,3,2)
    keep &= np.all(np.isfinite(tri), axis=(1, 2))
    fid = np.nonzero(keep)[0]
    tri, zf = tri[fid], zf[fid]
    x0 = np.clip(np.ceil(tri[:, :, 0].min(1)), 0, width).astype(np.int64)
    x1 = np.clip(np.floor(tri[:, :, 0].max(1)), -1, width - 1).astype(np.int64)
    y0 = np.clip(np.ceil(tri[:, :, 1].min(1)), 0, height).astype(np.int64)
    y1 = np.clip(np.floor(tri[:, :, 1].max(1)), -1, height - 1).astype(np.int64)
    w = x1 - x0 + 1
    h = y1 - y0 + 1
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    area = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
    ok = (w > 0) & (h > 0) & (np.abs(area) > 1e-12)
    if one_sided is not None:
        # with y pointing down, an outward face seen from outside has a negative signed area
        ok &= ~(np.asarray(one_sided)[fid] & (area > 0))
    if not np.any(ok):
        return empty
    sel = np.nonzero(ok)[0]
    fid, a, b, c, zf, area = fid[sel], a[sel], b[sel], c[sel], zf[sel], area[sel]
    y0 = y0[sel]

    # scanline spans: per (face, row) the x-interval where the row crosses the triangle, so large
    # faces cost their area rather than their bounding box
    row_face = np.repeat(np.arange(len(fid)), h[sel])
    row_start = np.cumsum(h[sel]) - h[sel]
    ry = (y0[row_face] + np.arange(row_face.size) - row_start[row_face]).astype(np.float64)
    xl = np.full(row_face.size, np.inf)
    xr = np.full(row_face.size, -np.inf)
    corners = (a, b, c)
    for i in range(3):
        p, q = corners[i][row_face], corners[(i + 1) % 3][row_face]
        lo, hi = np.minimum(p[:, 1], q[:, 1]), np.maximum(p[:, 1], q[:, 1])
        cross = (ry >= lo) & (ry <= hi)
        dy = q[:, 1] - p[:, 1]
        t = np.where(np.abs(dy) > 1e-12, (ry - p[:, 1]) / np.where(np.abs(dy) > 1e-12, dy, 1.0), 0.0)
        xa = p[:, 0] + t * (q[:, 0] - p[:, 0])
        flat = cross & (np.abs(dy) <= 1e-12)
        xl = np.where(cross, np.minimum(xl, np.where(flat, np.minimum(p[:, 0], q[:, 0]), xa)), xl)
        xr = np.where(cross, np.maximum(xr, np.where(flat, np.maximum(p[:, 0], q[:, 0]), xa)), xr)
    sx0 = np.clip(np.ceil(xl - 1e-9), 0, width).astype(np.int64)
    sx1 = np.clip(np.floor(xr + 1e-9), -1, width - 1).astype(np.int64)
    span = np.maximum(sx1 - sx0 + 1, 0)
    cand_face = np.repeat(row_face, span)
    span_start = np.cumsum(span) - span
    px = np.repeat(sx0, span) + np.arange(cand_face.size) - np.repeat(span_start, span)
    py = np.repeat(ry.astype(np.int64), span)

    fa, fb, fc = a[cand_face], b[cand_face], c[cand_face]
    inv_area = 1.0 / area[cand_face]
    # edge functions: weight of a vertex = signed area of the sub-triangle opposite it
    l0 = ((fb[:, 0] - px) * (fc[:, 1] - py) - (fb[:, 1] - py) * (fc[:, 0] - px)) * inv_area
    l1 = ((fc[:, 0] - px) * (fa[:, 1] - py) - (fc[:, 1] - py) * (fa[:, 0] - px)) * inv_area
    l2 = 1.0 - l0 - l1
    inside = (l0 >= 0) & (l1 >= 0) & (l2 >= 0)
    if not np.any(inside):
        return empty
    cand_face, px, py = cand_face[inside], px[inside], py[inside]
    lam = np.stack([l0[inside], l1[inside], l2[inside]], axis=1)

    inv_z = lam / zf[cand_face]  # screen-space linear in 1/z
    inv_depth = inv_z.sum(1)
    depth = 1.0 / inv_depth
    pixel = py * width + px

    # one sort on a combined key: the pixel index, with the depth rank as its fractional part
    dmin, dmax = depth.min(), depth.max()
    key = pixel + (depth - dmin) * (0.999 / max(dmax - dmin, 1e-12))
    order = np.argsort(key)
    sorted_pixel = pixel[order]
    first = np.ones(order.size, dtype=bool)
    first[1:] = sorted_pixel[1:] != sorted_pixel[:-1]
    win = order[first]
    bary = inv_z[win] / inv_depth[win, None]
    return Fragments(pixel=pixel[win], face=fid[cand_face[win]], bary=bary, depth=depth[win])


def face_shading(points_cam: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Per-face Lambertian factor in [_AMBIENT, 1] for a light at the camera centre (two-sided)."""
    tri = points_cam[faces]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    centre = tri.mean(1)
    cos = np.abs(np.einsum("ij,ij->i", n, centre)) / np.maximum(np.linalg.norm(n, axis=1) * np.linalg.norm(centre, axis=1), 1e-12)
    return _AMBIENT + (1.0 - _AMBIENT) * cos


def render(meshes: list[RenderMesh], camera: Camera, background=(255, 255, 255)) -> RenderOutput:
    """Draw meshes with a z-buffer: Lambertian shading (light at the camera) times the texture or vertex colour."""
    if isinstance(meshes, RenderMesh):
        meshes = [meshes]
    H, W = camera.height, camera.width
    bg = np.asarray(background, dtype=np.float64).reshape(-1)
    if bg.shape != (3,):
        raise ValueError(f"background must be an RGB triple, got {background!r}")
    rgb = np.empty((H * W, 3), dtype=np.uint8)
    rgb[:] = np.clip(bg, 0, 255).astype(np.uint8)
    depth = np.zeros(H * W, dtype=np.float32)
    label = np.zeros(H * W, dtype=np.uint8)
    if not meshes:
        return RenderOutput(rgb.reshape(H, W, 3), depth.reshape(H, W), label.reshape(H, W))

    verts, faces, colors, face_label, one_sided, textured = [], [], [], [], [], []
    offset = face_offset = 0
    for i, m in enumerate(meshes):
        v, f = _check_mesh(m, i)
        verts.append(v)
        faces.append(f + offset)
        colors.append(_GREY[None].repeat(len(v), 0) if m.vertex_colors is None else np.asarray(m.vertex_colors, dtype=np.float64)[:, :3])
        face_label.append(np.full(len(f), int(m.label), dtype=np.uint8))
        one_sided.append(np.full(len(f), not m.two_sided))
        if m.texture is not None:
            textured.append((face_offset, face_offset + len(f), m))
        offset += len(v)
        face_offset += len(f)
    V = np.concatenate(verts)
    F = np.concatenate(faces)
    C = np.concatenate(colors)
    L = np.concatenate(face_label)

    pc = V @ camera.R_cw.T + camera.t_cw
    z = pc[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        zs = np.where(z > NEAR_M, z, np.nan)
        uv = np.stack([camera.fx * pc[:, 0] / zs + camera.cx, camera.fy * pc[:, 1] / zs + camera.cy], 1)
    frag = rasterize(uv, z, F, W, H, np.concatenate(one_sided))
    if frag.pixel.size == 0:
        return RenderOutput(rgb.reshape(H, W, 3), depth.reshape(H, W), label.reshape(H, W))

    col = np.einsum("pk,pkc->pc", frag.bary, C[F[frag.face]])
    for lo, hi, m in textured:
        mip = m.texture if isinstance(m.texture, Mipmap) else mipmap(m.texture)
        face_uv = np.asarray(m.face_uv, dtype=np.float64)
        level = _mip_level(face_uv, uv[F[lo:hi]], mip.levels[0].shape[:2])
        hit = (frag.face >= lo) & (frag.face < hi)
        local = frag.face[hit] - lo
        col[hit] = sample_mipmap(mip, np.einsum("pk,pkc->pc", frag.bary[hit], face_uv[local]), level[local])
    col *= face_shading(pc, F)[frag.face, None]
    rgb[frag.pixel] = np.clip(col + 0.5, 0, 255).astype(np.uint8)
    depth[frag.pixel] = frag.depth.astype(np.float32)
    label[frag.pixel] = L[frag.face]
    return RenderOutput(rgb.reshape(H, W, 3), depth.reshape(H, W), label.reshape(H, W))
