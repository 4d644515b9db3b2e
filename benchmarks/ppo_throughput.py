"""PPO training throughput: env steps per second with 2 SubprocVecEnv workers on a built-in task,
against stable-baselines3 PPO on Gymnasium's Humanoid-v5 with the same settings, in the same run.

Both runs use the ``cpu`` preset of :mod:`baselines.ppo` (MLP [256, 256], 2 x 1,024 steps per
rollout, minibatch 256, 5 epochs, one torch thread), so the ratio isolates the cost of our env
(MuJoCo model, observation, reward, contact readout) against Gymnasium's reference humanoid.
Each figure is the median over ``--repeats`` measurements of ``model.learn`` on a warm model
(one rollout + update first, untimed). On a shared machine the absolute numbers move with the
load; the ratio, measured back to back, is the figure to compare.

    python benchmarks/ppo_throughput.py [--task BoxHold] [--steps 8192] [--repeats 3]
"""

from __future__ import annotations

import argparse
import statistics
import time


def _measure(make_venv, steps: int, repeats: int) -> float:
    from baselines import ppo

    venv = make_venv()
    try:
        model = ppo.new_model(venv, ppo.PRESETS["cpu"], seed=0, tensorboard_log=None)
        rollout = model.n_steps * venv.num_envs
        model.learn(total_timesteps=rollout)
        rates = []
        for _ in range(repeats):
            start = time.perf_counter()
            model.learn(total_timesteps=steps, reset_num_timesteps=False)
            rates.append(steps / (time.perf_counter() - start))
    finally:
        venv.close()
    return statistics.median(rates)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="BoxHold")
    parser.add_argument("--steps", type=int, default=8192, help="env steps per timed measurement")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--n-envs", type=int, default=2)
    args = parser.parse_args()

    import torch
    from stable_baselines3.common.vec_env import SubprocVecEnv, VecMonitor

    from baselines import ppo

    torch.set_num_threads(1)
    config = ppo.PRESETS["cpu"]

    def ours():
        venv = ppo.make_vec_env(args.task, config, args.n_envs, seed=0)
        return ppo.normalizing_wrapper(venv, ppo.ObsNormalizer(venv.observation_space.shape[0]))

    def humanoid():
        import gymnasium

        def make():
            import torch as t

            t.set_num_threads(1)
            return gymnasium.make("Humanoid-v5")

        return VecMonitor(SubprocVecEnv([make] * args.n_envs, start_method="forkserver"))

    zerohoi_rate = _measure(ours, args.steps, args.repeats)
    print(f"ZeroHOI/{args.task}-v{config.env_version}  PPO cpu preset, {args.n_envs} workers: {zerohoi_rate:8.1f} env steps/s")
    humanoid_rate = _measure(humanoid, args.steps, args.repeats)
    print(f"Humanoid-v5            PPO cpu preset, {args.n_envs} workers: {humanoid_rate:8.1f} env steps/s")
    ratio = zerohoi_rate / humanoid_rate
    print(f"ratio (ours / Humanoid-v5): {ratio:.3f}")
    print(
        f"RESULT task={args.task} n_envs={args.n_envs} zerohoi_steps_per_s={zerohoi_rate:.1f} "
        f"humanoid_v5_steps_per_s={humanoid_rate:.1f} ratio={ratio:.3f}"
    )


if __name__ == "__main__":
    main()
