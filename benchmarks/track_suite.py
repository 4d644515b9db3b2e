"""The ``track`` baseline against PD playback on the built-in tasks.

For each task: PD playback (``HOITrackEnv``, zero residual action, until it terminates or the
reference ends) and ``baselines.track.track`` (the ``--preset``, seed 0), both scored with
``metrics.score`` against the task's reference. Columns:

* ``success``: no fall (nor early termination, for PD playback) and the object within 10 cm of its
  reference at the reference's last frame (a run that ends early fails);
* ``CP_ref``: CP (CHOIS's rule) over the frames where the *reference* has hand contact; frames a
  run did not reach count as no contact;
* ``IV`` against ``IV_kin``, the kinematic reference's own IV (``iv_not_worse`` counts IV <= IV_kin),
  and against ``IV_drive``, the IV of the task's drive (``TaskBundle.drive_or_reference``: a
  reference built with clear hands shows them 4.5 mm off the object, where IV is 0, and drives
  them on it, where a touching palm encloses IV's surface voxels as any simulated contact does;
  ``iv_not_worse_drive``);
* ``FS`` mm/frame, ``MPJPE`` mm against the reference (over the frames a run reached: both the
  env and the tracker stop where the env's episode terminates, so a run that terminated early
  looks better than it is; ``ok`` says it failed), ``s/sim_s`` wall seconds per simulated second.

The rows ``track`` and ``pd-playback`` are the v0 env's rigid body and residual base
(``TrackerConfig(fingers=False, feedforward=False)``, ``HOITrackEnv(version=0)``). With
``--fingers`` each task is also run on the latest env's (v5: the articulated hands on
``SimConfig.v4()``, the feedforward base with the ground reaction: ``TrackerConfig()``'s default,
``HOITrackEnv(version=VERSION)``; methods
``track+fingers`` and ``pd+fingers``), in the same run;
``--grip-contact``/``--grip-noise`` set the fingered tracker's grip (``TrackerConfig``), and
``--skip-rigid`` leaves the rigid rows out. ``--lookahead N`` sets the tracker's PD safeguard on
both bodies (``TrackerConfig.lookahead_steps``, 0: off; with ``--lookahead-top``); ``--seeds N`` runs the
tracker with seeds ``--seed`` to ``--seed + N - 1`` (they differ in the sampling) and counts a task
as held only when every seed holds it: the row is the worst seed's, ``seeds_cm`` every seed's final
object error.

Usage: ``MUJOCO_GL=egl OMP_NUM_THREADS=1 taskset -c 1 python benchmarks/track_suite.py [--tasks A,B] [--preset cpu|test] [--frames N] [--fingers]``
Ends with ``RESULT tasks=.. success=.. cp_contact_min=.. iv_not_worse=.. iv_not_worse_drive=.. fs_mean=.. mpjpe_mm=.. s_per_sim_s=..``
(the track figures) followed by the same figures for PD playback, prefixed ``pd_``, and with
``--fingers`` those of the fingered body, prefixed ``fingers_`` and ``pd_fingers_``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from baselines.track import TrackerConfig, track
from metrics import score
from metrics.scoring import score_with_frames
from zerohoi_env.envs.registration import VERSION
from zerohoi_env.envs.track import HOITrackEnv
from zerohoi_env.tasks import TaskBundle, list_tasks

SUCCESS_OBJECT_ERR_M = 0.10


def pd_playback(bundle: TaskBundle, num_frames: int, fingers: bool = False):
    """(motion, success, seconds) of the env's zero-residual rollout: v1 with fingers, v0 without."""
    env = HOITrackEnv(bundle, version=VERSION if fingers else 0)
    env.reset(seed=0)
    started, steps, terminated = time.perf_counter(), 0, False
    while steps < num_frames - 1:
        _, _, terminated, truncated, info = env.step(np.zeros(env.action_space.shape))
        steps += 1
        if terminated or truncated:
            break
    seconds = time.perf_counter() - started
    motion = env.rollout_motion()
    ok = (not terminated) and motion.num_frames == num_frames and info["object_pos_err_m"] < SUCCESS_OBJECT_ERR_M
    return motion, bool(ok), seconds / (steps / motion.fps)


def row(
    bundle: TaskBundle, motion, success: bool, s_per_sim_s: float, ref_contact: np.ndarray, iv_kin: float, iv_drive: float, num_frames: int
) -> dict:
    scores = score(motion, bundle.object_mesh, reference=bundle.reference)
    _, frames = score_with_frames(motion, bundle.object_mesh)
    contact = np.zeros(num_frames, bool)
    contact[: motion.num_frames] = frames["contact"][:num_frames] > 0.5
    cp_ref = 100.0 * contact[ref_contact].mean() if ref_contact.any() else float("nan")
    err = np.linalg.norm(motion.object_pos[-1] - bundle.reference.object_pos[motion.num_frames - 1])
    return {
        "success": success,
        "frames": motion.num_frames,
        "obj_err_cm": 100 * err,
        "CP_ref": cp_ref,
        "IV": scores["IV"]["value"],
        "IV_kin": iv_kin,
        "IV_drive": iv_drive,
        "FS": scores["FS"]["value"],
        "MPJPE": scores["MPJPE"]["value"],
        "s_per_sim_s": s_per_sim_s,
    }


def summary(rows: list[dict], prefix: str = "") -> str:
    cps = [r["CP_ref"] for r in rows if np.isfinite(r["CP_ref"])]
    figures = {
        "tasks": len(rows),
        "success": sum(r["success"] for r in rows),
        "cp_contact_min": f"{min(cps):.1f}" if cps else "nan",
        "iv_not_worse": sum(r["IV"] <= r["IV_kin"] + 1e-9 for r in rows),
        "iv_not_worse_drive": sum(r["IV"] <= r["IV_drive"] + 1e-9 for r in rows),
        "fs_mean": f"{np.mean([r['FS'] for r in rows]):.3f}",
        "mpjpe_mm": f"{np.mean([r['MPJPE'] for r in rows]):.1f}",
        "s_per_sim_s": f"{np.mean([r['s_per_sim_s'] for r in rows]):.2f}",
    }
    return " ".join(f"{prefix}{k}={v}" for k, v in figures.items())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", default=",".join(list_tasks()), help="comma-separated task names (default: the 12 built-in)")
    parser.add_argument("--preset", default="cpu", choices=("cpu", "test"))
    parser.add_argument("--frames", type=int, default=None, help="simulate only the first N frames of each task")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--seeds", type=int, default=1, help="tracker seeds per task (a task counts as held when all hold)")
    parser.add_argument("--fingers", action="store_true", help="also run the articulated-hand body (rows track+fingers, pd+fingers)")
    parser.add_argument("--skip-rigid", action="store_true", help="with --fingers: leave the rigid-hand rows out")
    parser.add_argument("--grip-contact", type=float, default=0.0, help="TrackerConfig.grip_contact of the fingered tracker")
    parser.add_argument("--grip-noise", type=float, default=0.0, help="TrackerConfig.grip_noise of the fingered tracker")
    parser.add_argument(
        "--lookahead", type=int, default=None, help="TrackerConfig.lookahead_steps (the PD safeguard; default: the preset's)"
    )
    parser.add_argument("--lookahead-top", type=int, default=None, help="TrackerConfig.lookahead_top (default: the preset's)")
    parser.add_argument("--feedforward", type=int, default=None, choices=(0, 1), help="TrackerConfig.feedforward (default: the preset's)")
    parser.add_argument("--support", type=int, default=None, choices=(0, 1), help="TrackerConfig.support (default: the preset's)")
    parser.add_argument("--squeeze-m", type=float, default=None, help="TrackerConfig.squeeze_m (default: the preset's)")
    args = parser.parse_args()
    overrides = (
        ("lookahead_steps", args.lookahead),
        ("lookahead_top", args.lookahead_top),
        ("feedforward", None if args.feedforward is None else bool(args.feedforward)),
        ("squeeze_m", args.squeeze_m),
        ("support", None if args.support is None else bool(args.support)),
    )
    guard = {k: v for k, v in overrides if v is not None}
    config = getattr(TrackerConfig, args.preset)(**{"fingers": False, "feedforward": False, **guard})
    bodies = ([] if args.skip_rigid and args.fingers else [False]) + ([True] if args.fingers else [])
    finger_config = getattr(TrackerConfig, args.preset)(fingers=True, grip_contact=args.grip_contact, grip_noise=args.grip_noise, **guard)
    names = {False: ("track", "pd-playback"), True: ("track+fingers", "pd+fingers")}
    header = f"{'task':16s} {'method':13s} {'ok':>3s} {'frames':>6s} {'obj_cm':>6s} {'CP_ref%':>7s} {'IV':>7s} {'IV_kin':>7s} {'IV_drv':>7s} {'FS':>6s} {'MPJPE':>6s} {'s/sim_s':>7s} seeds_cm"
    print(header)
    rows: dict[str, list[dict]] = {method: [] for fingers in bodies for method in names[fingers]}
    for name in args.tasks.split(","):
        bundle = TaskBundle.load(name)
        n = bundle.reference.num_frames if args.frames is None else min(args.frames, bundle.reference.num_frames)
        _, ref_frames = score_with_frames(bundle.reference, bundle.object_mesh)
        ref_contact = ref_frames["contact"][:n] > 0.5
        iv_kin = score(bundle.reference, bundle.object_mesh)["IV"]["value"]
        iv_drive = iv_kin if bundle.drive is None else score(bundle.drive, bundle.object_mesh)["IV"]["value"]
        for fingers in bodies:
            pd_motion, pd_ok, pd_speed = pd_playback(bundle, n, fingers)
            runs = [
                track(bundle, finger_config if fingers else config, seed, num_frames=n, progress=False)
                for seed in range(args.seed, args.seed + args.seeds)
            ]
            result = min(runs, key=lambda r: (r.outcome["success"], -r.outcome["object_err_final_m"]))
            seeds_cm = "/".join(f"{100 * r.outcome['object_err_final_m']:.0f}" for r in runs)
            track_name, pd_name = names[fingers]
            for method, motion, ok, speed, note in (
                (track_name, result.motion, all(r.outcome["success"] for r in runs), result.outcome["s_per_sim_s"], seeds_cm),
                (pd_name, pd_motion, pd_ok, pd_speed, "-"),
            ):
                r = row(bundle, motion, ok, speed, ref_contact, iv_kin, iv_drive, n)
                rows[method].append(r)
                print(
                    f"{name:16s} {method:13s} {'yes' if r['success'] else 'no':>3s} {r['frames']:6d} {r['obj_err_cm']:6.1f} {r['CP_ref']:7.1f} "
                    f"{r['IV']:7.2f} {r['IV_kin']:7.2f} {r['IV_drive']:7.2f} {r['FS']:6.3f} {r['MPJPE']:6.1f} {r['s_per_sim_s']:7.2f} {note}",
                    flush=True,
                )
    prefixes = {"track": "", "pd-playback": "pd_", "track+fingers": "fingers_", "pd+fingers": "pd_fingers_"}
    # Tasks PD playback holds and the tracker (on the same body) does not: the safeguard's aim is 0.
    lost = {names[f][0]: sum(p["success"] and not t["success"] for t, p in zip(rows[names[f][0]], rows[names[f][1]])) for f in bodies}
    print(
        "RESULT "
        + " ".join(summary(found, prefixes[method]) for method, found in rows.items())
        + "".join(f" {prefixes[method]}lost_vs_pd={n}" for method, n in lost.items())
    )


if __name__ == "__main__":
    main()
