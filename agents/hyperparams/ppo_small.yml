# PPO for MRBaseIsolation-v0 before issue #27's throughput defaults (16 lanes × 256 steps, 5 epochs
# of 1024): the configuration docs/training.md's and docs/speed.md's throughput tables, benchmarks/bench_rllib.py's SB3 arm
# and sweeps/hyperparams/rllib_ppo.yml mirror. RL Zoo format; see ppo.yml for how the keys are read.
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
