# PPO for MRBaseIsolation-v0, in RL Baselines3 Zoo's format (usable with `rl_zoo3 train -conf`).
# `mr-isolation train` reads the same keys (n_envs, n_timesteps, policy, normalize,
# policy_kwargs and the algorithm's own arguments); env_wrapper / env_kwargs are for
# rl_zoo3 runs on single gym.make envs, where `mr-isolation train` uses the batched env.
# Issue #27 item 4 (docs/training.md "Throughput for millions of decisions"): 64 lanes × 64-step rollouts
# (4 096 decisions per update, as before), 3 epochs of one 4 096-sample batch: 1.8× the
# decisions/s of the former 16 lanes × 256 steps, 5 epochs of 1 024 (kept as ppo_small.yml)
# side by side, and a lower validation score per hour; per decision it is a little behind
# (3 gradient steps per update instead of 20). Fewer lanes for rl_zoo3: `--hyperparams n_envs:N`.
MRBaseIsolation-v0:
  n_envs: 64
  n_timesteps: !!float 1e6
  policy: 'MlpPolicy'
  normalize: true
  env_wrapper:
    - gymnasium.wrappers.RescaleAction:
        min_action: -1.0
        max_action: 1.0
  env_kwargs:
    config:
      suite: out-of-sample-train
  learning_rate: !!float 3e-4
  n_steps: 64
  batch_size: 4096
  n_epochs: 3
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-1.0)"
