"""A UV-textured cube written as OBJ + MTL + PNG, the way text-to-3D tools deliver meshes.

Each of the six faces maps to its own cell of a 3 x 2 atlas (so the cube has UV seams on every
edge, as real textures do). The image is ``CELL`` x ``CELL`` texels per face: a checkerboard of
``CHECKS`` x ``CHECKS`` squares in the +z face's cell (black and white), and one flat colour per
other face (``FACE_COLOURS``).
"""

from pathlib import Path

import numpy as np
from PIL import Image

HALF_M = 0.15
CELL = 64
CHECKS = 8
# atlas cell (column, row from the top) and flat colour of each face, keyed by its outward normal
FACES = {
    (0, 0, 1): ((0, 0), None),
    (0, 0, -1): ((1, 0), (40, 160, 60)),
    (1, 0, 0): ((2, 0), (200, 40, 40)),
    (-1, 0, 0): ((0, 1), (40, 60, 200)),
    (0, 1, 0): ((1, 1), (220, 200, 40)),
    (0, -1, 0): ((2, 1), (150, 60, 170)),
}


def atlas() -> np.ndarray:
    """The (2 CELL, 3 CELL, 3) uint8 texture image."""
    img = np.zeros((2 * CELL, 3 * CELL, 3), np.uint8)
    for (col, row), colour in FACES.values():
        block = img[row * CELL : (row + 1) * CELL, col * CELL : (col + 1) * CELL]
        if colour is None:
            i, j = np.indices((CELL, CELL)) // (CELL // CHECKS)
            block[:] = np.where(((i + j) % 2 == 0)[..., None], 255, 0).astype(np.uint8)
        else:
            block[:] = colour
    return img


def top_uv(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """(N,2) UV of points (x, y) on the +z face (metres, cube centred at the origin)."""
    s = (np.asarray(x) + HALF_M) / (2 * HALF_M)
    t = (np.asarray(y) + HALF_M) / (2 * HALF_M)
    # the +z cell is column 0, row 0 from the top: u in [0, 1/3], v in [1/2, 1]
    return np.stack([s / 3.0, 0.5 + t / 2.0], axis=1)


def write_textured_cube(folder: Path, image: np.ndarray | None = None) -> Path:
    """Write cube.obj, cube.mtl and cube.png into ``folder``; returns the OBJ's path."""
    folder.mkdir(parents=True, exist_ok=True)
    Image.fromarray(atlas() if image is None else image).save(folder / "cube.png")
    (folder / "cube.mtl").write_text("newmtl skin\nKd 1 1 1\nmap_Kd cube.png\n")
    lines = ["mtllib cube.mtl", "usemtl skin"]
    uv_lines, faces = [], []
    for normal, ((col, row), _) in FACES.items():
        n = np.array(normal, float)
        a = np.array([n[1], n[2], n[0]]) if n[2] == 0 else np.array([1.0, 0.0, 0.0])
        b = np.cross(n, a)
        base = len(lines) - 2
        for s, t in ((0, 0), (1, 0), (1, 1), (0, 1)):
            p = HALF_M * (n + (2 * s - 1) * a + (2 * t - 1) * b)
            lines.append(f"v {p[0]:.6f} {p[1]:.6f} {p[2]:.6f}")
            uv_lines.append(f"vt {(col + s) / 3.0:.6f} {1.0 - (row + 1 - t) / 2.0:.6f}")
        k = base + 1
        faces += [f"f {k}/{k} {k + 1}/{k + 1} {k + 2}/{k + 2}", f"f {k}/{k} {k + 2}/{k + 2} {k + 3}/{k + 3}"]
    path = folder / "cube.obj"
    path.write_text("\n".join(lines + uv_lines + faces) + "\n")
    return path
