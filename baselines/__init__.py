"""Baselines: every method becomes an ``HOIMotion`` on a task, and ``metrics.score`` judges them all.

- :mod:`baselines.evaluate`: ``evaluate(task, method, seed, **options) -> EvalResult``, the one
  entry point the leaderboards use.
- :mod:`baselines.kinematic`: the task's reference itself (the paper's "w/o physics tracking" row).
- :mod:`baselines.rollout`: physics rollouts of a policy in the tracking env (``pd-playback``,
  ``zero-action``, ``random``, PPO, external policies) and their outcome.
- :mod:`baselines.ppo`: stable-baselines3 PPO presets, training, policy-only weights.
- :mod:`zerohoi_env.formats`: CHOIS, HOI-Diff and generic joint files to ``HOIMotion``.
- :mod:`baselines.retarget`: joints-only motions to skeleton rotations.
"""
