# TD3 for MRBaseIsolation-v0 (RL Baselines3 Zoo format; see ppo.yml for how keys are read).
# The td3.yml before 2026-12-25 (issue #27 item 4): 4 lanes, one gradient step per 16 decisions.
# 1 281 decisions/s from scratch against td3.yml's 2 631 (benchmarks/bench_throughput.py td3-old).
MRBaseIsolation-v0:
  n_envs: 4
  n_timesteps: !!float 3e5
  policy: 'MlpPolicy'
  normalize: true
  env_wrapper:
    - gymnasium.wrappers.RescaleAction:
        min_action: -1.0
        max_action: 1.0
  env_kwargs:
    config:
      suite: out-of-sample-train
  learning_rate: !!float 1e-3
  buffer_size: 300000
  batch_size: 256
  learning_starts: 2000
  gamma: 0.99
  tau: 0.005
  train_freq: 4
  gradient_steps: 1
  noise_type: 'normal'
  noise_std: 0.1
  policy_kwargs: "dict(net_arch=[64, 64])"
