"""Time to score a 300-frame motion with a ~5,000-vertex object on one core, and how it scales.

The motion is the built-in BoxHold reference stretched to 300 frames (a standing hold of a box,
hands on the object), the object its box remeshed to about 5,000 vertices. Figures: the cold
score (empty voxel and SDF caches, in memory and on disk), the warm score (median of 5) and IV
alone (warm, median of 5; ``IV@zerohoi-hand-v2``, the articulated hands, and beside it the v1 rigid
boxes that the score also reports as IV_v1), plus the other parts for scale. Targets: warm score
< 0.3 s, IV < 0.1 s.

Scaling: the built-in WoodenBoxRaise reference (120 frames, its own object) tiled to 1,200 and
12,000 frames, scored warm (median of 3) at both; the seconds per frame at 12,000 over those at
1,200 should stay near 1, as every metric is linear in the motion's length. Targets: that ratio
<= 1.5, the 12,000-frame score <= 4 s (set when the score had the v1 IV alone; it now computes
both, ``iv_12k_s`` and ``iv_v1_12k_s`` time each). A reference with ``hand_rot`` keeps it (tiled
like the rest).

    python benchmarks/metrics_speed.py
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import statistics  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

if hasattr(os, "sched_setaffinity"):
    os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})

import metrics  # noqa: E402
from metrics import cp, iv, penetration  # noqa: E402
from metrics.sdf import clear_memory_caches  # noqa: E402
from zerohoi_env import objects  # noqa: E402
from zerohoi_env.motion import HOIMotion  # noqa: E402
from zerohoi_env.tasks import load_task  # noqa: E402

NUM_FRAMES = 300
TARGET_VERTICES = 5000
SCALING_FRAMES = (1200, 12000)


def workload() -> tuple[HOIMotion, object]:
    bundle = load_task("BoxHold")
    ref = bundle.reference
    stretched = ref.resample(ref.fps * (NUM_FRAMES - 1) / (ref.num_frames - 1))
    motion = HOIMotion(
        fps=30.0,
        root_pos=stretched.root_pos[:NUM_FRAMES],
        local_rot=stretched.local_rot[:NUM_FRAMES],
        object_pos=stretched.object_pos[:NUM_FRAMES],
        object_rot=stretched.object_rot[:NUM_FRAMES],
        hand_rot=None if stretched.hand_rot is None else stretched.hand_rot[:NUM_FRAMES],
    )
    mesh = bundle.object_mesh
    edge = float(mesh.edges_unique_length.max())
    while len(mesh.vertices) < TARGET_VERTICES:
        edge *= 0.9
        mesh = objects.remesh(bundle.object_mesh, max_edge_m=edge)
    return motion, mesh


def tiled_reference(task: str, num_frames: int) -> tuple[HOIMotion, object]:
    """A task's reference repeated end to end to ``num_frames`` frames, and its object mesh."""
    bundle = load_task(task)
    ref = bundle.reference

    def tile(a):
        return np.resize(a, (num_frames,) + a.shape[1:])  # np.resize repeats the frames cyclically

    motion = HOIMotion(
        fps=ref.fps,
        root_pos=tile(ref.root_pos),
        local_rot=tile(ref.local_rot),
        object_pos=tile(ref.object_pos),
        object_rot=tile(ref.object_rot),
        hand_rot=None if ref.hand_rot is None else tile(ref.hand_rot),
    )
    return motion, bundle.object_mesh


def timed(fn, repeats: int = 5) -> float:
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def main() -> None:
    motion, mesh = workload()
    print(f"motion: {motion.num_frames} frames at {motion.fps:g} fps; object: {len(mesh.vertices)} vertices, {len(mesh.faces)} faces")
    with tempfile.TemporaryDirectory() as cache:
        os.environ["ZEROHOI_CACHE"] = cache
        clear_memory_caches()
        t = time.perf_counter()
        result = metrics.score(motion, mesh, reference=motion)
        cold = time.perf_counter() - t
        clear_memory_caches()
        t = time.perf_counter()
        metrics.score(motion, mesh, reference=motion)
        disk = time.perf_counter() - t
        warm = timed(lambda: metrics.score(motion, mesh, reference=motion))
        iv_warm = timed(lambda: iv.interpenetration_volume(motion, mesh, hand_model="v2"))
        iv_v1_warm = timed(lambda: iv.interpenetration_volume(motion, mesh, hand_model="v1"))
        parts = {
            "FS + floor": lambda: (metrics.foot_sliding(motion.joints, motion.fps), metrics.floor_height(motion.joints)),
            "CP (vertex rule)": lambda: cp.hand_vertex_distance_posed(motion.joints, mesh.vertices, motion.object_pos, motion.object_rot),
            "CP_surface (exact)": lambda: cp.hand_surface_signed_distance(motion.joints, mesh, motion.object_pos, motion.object_rot),
            "penetration (grid SDF)": lambda: penetration.penetration_depth(motion, mesh),
            "skating + jitter": lambda: (metrics.foot_skating_ratio(motion.joints), metrics.jitter(motion.joints)),
            "CP brute force (CHOIS layout, T x V)": lambda: metrics.contact_percentage(
                motion.joints, motion.object_vertices(mesh.vertices)
            ),
        }
        timings = {name: timed(fn) for name, fn in parts.items()}
        long_scores = {}
        for frames in SCALING_FRAMES:
            long_motion, long_mesh = tiled_reference("WoodenBoxRaise", frames)
            metrics.score(long_motion, long_mesh, reference=long_motion)  # warms the caches and the FK
            long_scores[frames] = timed(lambda m=long_motion, o=long_mesh: metrics.score(m, o, reference=m), repeats=3)
        long_iv = {
            model: timed(lambda h=model: iv.iv_per_frame_cm3(long_motion, long_mesh, hand_model=h), repeats=3) for model in ("v2", "v1")
        }
    print(f"score cold (empty caches): {cold:.3f} s")
    print(f"score with disk caches only: {disk:.3f} s")
    print(f"score warm (median of 5): {warm:.3f} s   target < 0.3 s")
    print(f"IV alone warm (median of 5): {iv_warm:.4f} s   target < 0.1 s   (v1 rigid boxes: {iv_v1_warm:.4f} s)")
    for name, value in timings.items():
        print(f"  {name}: {value * 1000:.1f} ms")
    per_frame = {frames: seconds / frames for frames, seconds in long_scores.items()}
    short, long = SCALING_FRAMES
    scaling = per_frame[long] / per_frame[short]
    for frames, seconds in long_scores.items():
        print(
            f"WoodenBoxRaise tiled to {frames} frames, score warm (median of 3): {seconds:.3f} s, {per_frame[frames] * 1000:.3f} ms/frame"
        )
    print(f"per-frame cost at {long} over {short} frames: {scaling:.2f}   target <= 1.5; score at {long} frames target <= 4 s")
    print(f"IV alone at {long} frames (median of 3): v2 {long_iv['v2']:.3f} s, v1 {long_iv['v1']:.3f} s")
    print("values: " + ", ".join(f"{k}={v['value']:.4g}" for k, v in result.items() if v["value"] is not None))
    print(
        f"RESULT score_warm_s={warm:.4f} score_cold_s={cold:.3f} score_disk_cache_s={disk:.3f} iv_warm_s={iv_warm:.4f} "
        f"iv_v1_warm_s={iv_v1_warm:.4f} iv_12k_s={long_iv['v2']:.3f} iv_v1_12k_s={long_iv['v1']:.3f} "
        f"frames={motion.num_frames} object_vertices={len(mesh.vertices)} warm_ok={warm < 0.3} iv_ok={iv_warm < 0.1} "
        f"scaling_12k_vs_1k2={scaling:.3f} score_12k_s={long_scores[long]:.3f} "
        f"scaling_ok={scaling <= 1.5} score_12k_ok={long_scores[long] <= 4.0}"
    )


if __name__ == "__main__":
    main()
