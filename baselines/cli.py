"""``zerohoi train``, ``zerohoi eval`` and ``zerohoi export`` (heavy imports happen in ``run_*``)."""

from __future__ import annotations

import argparse
import json
import sys

from zerohoi_env.cli import Command


def register_train(p: argparse.ArgumentParser) -> None:
    p.add_argument("--task", required=True, help="task name or bundle folder")
    p.add_argument("--algo", default="ppo", choices=["ppo"], help="training algorithm (default ppo)")
    p.add_argument("--timesteps", type=int, required=True, help="total env steps (a resumed run continues to this total)")
    p.add_argument("--out", required=True, help="run folder (checkpoints, curve, TensorBoard); reused to resume")
    p.add_argument("--n-envs", type=int, default=2, help="SubprocVecEnv workers (default 2)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--preset", default="cpu", choices=["cpu", "paper"], help="hyperparameter preset (default cpu)")
    p.add_argument("--learning-rate", type=float, help="override the preset's learning rate")
    p.add_argument("--net-arch", help="override the MLP, e.g. 256,256")
    p.add_argument("--n-steps", type=int, help="override steps per worker per rollout")
    p.add_argument("--batch-size", type=int, help="override the minibatch size")
    p.add_argument("--init-noise", type=float, help="override the training episodes' initial-state noise")
    p.add_argument("--checkpoint-every", type=int, default=20_000, help="env steps between checkpoints")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def run_train(args: argparse.Namespace) -> int:
    from baselines import ppo

    config = ppo.preset(
        args.preset,
        learning_rate=args.learning_rate,
        n_steps=args.n_steps,
        batch_size=args.batch_size,
        init_noise=args.init_noise,
        net_arch=None if args.net_arch is None else [int(x) for x in args.net_arch.split(",")],
    )
    res = ppo.train(
        args.task,
        args.timesteps,
        args.out,
        n_envs=args.n_envs,
        seed=args.seed,
        config=config,
        checkpoint_every=args.checkpoint_every,
        progress=not args.no_progress,
        command="zerohoi " + " ".join(sys.argv[1:]),
    )
    last = res.curve[-1] if res.curve else {}
    print(
        f"trained {res.num_timesteps} steps in {res.wall_s:.0f} s; last rollout: return {last.get('ep_return_mean', float('nan')):.3f}, "
        f"episode length {last.get('ep_len_mean', float('nan')):.1f}"
    )
    print(f"policy: {res.best_path} (best), {res.last_path} (last); evaluate with --method ppo:{res.best_path}")
    return 0


def register_eval(p: argparse.ArgumentParser) -> None:
    p.add_argument("--task", required=True, help="task name or bundle folder")
    p.add_argument(
        "--method",
        required=True,
        help="kinematic | pd-playback | ppo | zero-action | random | ppo:CHECKPOINT | chois:PATH | hoidiff:PATH | "
        "generic:PATH | module:function",
    )
    p.add_argument("--episodes", type=int, default=1, help="episodes (seeds seed .. seed+E-1)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--init-noise", type=float, default=0.0, help="seeded initial-state noise (rad, rad/s)")
    p.add_argument("--action-mode", choices=["residual", "absolute"], help="override the method's action mode")
    p.add_argument("--stochastic", action="store_true", help="PPO samples actions instead of taking the mean")
    p.add_argument("--video", help="write an .mp4 of the (first) rollout with the reference ghost")
    p.add_argument("--object-mesh", help="importers: the object mesh")
    p.add_argument("--mesh-dir", help="importers: CHOIS per-frame meshes / HOI-Diff mesh folder")
    p.add_argument("--fps", type=float, help="importers: the file's frame rate (HOI-Diff default 20)")
    p.add_argument("--index", type=int, default=0, help="importers: which sequence of the file or folder")
    p.add_argument("--up", choices=["z", "y"], help="generic importer: the file's up axis (default z)")
    p.add_argument("--out", default="zerohoi_eval", help="folder for the motions and metrics (default zerohoi_eval)")
    p.add_argument("--json", action="store_true", help="print machine-readable results")


def _fmt(value) -> str:
    if value is None:
        return "n/a"
    if isinstance(value, bool):
        return "yes" if value else "no"
    return f"{value:.4g}" if isinstance(value, float) else str(value)


def run_eval(args: argparse.Namespace) -> int:
    from pathlib import Path

    from baselines.evaluate import default_motion_path, evaluate
    from zerohoi_env.io import atomic_write_bytes

    if args.episodes < 1:
        raise ValueError(f"--episodes: expected at least 1, got {args.episodes}")
    out = Path(args.out)
    results = []
    for k in range(args.episodes):
        res = evaluate(
            args.task,
            args.method,
            seed=args.seed + k,
            init_noise=args.init_noise,
            action_mode=args.action_mode,
            deterministic=not args.stochastic,
            video=args.video if k == 0 else None,
            object_mesh=args.object_mesh,
            mesh_dir=args.mesh_dir,
            fps=args.fps,
            index=args.index,
            up=args.up,
        )
        motion_path = res.motion.save(default_motion_path(out, res))
        record = {**res.to_json(), "motion_file": str(motion_path)}
        atomic_write_bytes(motion_path.with_suffix(".json"), (json.dumps(record, indent=2, sort_keys=True) + "\n").encode())
        results.append(record)
    if args.json:
        json.dump(results if len(results) > 1 else results[0], sys.stdout, indent=2, sort_keys=True)
        print()
        return 0
    for r in results:
        print(f"{r['task']}  {r['method']}  seed {r['seed']}  ({r['seconds']:.2f} s)  -> {r['motion_file']}")
        for key in ("success", "episode_len", "label_agreement"):
            if key in r["outcome"]:
                print(f"  {key:<18} {_fmt(r['outcome'][key])}")
        for name, s in r["scores"].items():
            print(f"  {name:<18} {_fmt(s['value']):>10} {s['unit']:<9} {s['definition']}")
    return 0


def register_export(p: argparse.ArgumentParser) -> None:
    p.add_argument("kind", choices=["chois-waypoints"], help="what to export")
    p.add_argument("task", help="task name or bundle folder")
    p.add_argument("--out", required=True, help="output file (.json)")


def run_export(args: argparse.Namespace) -> int:
    from baselines.export import write_chois_waypoints

    print(f"wrote {write_chois_waypoints(args.task, args.out)}")
    return 0


train = Command("train a PPO tracker on a task (resumable, TensorBoard, policy-only export)", register_train, run_train)
eval_ = Command("run a method on a task (kinematic, pd-playback, ppo, imports, module:function) and score it", register_eval, run_eval)
export = Command("export a task for other methods (chois-waypoints)", register_export, run_export)
