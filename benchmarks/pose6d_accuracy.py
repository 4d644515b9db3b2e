"""Accuracy of the object 6-DoF fit (reference_builder.pose6d) against hidden ground truth.

Cases come from ``reference_builder.pose6d.synthetic`` (a reaching body and an object at a uniformly
random orientation, metric depth; an ``exact`` split drawing the template itself and a ``perturbed``
split drawing a shape-and-texture variant). Ground truth stays with the benchmark; the estimator
gets only the image, masks, depth, camera and the human. Errors are symmetry-aware
(``mesh.metadata["symmetry"]`` of the template library).

A known ambiguity of the perturbed split: the wooden box's 0.35 m and 0.30 m sides differ by less
than the +-20 % per-axis scale, so some variants are longer across than high, and the right fit of
the drawn shape is then 90 degrees from the template's pose (ADD-S stays small); the rotation
error counts it as a miss.

The row ``default_geomsym`` scores the same fits with the near-symmetries found from the shape
(``symmetry.with_geometric``). The templates' metadata now holds them (the guitar's half-turn
about its neck), so the row equals ``default`` for the built-in templates; it stays as a check.
The RESULT line uses the metadata, as the issue asks.

``--depth relative``: the same cases as ``--depth none`` with the depth map replaced by
``a depth + b`` (``a``, ``b`` unknown to the fit, drawn per case), as a monocular depth model gives
it; the fit scores its shape (``Pose6DConfig.depth_is_metric=False``) and the hands and the size
prior still set the distance.

``--depth none``: no depth map. The cases are then drawn with ``make_case(contact=True)``: the
object slid towards one hand until it touches the body without entering it, and the hands whose
palm is within 1.5 cm of it labelled in contact; the fit gets those labels, and the touching hand
and the template's metric size are its only depth cues (``pose6d.ray_prior``).

Reported per split and method: median rotation error (deg), median translation error (cm), median
ADD-S (cm), the share within 10 deg and 5 cm, seconds per frame. Methods: ``coarse`` (the best
hypothesis before refinement), ``default`` (the full fit) and ``phosa`` (silhouette-only optimisation
from random initial rotations, a PHOSA-like baseline).

    python benchmarks/pose6d_accuracy.py --quick
    python benchmarks/pose6d_accuracy.py --per-split 20 --methods all [--preset paper]
    python benchmarks/pose6d_accuracy.py --per-split 20 --methods default --depth none
    python benchmarks/pose6d_accuracy.py --per-split 6 --variants homography,cube24,no_icp
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np

from reference_builder import templates
from reference_builder.pose6d import Pose6DConfig, fit_object_poses
from reference_builder.pose6d.synthetic import evaluate, make_case, with_geometric_symmetry

CATEGORIES = ("wooden_box", "camera", "guitar", "chair", "microphone", "mop")
QUICK_CATEGORIES = ("wooden_box", "camera")


def summarize(rows: list[dict]) -> dict:
    if not rows:
        return {"n": 0, "rot": float("nan"), "trans": float("nan"), "adds": float("nan"), "within": float("nan"), "s": float("nan")}
    return {
        "n": len(rows),
        "rot": float(np.median([r["rot_deg"] for r in rows])),
        "trans": float(np.median([r["trans_cm"] for r in rows])),
        "adds": float(np.median([r["adds_cm"] for r in rows])),
        "within": 100.0 * float(np.mean([r["within"] for r in rows])),
        "s": float(np.mean([r["seconds"] for r in rows])),
    }


# design alternatives the issue asks to measure; each runs as its own method with --variants
VARIANTS = {
    "homography": dict(homography_filter=True),  # the paper's RANSAC homography filter before PnP
    "cube24": dict(search_view_set="cube24"),  # the paper's 24 views for the texture-free search
    "no_icp": dict(use_icp=False),  # silhouette/depth render-and-compare and features only
    "no_features": dict(use_features=False),  # texture-free paths only
}


def relative_depth(depth_m: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """``a depth + b`` on the rendered pixels (0 stays unknown), ``a`` in [0.2, 2] and ``b`` in
    [0, 1] drawn per case: depth known up to an affine map, as a monocular depth model gives it
    (the paper's input). Its own generator, so the cases match ``--depth none``'s."""
    a, b = rng.uniform(0.2, 2.0), rng.uniform(0.0, 1.0)
    d = np.asarray(depth_m, np.float32)
    return np.where(d > 0, a * d + b, 0.0).astype(np.float32)


def run(
    per_split: int,
    methods: str,
    preset: str,
    quick: bool,
    seed: int = 0,
    verbose: bool = True,
    variants: tuple[str, ...] = (),
    depth: str = "metric",
) -> dict:
    cats = QUICK_CATEGORIES if quick else CATEGORIES
    cfg = Pose6DConfig.named(preset, depth_is_metric=depth == "metric")
    if quick:
        cfg = cfg.replace(stage_iters=(20, 20, 10))
    method_list = ["coarse", "default", "default_geomsym"] + (["phosa"] if methods == "all" else []) + list(variants)
    results: dict[tuple[str, str], list[dict]] = {}
    tpl_cache = {c: templates.make_template(c) for c in cats}
    geo_sym = {c: with_geometric_symmetry(t.metadata.get("symmetry", {"type": "none"}), t) for c, t in tpl_cache.items()}
    rng = np.random.default_rng(seed)
    from tqdm import tqdm

    jobs = [(split, cats[i % len(cats)]) for split in ("exact", "perturbed") for i in range(per_split)]
    for k, (split, cat) in enumerate(tqdm(jobs, desc="pose6d cases", disable=not verbose)):
        tpl = tpl_cache[cat]
        if depth in ("none", "relative"):
            # the object touches a hand (the case's labels say which); no depth map at all, or
            # one known up to an unknown scale and shift (what a monocular depth model gives)
            case = make_case(tpl, cat, split, rng, contact=True)
            rel = None if depth == "none" else relative_depth(case.observation.depth, np.random.default_rng([seed, k]))
            case.observation = dataclasses.replace(case.observation, depth=rel)
        else:
            case = make_case(tpl, cat, split, rng)
        contact = case.hand_contact
        fit = fit_object_poses([case.observation], tpl, case.joints[None], case.global_rot[None], hand_contact=contact, config=cfg)[0]
        results.setdefault(("default", split), []).append(evaluate(case, tpl, fit, False))
        results.setdefault(("default_geomsym", split), []).append(evaluate(case, tpl, fit, False, geo_sym[cat]))
        results.setdefault(("coarse", split), []).append(evaluate(case, tpl, fit, True))
        if "phosa" in method_list:
            pcfg = cfg.replace(phosa_inits=4, use_features=False, use_search=False, refine_candidates=4)
            pfit = fit_object_poses([case.observation], tpl, case.joints[None], case.global_rot[None], hand_contact=contact, config=pcfg)[0]
            results.setdefault(("phosa", split), []).append(evaluate(case, tpl, pfit, False))
        for name in variants:
            vfit = fit_object_poses(
                [case.observation],
                tpl,
                case.joints[None],
                case.global_rot[None],
                hand_contact=contact,
                config=cfg.replace(**VARIANTS[name]),
            )[0]
            results.setdefault((name, split), []).append(evaluate(case, tpl, vfit, False))
        if verbose:
            e = results[("default", split)][-1]
            tqdm.write(
                f"  {split:9s} {cat:11s} rot {e['rot_deg']:6.1f} deg  trans {e['trans_cm']:5.1f} cm  "
                f"{fit.method:24s} iou {fit.silhouette_iou:.2f} {fit.seconds:5.1f} s {','.join(fit.flags)}"
            )
    return {k: summarize(v) for k, v in results.items()}, method_list, cfg


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="object 6-DoF accuracy against hidden ground truth")
    ap.add_argument("--per-split", type=int, default=20)
    ap.add_argument("--methods", choices=("default", "all"), default="default")
    ap.add_argument("--preset", choices=("default", "paper"), default="default")
    ap.add_argument("--quick", action="store_true", help="a small fixed subset at fast settings (CI smoke)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--variants", default="", help=f"comma-separated design alternatives: {','.join(VARIANTS)}")
    ap.add_argument(
        "--depth",
        choices=("metric", "relative", "none"),
        default="metric",
        help="none: no depth map; the object touches a hand, whose contact label is the only metric depth cue; "
        "relative: the same cases with depth known up to an unknown scale and shift",
    )
    args = ap.parse_args(argv)
    variants = tuple(v for v in args.variants.split(",") if v)
    unknown = [v for v in variants if v not in VARIANTS]
    if unknown:
        ap.error(f"unknown variant(s) {unknown}; choose from {sorted(VARIANTS)}")
    per_split = min(args.per_split, 3) if args.quick else args.per_split
    t0 = time.perf_counter()
    summary, method_list, cfg = run(per_split, args.methods, args.preset, args.quick, args.seed, variants=variants, depth=args.depth)
    print(
        f"depth={args.depth} preset={cfg.preset} work_px={cfg.work_px} stage_iters={cfg.stage_iters} "
        f"search={cfg.search_view_set} features={cfg.features} quick={args.quick} "
        f"({time.perf_counter() - t0:.0f} s total)"
    )
    for m in method_list:
        for split in ("exact", "perturbed"):
            s = summary.get((m, split))
            print(
                f"{m:8s} {split:9s} n={s['n']:3d} median_rot={s['rot']:6.2f} deg median_trans={s['trans']:6.2f} cm "
                f"median_ADD-S={s['adds']:6.2f} cm within_10deg_5cm={s['within']:5.1f} % s_per_frame={s['s']:.1f}"
            )
    ex, pe = summary[("default", "exact")], summary[("default", "perturbed")]
    print(
        f"RESULT exact_within_pct={ex['within']:.1f} perturbed_within_pct={pe['within']:.1f} "
        f"median_rot_deg={ex['rot']:.2f} median_trans_cm={ex['trans']:.2f} s_per_frame={(ex['s'] + pe['s']) / 2:.1f}"
        + ("" if args.depth == "metric" else f" depth={args.depth}")
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
