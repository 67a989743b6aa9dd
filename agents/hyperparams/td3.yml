# TD3 for MRBaseIsolation-v0 (RL Baselines3 Zoo format; see ppo.yml for how keys are read).
# Issue #27 item 4 (docs/training.md "Throughput for millions of decisions"): as sac.yml, 64 lanes
# and 4 gradient steps of 256 after every step of all lanes (64 decisions), the update-to-data
# ratio (1/16) and batch of the former 4 lanes with one step per 16 decisions (kept as
# td3_small.yml). Side by side from scratch, 600 s each (benchmarks/bench_throughput.py, td3-old vs
# td3-utd16, 2026-12-25): 2 631 against 1 281 decisions/s, and per decision no worse (validation
# 3.03 against 3.09 at 700 k), so about twice the score per hour. Fewer lanes for rl_zoo3:
# `--hyperparams n_envs:N`.
MRBaseIsolation-v0:
  n_envs: 64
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
  learning_starts: 10000
  gamma: 0.99
  tau: 0.005
  train_freq: 1
  gradient_steps: 4
  noise_type: 'normal'
  noise_std: 0.1
  policy_kwargs: "dict(net_arch=[64, 64])"
