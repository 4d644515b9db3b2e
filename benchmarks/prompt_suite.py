"""Build every prompt of ``benchmarks/prompts.txt`` (or a ``--quick`` subset) and check each bundle
with simple kinematic predicates of its primitive; print the share that build and pass, the
refusals with their reasons, and a ``RESULT`` line.

Builds use small settings (3 milestones, 96 px renders, 40 uplift iterations, 3 cm remesh, the
renderer's object pose, relaxed fingers): this checks what the prompt turns into, not image quality.

    python benchmarks/prompt_suite.py [--quick] [--file PROMPTS] [--vocab auto|lexicon|embedding]
"""

from __future__ import annotations

import argparse
import os
import re
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent


def read_prompts(path: Path) -> list[tuple[str, dict]]:
    out = []
    for line in path.read_text().splitlines():
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        text, _, opts = line.partition("|")
        out.append((text.strip(), dict(kv.split("=", 1) for kv in opts.split())))
    return out


def make_mesh(spec: str, folder: Path, stem: str) -> str:
    import trimesh

    handle = spec.endswith("+handle")
    w, d, h = (float(x) for x in spec.removesuffix("+handle").split("x"))
    parts = [trimesh.creation.box((w, d, h))]
    if handle:
        bar = trimesh.creation.box((0.14, 0.025, 0.025))
        bar.apply_translation((0, 0, h / 2 + 0.06))
        parts.append(bar)
        for x in (-0.06, 0.06):
            post = trimesh.creation.box((0.02, 0.02, 0.07))
            post.apply_translation((x, 0, h / 2 + 0.03))
            parts.append(post)
    mesh = trimesh.boolean.union(parts, engine="manifold") if len(parts) > 1 else parts[0]
    path = folder / f"{stem}.obj"
    mesh.export(path)
    return str(path)


def predicates(bundle) -> dict[str, bool]:
    """Kinematic predicates of the bundle's primitive (metres, world frame, floor at z = 0)."""
    ref = bundle.reference
    prim = bundle.provenance["motion"].get("primitive", "")
    j = ref.joints
    obj_z = ref.object_pos[:, 2]
    half_h = 0.5 * float(bundle.object_mesh.extents[2])
    out = {}
    shares = bundle.provenance["checks"].get("hand_contact_share", {})
    for side in ("left", "right"):
        if bundle.hand_contact[side]:
            out[f"{side}_hand_touches"] = shares.get(side, 0.0) >= 0.5
    if prim in ("lift", "lift_from_floor"):
        out["object_rises_15cm"] = obj_z.max() - obj_z[0] > 0.15
    if prim.startswith("raise"):
        out["object_above_head"] = (obj_z - half_h).max() > j[:, 15, 2].max() - 0.05
    if prim.endswith("_from_floor"):
        out["starts_on_floor"] = abs(obj_z[0] - half_h) < 0.05
        out["pelvis_bends_down"] = ref.root_pos[:, 2].min() < ref.root_pos[0, 2] - 0.15
    if prim == "push":
        out["object_stays_on_floor"] = np.ptp(obj_z) < 0.03
        out["object_moves_forward_50cm"] = ref.object_pos[-1, 0] - ref.object_pos[0, 0] > 0.5
    if prim in ("walk_hold", "carry"):
        out["walks_1m"] = ref.root_pos[-1, 0] - ref.root_pos[0, 0] > 1.0
    if prim == "sit_down":
        out["pelvis_lowers_30cm"] = ref.root_pos[-1, 2] < ref.root_pos[0, 2] - 0.3
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--file", default=str(HERE / "prompts.txt"))
    ap.add_argument("--quick", action="store_true", help="every third prompt")
    ap.add_argument("--vocab", choices=("auto", "lexicon", "embedding"), default="auto")
    args = ap.parse_args(argv)
    os.environ["ZEROHOI_VOCAB"] = args.vocab
    from reference_builder.pipeline import BuildConfig, build

    prompts = read_prompts(Path(args.file))
    if args.quick:
        prompts = prompts[::3]
    small = dict(milestones=3, image_size=96, uplift_iterations=40, max_edge_m=0.03, pose6d="gt", progress=False, fingers=False)
    built = passed = 0
    refusals, failures = [], []
    t_all = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        for i, (text, opts) in enumerate(prompts):
            kw = {}
            if "mesh" in opts:
                kw["object_mesh"] = make_mesh(opts["mesh"], Path(tmp), re.sub(r"\W+", "_", opts.get("category", f"obj{i}")))
            if "category" in opts:
                kw["category"] = opts["category"]
            t0 = time.perf_counter()
            try:
                res = build(text, BuildConfig(**small, **kw))
            except ValueError as exc:
                refusals.append((text, f"{type(exc).__name__}: {exc}"))
                print(f"REFUSED {text!r}: {exc}", flush=True)
                continue
            built += 1
            preds = predicates(res.bundle)
            ok = all(preds.values())
            passed += ok
            if not ok:
                failures.append((text, [k for k, v in preds.items() if not v]))
            am = res.bundle.provenance["prompt"].get("action_match") or {}
            print(
                f"{'PASS' if ok else 'FAIL'} {text!r}: {res.bundle.provenance['motion'].get('primitive')} "
                f"[{am.get('method')} {am.get('similarity')}] {preds} ({time.perf_counter() - t0:.1f} s)",
                flush=True,
            )
    n = len(prompts)
    print(f"\nbuilt {built}/{n}, built and passed {passed}/{n}; refusals {len(refusals)}:")
    for text, why in refusals:
        print(f"  {text!r}: {why}")
    for text, bad in failures:
        print(f"  failed predicates {text!r}: {bad}")
    print(
        f"RESULT prompts={n} built={built} passed={passed} refused={len(refusals)} "
        f"pass_share={passed / max(n, 1):.3f} vocab={args.vocab} seconds={time.perf_counter() - t_all:.0f}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
