# PPO for MRBaseIsolation-v0, in RL Baselines3 Zoo's format (usable with `rl_zoo3 train -conf`).
# `mr-isolation train` reads the same keys (n_envs, n_timesteps, policy, normalize,
# policy_kwargs and the algorithm's own arguments); env_wrapper / env_kwargs are for
# rl_zoo3 runs on single gym.make envs, where `mr-isolation train` uses the batched env.
MRBaseIsolation-v0:
  n_envs: 16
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
  n_steps: 256
  batch_size: 1024
  n_epochs: 5
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-1.0)"
