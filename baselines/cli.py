"""``zerohoi train``, ``zerohoi eval`` and ``zerohoi export`` (heavy imports happen in ``run_*``)."""

from __future__ import annotations

import argparse
import contextlib
import json
import sys
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path

from zerohoi_env.cli import Command


def register_train(p: argparse.ArgumentParser) -> None:
    p.add_argument("--task", required=True, help="task name or bundle folder")
    p.add_argument("--algo", default="ppo", choices=["ppo"], help="training algorithm (default ppo)")
    p.add_argument("--timesteps", type=int, required=True, help="total env steps (a resumed run continues to this total)")
    p.add_argument("--out", required=True, help="run folder (checkpoints, curve, TensorBoard); a run folder given again resumes")
    p.add_argument("--overwrite", action="store_true", help="start afresh over an existing --out (replaced once training ends)")
    p.add_argument("--n-envs", type=int, default=2, help="SubprocVecEnv workers (default 2)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--preset", default="cpu", choices=["cpu", "paper"], help="hyperparameter preset (default cpu)")
    p.add_argument("--learning-rate", type=float, help="override the preset's learning rate")
    p.add_argument("--net-arch", help="override the MLP, e.g. 256,256")
    p.add_argument("--n-steps", type=int, help="override steps per worker per rollout")
    p.add_argument("--batch-size", type=int, help="override the minibatch size")
    p.add_argument("--init-noise", type=float, help="override the training episodes' initial-state noise")
    p.add_argument(
        "--log-std-init",
        type=float,
        help="override the policy's initial log std of the actions (cpu -1.5: std 0.22 of the action range; -3: 0.05)",
    )
    p.add_argument("--checkpoint-every", type=int, default=20_000, help="env steps between checkpoints")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def run_train(args: argparse.Namespace) -> int:
    from baselines import ppo
    from zerohoi_env.io import check_output, staged_folder

    config = ppo.preset(
        args.preset,
        learning_rate=args.learning_rate,
        n_steps=args.n_steps,
        batch_size=args.batch_size,
        init_noise=args.init_noise,
        log_std_init=args.log_std_init,
        net_arch=None if args.net_arch is None else [int(x) for x in args.net_arch.split(",")],
    )
    out = Path(args.out)
    train = lambda folder: ppo.train(
        args.task,
        args.timesteps,
        folder,
        n_envs=args.n_envs,
        seed=args.seed,
        config=config,
        checkpoint_every=args.checkpoint_every,
        progress=not args.no_progress,
        command="zerohoi " + " ".join(sys.argv[1:]),
    )
    if ppo.is_run_folder(out) and not args.overwrite:
        res = train(out)
        if res.trained_timesteps == 0:  # e.g. a resume with the total already reached
            print(
                f"{out}: already at {res.num_timesteps} steps (--timesteps {args.timesteps}); nothing to train, raise --timesteps to go on"
            )
            return 0
    else:
        check_output(out, args.overwrite)
        # A fresh run over an old one trains beside it: the old run stays until the new one ends.
        # Stopped (Ctrl-C, SIGTERM) or failed after a checkpoint, the new run still ends: what it
        # saved replaces --out (every file written atomically), to be resumed from there.
        stopped = None
        with ppo.sigterm_as_interrupt(), staged_folder(out) as staging:
            try:
                res = train(staging)
            except BaseException as exc:
                if not ppo.has_checkpoint(staging):
                    raise
                stopped = exc
        if stopped is not None:
            steps = ppo.policy_steps(out / "last.pt")
            again = " without --overwrite" if args.overwrite else ""
            print(
                f"zerohoi train: stopped at {steps} steps; the run is saved in {out}; run the command again{again} to resume",
                file=sys.stderr,
            )
            raise stopped
        res = replace(res, out=out, best_path=out / res.best_path.name, last_path=out / res.last_path.name)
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
    p.add_argument("--ground-truth", action="store_true", help="CHOIS importer: read CHOIS's ground truth (gt npz, *_gt meshes)")
    p.add_argument("--joint-regressor", help="CHOIS importer: SMPL-X model .npz (J_regressor) for results without npz")
    p.add_argument("--hoidiff-version", choices=["2024", "head"], help="HOI-Diff importer: the release that wrote the file")
    p.add_argument(
        "--align",
        choices=["none", "first-frame", "procrustes"],
        default="none",
        help="importers: put the motion in the task's frame (tracking metrics need it; default none)",
    )
    p.add_argument(
        "--refine", choices=["pd", "track", "track:test"], help="importers: refine the motion in physics, FS/IV/CP before and after"
    )
    p.add_argument("--out", default="zerohoi_eval", help="folder for the motions and metrics (default zerohoi_eval)")
    p.add_argument("--overwrite", action="store_true", help="replace motions (and --video) of the same task, method and seed")
    p.add_argument("--strict", action="store_true", help="refuse a PPO policy whose record names another task (default: a warning)")
    p.add_argument("--json", action="store_true", help="print machine-readable results")


def _fmt(value) -> str:
    if value is None:
        return "n/a"
    if isinstance(value, bool):
        return "yes" if value else "no"
    return f"{value:.4g}" if isinstance(value, float) else str(value)


def _outcome_line(outcome: dict) -> str:
    """``success`` with its reason: where and why the episode ended, or how far the object ended."""
    from baselines.rollout import SUCCESS_OBJECT_ERR_M

    steps, total = outcome.get("episode_len"), outcome.get("reference_len")
    err = outcome.get("final_object_pos_err_m")
    err_text = "n/a" if err is None else f"{100 * err:.1f} cm"
    limit = f"{100 * SUCCESS_OBJECT_ERR_M:g} cm"
    if outcome.get("success"):
        return f"yes (ran to the reference's end, frame {total}; the object ended {err_text} from its reference, within {limit})"
    if outcome.get("sim_unstable"):
        return f"no (the simulation went unstable by frame {steps} of {total})"
    if outcome.get("terminated_early"):
        reason = TERMINATION_REASONS.get(outcome.get("termination"), str(outcome.get("termination")))
        return f"no (terminated at frame {steps} of {total}: {reason})"
    return f"no (ran to the reference's end, frame {total}, but the object ended {err_text} from its reference; success needs less than {limit})"


TERMINATION_REASONS = {
    "fall": "fall, the humanoid fell",
    "body_deviation": "body_deviation, a body drifted too far from its reference",
    "object_deviation": "object_deviation, the object drifted too far from its reference",
    "unstable": "unstable, the simulation diverged",
}
"""Plain words for ``outcome["termination"]`` (the env's codes, zerohoi_env.envs.constants.TERMINATIONS)."""


def _check_policy_task(method: str, task: str, strict: bool) -> None:
    """A PPO policy only tracks the task it was trained on: say so when its record names another."""
    from baselines import ppo
    from baselines.evaluate import parse_method

    spec = parse_method(method)
    if spec.kind != "ppo" or not spec.arg:
        return  # the shipped policy is looked up by the task's own name
    trained_on = ppo.policy_task(ppo.resolve_checkpoint(spec.arg))
    if trained_on is None or trained_on == task:
        return
    message = f"--method {method}: the policy was trained on task {trained_on}, not {task}"
    if strict:
        raise ValueError(message + " (refused by --strict)")
    print(f"zerohoi eval: warning: {message}; its scores say little about {task}", file=sys.stderr)


def run_eval(args: argparse.Namespace) -> int:
    from types import SimpleNamespace

    from baselines.evaluate import default_motion_path, evaluate, parse_method
    from zerohoi_env.io import OutputExistsError, atomic_write_json, check_output, staged_folder
    from zerohoi_env.task_index import TaskHeader, find_task

    if args.episodes < 1:
        raise ValueError(f"--episodes: expected at least 1, got {args.episodes}")
    task_dir = find_task(args.task)
    task_name = TaskHeader.read(task_dir).name
    _check_policy_task(args.method, task_name, args.strict)
    out = Path(args.out)
    # The --out folder collects the motions of many evaluations: only the files of this task,
    # method and seed would be replaced, and those only with --overwrite, checked before running.
    replace_file = out.exists() and not out.is_dir()
    if replace_file:
        check_output(out, args.overwrite)
    for k in range(args.episodes):
        planned = default_motion_path(out, SimpleNamespace(task=task_name, method=args.method, seed=args.seed + k))
        for path in (planned, planned.with_suffix(".json")):
            if path.exists() and not args.overwrite:
                raise OutputExistsError(f"--out {out}: {path.name} exists (this task, method and seed); pass --overwrite to replace it")
    if args.video:
        check_output(args.video, args.overwrite, flag="--video", folder=False)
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
            ground_truth=args.ground_truth,
            joint_regressor=args.joint_regressor,
            hoidiff_version=args.hoidiff_version,
            align=args.align,
            refine=args.refine,
        )
        results.append(res)
    # The mesh and task travel with the motion, so that `zerohoi score MOTION` needs no --object.
    mesh = str((task_dir / "object.obj").resolve())
    imported = parse_method(args.method).kind in ("chois", "hoidiff", "generic")
    with staged_folder(out) if replace_file else _as_is(out) as folder:
        records = []
        for res in results:
            motion = res.motion.replace(meta={**res.motion.meta, "task_dir": str(task_dir.resolve())})
            if not imported:  # an importer's motion keeps the mesh it came with (or none), as eval scored it
                motion = motion.replace(object_mesh=mesh)
            written = motion.save(default_motion_path(folder, res))
            record = {**res.to_json(), "motion_file": str(out / written.name)}
            atomic_write_json(written.with_suffix(".json"), record)
            records.append(record)
    results = records
    if args.json:
        json.dump(results if len(results) > 1 else results[0], sys.stdout, indent=2, sort_keys=True)
        print()
        return 0
    for r in results:
        print(f"{r['task']}  {r['method']}  seed {r['seed']}  ({r['seconds']:.2f} s)  -> {r['motion_file']}")
        if "success" in r["outcome"]:
            print(f"  {'success':<18} {_outcome_line(r['outcome'])}")
        for key in ("episode_len", "label_agreement"):
            if key in r["outcome"]:
                print(f"  {key:<18} {_fmt(r['outcome'][key])}")
        for text in r.get("warnings", []):
            print(f"  warning: {text}")
        not_comparable = r.get("not_comparable", {})
        for name, s in r["scores"].items():
            value = "not comparable" if name in not_comparable else _fmt(s["value"])
            print(f"  {name:<18} {value:>10} {s['unit']:<9} {s['definition']}")
        if not_comparable:
            print(f"  ({next(iter(not_comparable.values()))})")
        if "refined" in r:
            ref = r["refined"]
            print(f"  refined in physics ({ref['mode']}):  {'imported':>10} {'refined':>10}")
            for name in ref["before"]:
                print(f"  {name:<18} {_fmt(ref['before'][name]):>10} {_fmt(ref['after'][name]):>10} {r['scores'][name]['unit']}")
    return 0


@contextlib.contextmanager
def _as_is(folder: Path) -> Iterator[Path]:
    folder.mkdir(parents=True, exist_ok=True)
    yield folder


def register_export(p: argparse.ArgumentParser) -> None:
    p.add_argument("kind", choices=["chois-waypoints"], help="what to export")
    p.add_argument("task", help="task name or bundle folder")
    p.add_argument("--out", required=True, help="output file (.json)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing --out")


def run_export(args: argparse.Namespace) -> int:
    from baselines.export import write_chois_waypoints
    from zerohoi_env.io import check_output

    check_output(args.out, args.overwrite, folder=False)
    print(f"wrote {write_chois_waypoints(args.task, args.out)}")
    return 0


def register_ship(p: argparse.ArgumentParser) -> None:
    p.add_argument("run_dir", help="a 'zerohoi train' run folder")
    p.add_argument("--task", required=True)
    p.add_argument("--which", default="best", choices=["best", "last"])
    p.add_argument("--seeds", type=int, default=5)
    p.add_argument("--init-noise", type=float, default=0.02)
    # Not dest "command": that is the dispatcher's subcommand name (zerohoi_env.cli), which this would blank.
    p.add_argument("--command", dest="train_command", help="the training command to record (default: the run's own)")


def run_ship(args: argparse.Namespace) -> int:
    from baselines.ship import ship

    target = ship(args.run_dir, args.task, args.which, args.seeds, args.init_noise, args.train_command)
    means = json.loads(target.with_suffix(".json").read_text())["comparison"]["mean"]
    for name, m in means.items():
        print(
            f"{name:<12} MPJPE {m['MPJPE']:.1f} mm (common frames {m['MPJPE_common_frames']:.1f})  "
            f"episode_len {m['episode_len']:.1f}  success {m['success']:.2f}  "
            f"object_err {m['object_pos_error']:.1f} cm"
        )
    print(f"shipped {target}")
    return 0


train = Command("train a PPO tracker on a task (resumable, TensorBoard, policy-only export)", register_train, run_train)
eval_ = Command(
    "run a method on a task (kinematic, pd-playback, track, ppo, imports, module:function) and score it", register_eval, run_eval
)
export = Command("export a task for other methods (chois-waypoints)", register_export, run_export)
ship = Command("ship a trained run as the task's built-in PPO policy, with its comparison to pd-playback", register_ship, run_ship)
