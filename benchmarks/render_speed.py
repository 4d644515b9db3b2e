"""Speed of the numpy rasteriser (reference_builder.raster) on a ~5k-face two-mesh scene.

Target (issue 5): a 5k-face scene in under 10 ms at 256 px on one core. Prints the median of
``--repeats`` renders per resolution, with back-face culling (closed meshes, the default of
``RenderMesh.from_trimesh`` for watertight meshes) and two-sided, and ends with one ``RESULT`` line.

    python benchmarks/render_speed.py [--repeats 30]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import trimesh

from reference_builder.raster import Camera, RenderMesh, render


def scene(two_sided: bool = True) -> list[RenderMesh]:
    """A 5,120-face textured sphere (the object) in front of a 12-face box (a stand-in body)."""
    sphere = trimesh.creation.icosphere(subdivisions=4, radius=0.2)
    rng = np.random.default_rng(0)
    colors = rng.integers(0, 256, size=(len(sphere.vertices), 3), dtype=np.uint8)
    body = trimesh.creation.box(extents=(0.3, 0.5, 1.7))
    return [
        RenderMesh(body.vertices + [-0.3, 0.0, 0.85], body.faces, label=1, two_sided=two_sided),
        RenderMesh(sphere.vertices + [0.0, 0.0, 1.0], sphere.faces, colors, label=2, two_sided=two_sided),
    ]


def median_ms(meshes, camera, repeats: int) -> float:
    render(meshes, camera)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        render(meshes, camera)
        times.append(time.perf_counter() - t0)
    return float(np.median(times) * 1e3)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=30)
    args = ap.parse_args(argv)
    base = Camera.look_at([2.0, 0.0, 1.0], [0.0, 0.0, 1.0])
    figures = {}
    for two_sided in (False, True):
        meshes = scene(two_sided)
        faces = sum(len(m.faces) for m in meshes)
        for size in (128, 256, 512):
            ms = median_ms(meshes, base.scaled(size), args.repeats)
            figures[(two_sided, size)] = ms
            kind = "two-sided" if two_sided else "back faces culled"
            print(f"{faces} faces, {kind:17s} at {size:3d} px: {ms:6.2f} ms per frame (median of {args.repeats})")
    print(
        f"RESULT faces={faces} ms_256={figures[(False, 256)]:.2f} ms_256_two_sided={figures[(True, 256)]:.2f} "
        f"ms_128={figures[(False, 128)]:.2f} ms_512={figures[(False, 512)]:.2f}"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
