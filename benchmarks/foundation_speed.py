"""Foundation speed: batched forward kinematics and HOIMotion load+validate, per frame.

    python benchmarks/foundation_speed.py [--frames 10000] [--repeats 5]

Prints the median of the repeats and ends with one ``RESULT`` line.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from zerohoi_env import rotations as rot
from zerohoi_env.motion import HOIMotion
from zerohoi_env.skeleton import NUM_BODIES, forward_kinematics


def _median_s(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=10_000)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    n = args.frames
    local = rot.from_scipy(Rotation.random(n * NUM_BODIES, random_state=0)).reshape(n, NUM_BODIES, 4)
    root = np.random.default_rng(0).normal(size=(n, 3))

    fk_s = _median_s(lambda: forward_kinematics(root, local), args.repeats)
    motion = HOIMotion(fps=30.0, root_pos=root, local_rot=local, object_pos=root, object_rot=local[:, 0])
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "m.npz"
        motion.save(path)
        size_mb = path.stat().st_size / 1e6
        load_s = _median_s(lambda: HOIMotion.load(path), args.repeats)
        load_fk_s = _median_s(lambda: HOIMotion.load(path).joints, args.repeats)
    print(f"forward kinematics      {n} frames: {fk_s * 1e3:8.2f} ms  ({fk_s / n * 1e6:.2f} us/frame)")
    print(f"load + validate         {n} frames: {load_s * 1e3:8.2f} ms  ({load_s / n * 1e6:.2f} us/frame), file {size_mb:.1f} MB")
    print(f"load + validate + FK    {n} frames: {load_fk_s * 1e3:8.2f} ms  ({load_fk_s / n * 1e6:.2f} us/frame)")
    print(
        f"RESULT fk_us_per_frame={fk_s / n * 1e6:.3f} load_us_per_frame={load_s / n * 1e6:.3f} load_fk_us_per_frame={load_fk_s / n * 1e6:.3f} frames={n}"
    )


if __name__ == "__main__":
    main()
