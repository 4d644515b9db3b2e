"""Ship a trained run as ``baselines/policies/<Task>.pt`` with its record, compared to pd-playback.

    zerohoi ship RUN_DIR --task NAME [--which best|last] [--seeds 5] [--init-noise 0.02]

The record (``<Task>.json``, beside the weights, also what :func:`baselines.ppo.load_policy`
reads) holds the training command, timesteps, wall time, the training curve (one row per
rollout), and the comparison: ``ppo`` and ``pd-playback`` over the same seeded initial-state
noise, per seed and as means (MPJPE, object position error, episode length, success, label
agreement, FS, CP, IV, and MPJPE over the frames both rollouts of a seed survived), plus whether
the policy beats pd-playback on MPJPE and episode length.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np

from baselines.evaluate import evaluate
from baselines.ppo import POLICY_DIR
from metrics import mpjpe_mm
from zerohoi_env.io import atomic_write_json
from zerohoi_env.tasks import load_task

COMPARED_SCORES = ("MPJPE", "object_pos_error", "FS", "CP", "IV")
COMPARED_OUTCOMES = ("episode_len", "success", "label_agreement")
MAX_POLICY_BYTES = 5 * 1024 * 1024


def compare(task: str, policy_path: Path, seeds: int, init_noise: float) -> dict:
    """Per-seed and mean figures of the policy and of pd-playback on the same starts."""
    rows: dict[str, list[dict]] = {"ppo": [], "pd-playback": []}
    ref = load_task(task).reference
    for seed in range(seeds):
        results = {}
        for name, method in (("ppo", f"ppo:{policy_path}"), ("pd-playback", "pd-playback")):
            res = results[name] = evaluate(task, method, seed=seed, init_noise=init_noise)
            row = {"seed": seed, **{k: res.scores[k]["value"] for k in COMPARED_SCORES}}
            row.update({k: res.outcome[k] for k in COMPARED_OUTCOMES})
            rows[name].append(row)
        # Mean MPJPE alone favours the method that falls first (it is averaged over the easy
        # early frames); over the frames both survived the comparison is like for like.
        frames = min(r.motion.num_frames for r in results.values())
        for name, res in results.items():
            rows[name][-1]["MPJPE_common_frames"] = float(mpjpe_mm(res.motion.joints[:frames], ref.joints[:frames]).mean())
            rows[name][-1]["common_frames"] = frames

    def mean(name: str, key: str):
        values = [r[key] for r in rows[name] if r[key] is not None]
        return float(np.mean(values)) if values else None

    means = {name: {k: mean(name, k) for k in COMPARED_SCORES + COMPARED_OUTCOMES + ("MPJPE_common_frames",)} for name in rows}
    return {
        "init_noise": init_noise,
        "seeds": seeds,
        "per_seed": rows,
        "mean": means,
        "beats_pd_playback": {
            "MPJPE": means["ppo"]["MPJPE"] < means["pd-playback"]["MPJPE"],
            "MPJPE_common_frames": means["ppo"]["MPJPE_common_frames"] < means["pd-playback"]["MPJPE_common_frames"],
            "episode_len": means["ppo"]["episode_len"] > means["pd-playback"]["episode_len"],
        },
    }


def ship(
    run_dir: str | Path,
    task: str,
    which: str = "best",
    seeds: int = 5,
    init_noise: float = 0.02,
    command: str | None = None,
    dest: Path = POLICY_DIR,
) -> Path:
    run_dir = Path(run_dir)
    source = run_dir / f"{which}.pt"
    if not source.is_file():
        raise FileNotFoundError(f"run_dir: {source} does not exist (train first)")
    if source.stat().st_size > MAX_POLICY_BYTES:
        raise ValueError(f"{source}: {source.stat().st_size} bytes, over the 5 MB limit of a shipped policy")
    dest.mkdir(parents=True, exist_ok=True)
    target = dest / f"{Path(task).name}.pt"
    tmp = target.with_name(f".{target.name}.tmp")
    shutil.copyfile(source, tmp)
    tmp.chmod(0o644)
    tmp.replace(target)
    meta = json.loads(source.with_suffix(".json").read_text())
    curve = json.loads((run_dir / "curve.json").read_text())
    config = json.loads((run_dir / "config.json").read_text())
    meta["training"] = {
        "command": command or "; ".join(curve.get("commands", [])) or None,
        "config": config,
        "timesteps": meta["num_timesteps"],
        "wall_s": curve["wall_s"],
        "checkpoint": which,
        "curve": curve["rows"],
    }
    atomic_write_json(target.with_suffix(".json"), meta)
    meta["comparison"] = compare(task, target, seeds, init_noise)
    atomic_write_json(target.with_suffix(".json"), meta)
    target.with_suffix(".json").chmod(0o644)
    return target
