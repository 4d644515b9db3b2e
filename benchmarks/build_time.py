"""Time of a full default ``zerohoi build`` per prompt and per stage, on one core.

Usage: ``python benchmarks/build_time.py [--names GuitarPlay ...] [--pose6d auto|fit|gt]``
(default: every built-in suite prompt, the default build: 8 milestones at 512 px, the 6-DoF fit
when ``reference_builder.pose6d`` is available). Builds into a temporary folder; the shipped suite
is not touched. Target (issue): under 5 minutes per prompt with the 6-DoF fit included.
"""

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import argparse  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402

import torch  # noqa: E402

from reference_builder.pipeline import STAGES, BuildConfig, build  # noqa: E402
from reference_builder.suite import SUITE  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--names", nargs="*", default=list(SUITE), help="suite tasks whose prompts to build")
    parser.add_argument("--pose6d", default="auto", choices=("auto", "fit", "gt"))
    parser.add_argument("--milestones", type=int, default=8)
    args = parser.parse_args()
    torch.set_num_threads(1)
    totals = {}
    per_stage = {s: [] for s in STAGES}
    print(f"{'task':<16} {'total_s':>8} " + " ".join(f"{s[:11]:>11}" for s in STAGES))
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.names:
            t0 = time.perf_counter()
            res = build(
                SUITE[name], BuildConfig(out=os.path.join(tmp, name), milestones=args.milestones, pose6d=args.pose6d, progress=False)
            )
            totals[name] = time.perf_counter() - t0
            for s in STAGES:
                per_stage[s].append(res.timings_s.get(s, 0.0))
            print(
                f"{name:<16} {totals[name]:>8.1f} " + " ".join(f"{res.timings_s.get(s, 0.0):>11.2f}" for s in STAGES),
                f" pose6d={res.bundle.provenance['pose6d']['backend']}",
                flush=True,
            )
    mean = sum(totals.values()) / len(totals)
    slowest = max(totals, key=totals.get)
    stage_means = {s: sum(v) / len(v) for s, v in per_stage.items()}
    print("mean per stage: " + "  ".join(f"{s}={v:.2f}s" for s, v in stage_means.items()))
    print(
        f"RESULT prompts={len(totals)} mean_build_s={mean:.1f} max_build_s={totals[slowest]:.1f} slowest={slowest} "
        f"pose6d_mean_s={stage_means['pose6d']:.1f} uplift_mean_s={stage_means['pose_uplift']:.1f} "
        f"under_5min={int(totals[slowest] < 300)}"
    )


if __name__ == "__main__":
    main()
