"""Build every prompt of ``benchmarks/prompts.txt`` (or a ``--quick`` subset) and check each bundle
with simple kinematic predicates of its primitive and its reference IV (<= 5 cm^3 a frame); print
the share that build and pass, the refusals with their reasons, and a ``RESULT`` line.

Builds use small settings (3 milestones, 96 px renders, 40 uplift iterations, 3 cm remesh, the
renderer's object pose; the fingers closed onto the object and the hands shown clear of it, as by
default, since IV is scored on them): this checks what the prompt turns into, not image quality;
``--full`` builds with the defaults instead (to time a real build: the RESULT line's median).

    python benchmarks/prompt_suite.py [--quick] [--match REGEX] [--full] [--jobs N] [--file PROMPTS] [--vocab auto|lexicon|embedding]
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
import re
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent


SMALL = dict(milestones=3, image_size=96, uplift_iterations=40, max_edge_m=0.03, pose6d="gt", progress=False)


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


def _surface_below_m(mesh, pos, q, point) -> float:
    """Height of the posed object's surface straight below ``point`` (-inf when there is none)."""
    from zerohoi_env import rotations as rot

    local_origin = rot.rotate(rot.conjugate(q), np.asarray(point) - pos)
    local_down = rot.rotate(rot.conjugate(q), np.array([0.0, 0.0, -1.0]))
    locs, _, _ = mesh.ray.intersects_location(local_origin[None], local_down[None], multiple_hits=False)
    if len(locs) == 0:
        return -np.inf
    return float((rot.rotate(q, locs[0]) + pos)[2])


IV_LIMIT_CM3 = 5.0
"""Issue 16's bound on the reference's IV (cm^3 a frame), part of every prompt's pass."""


def reference_iv_cm3(bundle) -> float:
    """The reference's hand-object IV (``metrics.iv``, the v2 hands with the reference's fingers),
    cm^3 a frame: the shown hands, 4.5 mm off the surface by default (``BuildConfig.clear_hands``)."""
    from metrics.iv import interpenetration_volume

    if not (bundle.hand_contact["left"] or bundle.hand_contact["right"]):
        return 0.0
    return interpenetration_volume(bundle.reference, bundle.object_mesh)


def predicates(bundle) -> dict[str, bool]:
    """Kinematic predicates of the bundle's primitive (metres, world frame, floor at z = 0), as
    issue 16 states them: the labelled hands touch the object in at least half of their held
    frames, and per primitive (from the floor: the object starts within 3 cm of the floor and ends
    >= 0.5 m higher while the pelvis dips >= 0.25 m; push: the object moves >= 0.5 m along the
    facing direction on the floor; carry: both feet step and the object stays within 10 cm of the
    hands; ...). With them, every prompt's pass needs reference IV <= ``IV_LIMIT_CM3``
    (:func:`reference_iv_cm3`)."""
    from metrics.cp import hand_vertex_distance
    from zerohoi_env import rotations as rot
    from zerohoi_env.body import body_mesh

    ref = bundle.reference
    prim = bundle.provenance["motion"].get("primitive", "")
    j = ref.joints
    verts = ref.object_vertices(np.asarray(bundle.object_mesh.vertices))
    low_z = verts[:, :, 2].min(axis=1)
    obj_z = ref.object_pos[:, 2]
    hands = [i for i, side in enumerate(("left", "right")) if bundle.hand_contact[side]]
    heading = rot.rotate(rot.from_yaw(rot.yaw(ref.local_rot[0, 0])), np.array([1.0, 0.0, 0.0]))
    out = {}
    shares = bundle.provenance["checks"].get("hand_contact_share", {})
    for i in hands:
        side = ("left", "right")[i]
        out[f"{side}_hand_touches"] = shares.get(side, 0.0) >= 0.5
    if prim == "lift":
        out["object_rises_15cm"] = obj_z.max() - obj_z[0] > 0.15
    if prim.startswith("raise"):
        half_h = 0.5 * float(bundle.object_mesh.extents[2])
        out["object_above_head"] = (obj_z - half_h).max() > j[:, 15, 2].max() - 0.05
    if prim.endswith("_from_floor"):
        out["starts_within_3cm_of_floor"] = abs(low_z[0]) <= 0.03
        out["ends_50cm_higher"] = low_z[-1] - low_z[0] >= 0.5
        out["pelvis_dips_25cm"] = ref.root_pos[:, 2].min() <= ref.root_pos[0, 2] - 0.25
    if prim == "push":
        out["object_stays_on_floor"] = np.ptp(low_z) < 0.03 and abs(low_z[0]) <= 0.03
        out["object_moves_forward_50cm"] = float((ref.object_pos[-1] - ref.object_pos[0]) @ heading) >= 0.5
    if prim in ("walk_hold", "carry"):
        out["walks_1m"] = float((ref.root_pos[-1] - ref.root_pos[0]) @ heading) > 1.0
        steps = np.linalg.norm(j[-1, [7, 8], :2] - j[0, [7, 8], :2], axis=-1)
        out["both_feet_step"] = bool(np.all(steps > 0.2))
        near = hand_vertex_distance(j, verts)[:, hands]
        out["object_within_10cm_of_hands"] = bool(np.all(near <= 0.10))
    if prim == "put_down":
        out["starts_50cm_higher"] = low_z[0] - low_z[-1] >= 0.5
        out["ends_within_3cm_of_floor"] = abs(low_z[-1]) <= 0.03
        out["pelvis_dips_25cm"] = ref.root_pos[:, 2].min() <= ref.root_pos[0, 2] - 0.25
        out["hands_let_go_10cm"] = bool(hand_vertex_distance(j[-2:], verts[-2:])[-1, hands].min() >= 0.1)
    if prim == "put_down_on_table":
        (table,) = bundle.supports
        lo, hi = table.bounds_m
        out["starts_5cm_above_the_table"] = low_z[0] - table.top_m >= 0.05
        out["ends_on_the_table_3cm"] = abs(low_z[-1] - table.top_m) <= 0.03
        out["over_the_table"] = bool(np.all((verts[-1, :, :2] >= lo[:2]) & (verts[-1, :, :2] <= hi[:2])))
        grot = ref.global_rot
        inside = [np.all((m.vertices >= lo) & (m.vertices <= hi), axis=1).sum() for m in (body_mesh(j[t], grot[t]) for t in range(len(j)))]
        out["body_clears_the_table"] = max(inside) == 0
        out["hands_let_go_10cm"] = bool(hand_vertex_distance(j[-2:], verts[-2:])[-1, hands].min() >= 0.1)
    if prim == "pull":
        out["object_stays_on_floor"] = np.ptp(low_z) < 0.03 and abs(low_z[0]) <= 0.03
        out["object_moves_back_50cm"] = float((ref.object_pos[-1] - ref.object_pos[0]) @ heading) <= -0.5
    if prim == "drink":
        # At its most tilted the vessel touches the face (the head capsule is about 10 cm around joint 15).
        tilt = rot.angle_between(ref.object_rot, ref.object_rot[:1])
        most = int(np.argmax(tilt))
        out["tilts_60deg"] = bool(np.degrees(tilt[most]) >= 60.0)
        out["at_the_face_15cm"] = float(np.linalg.norm(verts[most] - j[most, 15], axis=-1).min()) <= 0.15
    if prim == "kick":
        moved = np.linalg.norm(ref.object_pos - ref.object_pos[0], axis=-1) > 0.01
        start = int(np.argmax(moved)) if moved.any() else len(moved) - 1
        feet = j[max(start - 1, 0), [7, 8, 10, 11]]
        out["starts_within_3cm_of_floor"] = abs(low_z[0]) <= 0.03
        out["a_foot_reaches_it_as_it_starts"] = float(np.linalg.norm(verts[max(start - 1, 0)][None] - feet[:, None], axis=-1).min()) <= 0.05
        out["object_moves_forward_1m"] = float((ref.object_pos[-1] - ref.object_pos[0]) @ heading) >= 1.0
    if prim == "throw":
        out["object_moves_forward_2m"] = float((ref.object_pos[-1] - ref.object_pos[0]) @ heading) >= 2.0
        out["object_leaves_the_hands_1m"] = bool(hand_vertex_distance(j[-2:], verts[-2:])[-1, hands].min() >= 1.0)
        out["object_flies_30cm_up"] = obj_z.max() - obj_z[0] >= 0.3
    if prim == "sit_down":
        # Seats differ in height (a yoga ball's top is 10 cm above a chair's seat), so the pelvis is
        # checked against the surface under it, not against a fixed drop.
        seat_z = _surface_below_m(bundle.object_mesh, ref.object_pos[-1], ref.object_rot[-1], ref.root_pos[-1])
        out["pelvis_lowers_20cm"] = ref.root_pos[-1, 2] < ref.root_pos[0, 2] - 0.2
        out["pelvis_on_the_seat"] = 0.0 < ref.root_pos[-1, 2] - seat_z < 0.3
    if prim == "stand_up":
        seat_z = _surface_below_m(bundle.object_mesh, ref.object_pos[0], ref.object_rot[0], ref.root_pos[0])
        out["starts_on_the_seat"] = 0.0 < ref.root_pos[0, 2] - seat_z < 0.3
        out["pelvis_rises_20cm"] = ref.root_pos[-1, 2] > ref.root_pos[0, 2] + 0.2
    return out


def check_prompt(i: int, text: str, opts: dict, full: bool, tmp: str) -> dict:
    """Build one prompt and check it: ``{"status": "refused"|"pass"|"fail", ...}``."""
    from reference_builder.pipeline import BuildConfig, build

    kw = {}
    if "mesh" in opts:
        kw["object_mesh"] = make_mesh(opts["mesh"], Path(tmp), re.sub(r"\W+", "_", opts.get("category", f"obj{i}")))
    if "category" in opts:
        kw["category"] = opts["category"]
    t0 = time.perf_counter()
    try:
        res = build(text, BuildConfig(**({"progress": False} if full else SMALL), **kw))
    except ValueError as exc:
        return {"status": "refused", "why": f"{type(exc).__name__}: {exc}"}
    seconds = time.perf_counter() - t0
    iv = reference_iv_cm3(res.bundle)
    preds = {**predicates(res.bundle), "reference_iv_le_5cm3": bool(iv <= IV_LIMIT_CM3)}
    am = res.bundle.provenance["prompt"].get("action_match") or {}
    return {
        "status": "pass" if all(preds.values()) else "fail",
        "seconds": seconds,
        "iv": iv,
        "preds": preds,
        "primitive": res.bundle.provenance["motion"].get("primitive"),
        "match": f"[{am.get('method')} {am.get('similarity')}]",
    }


def _one_core(vocab: str) -> None:
    os.environ["ZEROHOI_VOCAB"] = vocab
    import torch

    torch.set_num_threads(1)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--file", default=str(HERE / "prompts.txt"))
    ap.add_argument("--quick", action="store_true", help="every third prompt")
    ap.add_argument("--match", default=None, help="only the prompts matching this regular expression")
    ap.add_argument("--full", action="store_true", help="the default build settings instead of the small ones (to time a real build)")
    ap.add_argument("--vocab", choices=("auto", "lexicon", "embedding"), default="auto")
    ap.add_argument("--jobs", type=int, default=1, help="builds side by side, one core each")
    args = ap.parse_args(argv)
    os.environ["ZEROHOI_VOCAB"] = args.vocab
    prompts = read_prompts(Path(args.file))
    if args.quick:
        prompts = prompts[::3]
    if args.match:
        prompts = [(t, o) for t, o in prompts if re.search(args.match, t)]
    if args.jobs < 1:
        ap.error("--jobs must be at least 1")
    t_all = time.perf_counter()
    records = []
    with tempfile.TemporaryDirectory() as tmp:
        jobs = [(i, text, opts, args.full, tmp) for i, (text, opts) in enumerate(prompts)]
        if args.jobs == 1:
            results = (check_prompt(*job) for job in jobs)
        else:
            os.environ["OMP_NUM_THREADS"] = "1"
            pool = ProcessPoolExecutor(
                args.jobs, mp_context=multiprocessing.get_context("spawn"), initializer=_one_core, initargs=(args.vocab,)
            )
            results = pool.map(check_prompt, *zip(*jobs))
        for (text, _), r in zip(prompts, results):
            records.append((text, r))
            if r["status"] == "refused":
                print(f"REFUSED {text!r}: {r['why']}", flush=True)
            else:
                print(
                    f"{r['status'].upper()} {text!r}: {r['primitive']} {r['match']} {r['preds']} IV {r['iv']:.1f} cm3 ({r['seconds']:.1f} s)",
                    flush=True,
                )
        if args.jobs > 1:
            pool.shutdown()
    n = len(prompts)
    done = [r for _, r in records if r["status"] != "refused"]
    passed = sum(r["status"] == "pass" for r in done)
    iv_ok = sum(r["iv"] <= IV_LIMIT_CM3 for r in done)
    seconds = [r["seconds"] for r in done]
    refusals = [(t, r["why"]) for t, r in records if r["status"] == "refused"]
    print(f"\nbuilt {len(done)}/{n}, built and passed {passed}/{n}; refusals {len(refusals)}:")
    for text, why in refusals:
        print(f"  {text!r}: {why}")
    for text, r in records:
        if r["status"] == "fail":
            print(f"  failed predicates {text!r}: {[k for k, v in r['preds'].items() if not v]}")
    print(
        f"RESULT prompts={n} built={len(done)} passed={passed} refused={len(refusals)} "
        f"pass_share={passed / max(n, 1):.3f} iv_le_5cm3={iv_ok}/{len(done)} median_build_s={np.median(seconds) if seconds else 0:.1f} "
        f"settings={'full' if args.full else 'small'} vocab={args.vocab} jobs={args.jobs} seconds={time.perf_counter() - t_all:.0f}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
