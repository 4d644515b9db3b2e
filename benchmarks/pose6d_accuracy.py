"""Accuracy of the object 6-DoF fit (reference_builder.pose6d) against hidden ground truth.

Each case is a synthetic HOI image (the project's numpy rasteriser, the paper's 512 px camera with
focal 700): the project body in a reaching pose and an object in front of it at a uniformly random
orientation, with metric depth. Two splits:
- ``exact``: the object drawn is the template itself;
- ``perturbed``: a variant the estimator never sees: non-uniform scale 0.8 to 1.2 per axis, a
  taper and a smooth bulge of the surface, and a different procedural texture.
Ground truth stays in this script; the estimator gets only the image, masks, depth, camera and the
human. Errors are symmetry-aware (``mesh.metadata["symmetry"]`` of the template library).

Reported per split and method: median rotation error (deg), median translation error (cm), median
ADD-S (cm), the share within 10 deg and 5 cm, seconds per frame. Methods: ``coarse`` (the best
hypothesis before refinement), ``default`` (the full fit) and ``phosa`` (silhouette-only optimisation
from random initial rotations, a PHOSA-like baseline).

    python benchmarks/pose6d_accuracy.py --quick
    python benchmarks/pose6d_accuracy.py --per-split 20 --methods all [--preset paper]
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass

import numpy as np
import trimesh
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from reference_builder import templates
from reference_builder.pose6d import ObjectObservation, Pose6DConfig, fit_object_poses
from reference_builder.render import Camera, RenderMesh, render
from zerohoi_env import body, skeleton
from zerohoi_env import rotations as rot

CATEGORIES = ("wooden_box", "camera", "guitar", "chair", "microphone", "mop")
QUICK_CATEGORIES = ("wooden_box", "camera")


@dataclass
class Case:
    category: str
    split: str
    observation: ObjectObservation
    joints: np.ndarray  # (24,3)
    global_rot: np.ndarray  # (24,4)
    gt_pos: np.ndarray
    gt_rot: np.ndarray  # wxyz


def reaching_pose(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """The project body with both arms reaching forward and down, as when holding something."""
    local = rot.identity((1, 24))
    yaw = np.deg2rad(rng.uniform(60.0, 80.0))
    pitch = np.deg2rad(rng.uniform(15.0, 35.0))
    for name, sign in (("L_Shoulder", -1.0), ("R_Shoulder", 1.0)):
        q = rot.multiply(rot.from_axis_angle(np.array([0.0, pitch * -sign * 0.0, sign * yaw])),
                         rot.identity(()))
        tilt = rot.from_axis_angle(np.array([sign * pitch, 0.0, 0.0]))
        local[0, skeleton.BODY_INDEX[name]] = rot.multiply(tilt, q)
    joints, grot = skeleton.forward_kinematics(np.array([[0.0, 0.0, skeleton.STANDING_ROOT_HEIGHT_M]]), local)
    return joints[0], grot[0]


def perturb(mesh: trimesh.Trimesh, rng: np.random.Generator) -> trimesh.Trimesh:
    """A shape and texture variant of a template (same local frame)."""
    v = np.asarray(mesh.vertices, np.float64).copy()
    ext = np.ptp(v, axis=0)
    v *= rng.uniform(0.8, 1.2, size=3)
    a = int(np.argmax(ext))
    others = [i for i in range(3) if i != a]
    v[:, others] *= (1.0 + rng.uniform(-0.15, 0.15) * v[:, a:a + 1] / max(ext[a], 1e-9))
    size = float(ext.max())
    k = rng.normal(size=3) * (2 * np.pi / size)
    bump = np.sin(v @ k + rng.uniform(0, 2 * np.pi))
    v += np.asarray(mesh.vertex_normals) * (0.015 * size * bump)[:, None]
    out = trimesh.Trimesh(v, np.asarray(mesh.faces), process=False)
    base = tuple(int(c) for c in rng.integers(40, 230, size=3))
    out.visual.vertex_colors = templates.procedural_colours(v, base, seed=int(rng.integers(1 << 30)))
    return out


def make_case(template: trimesh.Trimesh, category: str, split: str, rng: np.random.Generator,
              size_px: int = 512) -> Case:
    joints, grot = reaching_pose(rng)
    drawn = template if split == "exact" else perturb(template, rng)
    radius = float(np.linalg.norm(np.asarray(template.vertices), axis=1).max())
    for _ in range(50):
        q = rot.from_scipy(Rotation.random(random_state=int(rng.integers(1 << 30))))
        hands = joints[[skeleton.L_HAND, skeleton.R_HAND]].mean(0)
        pos = hands + np.array([0.05 + 0.5 * radius + rng.uniform(0.0, 0.1), rng.uniform(-0.1, 0.1),
                                rng.uniform(-0.15, 0.1)])
        world = np.asarray(drawn.vertices) @ rot.to_matrix(q).T + pos
        sample = world[rng.choice(len(world), size=min(2000, len(world)), replace=False)]
        if body.body_signed_distance(sample, joints, grot).min() > 0.0 and world[:, 2].min() > 0.05:
            break
    az = np.deg2rad(rng.uniform(-40.0, 40.0))
    eye = np.array([2.8 * np.cos(az), 2.8 * np.sin(az), rng.uniform(1.0, 1.5)])
    cam = Camera.look_at(eye, [0.3, 0.0, 1.1]).scaled(size_px)
    bm = body.body_mesh(joints, grot)
    out = render([RenderMesh(np.asarray(bm.vertices), np.asarray(bm.faces), label=1, two_sided=False),
                  RenderMesh(world, np.asarray(drawn.faces),
                             np.asarray(drawn.visual.vertex_colors)[:, :3].astype(np.uint8), label=2,
                             two_sided=False)], cam)
    obs = ObjectObservation(rgb=out.rgb, human_mask=out.label == 1, object_mask=out.label == 2,
                            depth=out.depth, camera=cam)
    return Case(category, split, obs, joints, grot, pos, q)


def rotation_error_deg(q_est: np.ndarray, q_gt: np.ndarray, symmetry: dict) -> float:
    R_e, R_g = rot.to_matrix(q_est), rot.to_matrix(q_gt)
    kind = symmetry.get("kind", "none")
    if kind == "spherical":
        return 0.0
    group = [rot.to_matrix(np.asarray(g, float)) for g in symmetry.get("rotations", [[1, 0, 0, 0]])]
    if kind == "axial":
        a = np.asarray(symmetry["axis"], float)
        return min(float(np.degrees(np.arccos(np.clip((R_e @ a) @ (R_g @ G @ a), -1, 1)))) for G in group)
    return min(float(np.degrees(np.arccos(np.clip((np.trace(R_e.T @ R_g @ G) - 1) / 2, -1, 1))))
               for G in group)


def add_s_cm(template: trimesh.Trimesh, pos_e, q_e, s_e, pos_g, q_g, n: int = 800) -> float:
    v = np.asarray(template.vertices)
    v = v[np.random.default_rng(0).choice(len(v), size=min(n, len(v)), replace=False)]
    est = (s_e * v) @ rot.to_matrix(q_e).T + pos_e
    gt = v @ rot.to_matrix(q_g).T + pos_g
    return float(cKDTree(gt).query(est)[0].mean() * 100.0)


def evaluate(case: Case, template: trimesh.Trimesh, fit, use_coarse: bool) -> dict:
    sym = template.metadata.get("symmetry", {"kind": "none"})
    pos, q, s = ((fit.coarse_pos, fit.coarse_rot, fit.coarse_scale) if use_coarse
                 else (fit.object_pos, fit.object_rot, fit.scale))
    r = rotation_error_deg(q, case.gt_rot, sym)
    t = float(np.linalg.norm(pos - case.gt_pos) * 100.0)
    return {"rot_deg": r, "trans_cm": t, "adds_cm": add_s_cm(template, pos, q, s, case.gt_pos, case.gt_rot),
            "within": r <= 10.0 and t <= 5.0, "seconds": fit.seconds}


def summarize(rows: list[dict]) -> dict:
    if not rows:
        return {"n": 0, "rot": float("nan"), "trans": float("nan"), "adds": float("nan"), "within": float("nan"), "s": float("nan")}
    return {"n": len(rows), "rot": float(np.median([r["rot_deg"] for r in rows])),
            "trans": float(np.median([r["trans_cm"] for r in rows])),
            "adds": float(np.median([r["adds_cm"] for r in rows])),
            "within": 100.0 * float(np.mean([r["within"] for r in rows])),
            "s": float(np.mean([r["seconds"] for r in rows]))}


def run(per_split: int, methods: str, preset: str, quick: bool, seed: int = 0, verbose: bool = True) -> dict:
    cats = QUICK_CATEGORIES if quick else CATEGORIES
    cfg = Pose6DConfig.named(preset)
    if quick:
        cfg = cfg.replace(stage_iters=(20, 20, 10), search_view_set="cube24")
    method_list = ["coarse", "default"] + (["phosa"] if methods == "all" else [])
    results: dict[tuple[str, str], list[dict]] = {}
    tpl_cache = {c: templates.make_template(c) for c in cats}
    rng = np.random.default_rng(seed)
    from tqdm import tqdm

    jobs = [(split, cats[i % len(cats)]) for split in ("exact", "perturbed") for i in range(per_split)]
    for split, cat in tqdm(jobs, desc="pose6d cases", disable=not verbose):
        tpl = tpl_cache[cat]
        case = make_case(tpl, cat, split, rng)
        fit = fit_object_poses([case.observation], tpl, case.joints[None], case.global_rot[None],
                               hand_contact=(False, False), config=cfg)[0]
        results.setdefault(("default", split), []).append(evaluate(case, tpl, fit, False))
        results.setdefault(("coarse", split), []).append(evaluate(case, tpl, fit, True))
        if "phosa" in method_list:
            pcfg = cfg.replace(phosa_inits=4, use_features=False, use_search=False, refine_candidates=4)
            pfit = fit_object_poses([case.observation], tpl, case.joints[None], case.global_rot[None],
                                    hand_contact=(False, False), config=pcfg)[0]
            results.setdefault(("phosa", split), []).append(evaluate(case, tpl, pfit, False))
        if verbose:
            e = results[("default", split)][-1]
            tqdm.write(f"  {split:9s} {cat:11s} rot {e['rot_deg']:6.1f} deg  trans {e['trans_cm']:5.1f} cm  "
                       f"{fit.method:24s} iou {fit.silhouette_iou:.2f} {fit.seconds:5.1f} s {','.join(fit.flags)}")
    return {k: summarize(v) for k, v in results.items()}, method_list, cfg


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="object 6-DoF accuracy against hidden ground truth")
    ap.add_argument("--per-split", type=int, default=20)
    ap.add_argument("--methods", choices=("default", "all"), default="default")
    ap.add_argument("--preset", choices=("default", "paper"), default="default")
    ap.add_argument("--quick", action="store_true", help="a small fixed subset at fast settings (CI smoke)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    per_split = min(args.per_split, 3) if args.quick else args.per_split
    t0 = time.perf_counter()
    summary, method_list, cfg = run(per_split, args.methods, args.preset, args.quick, args.seed)
    print(f"preset={cfg.preset} work_px={cfg.work_px} stage_iters={cfg.stage_iters} "
          f"search={cfg.search_view_set} features={cfg.features} quick={args.quick} "
          f"({time.perf_counter() - t0:.0f} s total)")
    for m in method_list:
        for split in ("exact", "perturbed"):
            s = summary.get((m, split))
            print(f"{m:8s} {split:9s} n={s['n']:3d} median_rot={s['rot']:6.2f} deg median_trans={s['trans']:6.2f} cm "
                  f"median_ADD-S={s['adds']:6.2f} cm within_10deg_5cm={s['within']:5.1f} % s_per_frame={s['s']:.1f}")
    ex, pe = summary[("default", "exact")], summary[("default", "perturbed")]
    print(f"RESULT exact_within_pct={ex['within']:.1f} perturbed_within_pct={pe['within']:.1f} "
          f"median_rot_deg={ex['rot']:.2f} median_trans_cm={ex['trans']:.2f} s_per_frame={(ex['s'] + pe['s']) / 2:.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
