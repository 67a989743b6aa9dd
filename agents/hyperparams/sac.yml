# SAC for MRBaseIsolation-v0 (RL Baselines3 Zoo format; see ppo.yml for how keys are read).
# Issue #27 item 4 (docs/training.md "Throughput for millions of decisions"): 64 lanes, 4 gradient
# steps of 256 after every step of all lanes (64 decisions) — the update-to-data ratio (1/16) and
# batch of the former 4 lanes with one step per 16 decisions (kept as sac_small.yml). Side by side
# from scratch (benchmarks/bench_throughput.py, sac-old vs sac-utd16): 2 626 against 1 305
# decisions/s, the same validation curve per decision, so about twice the score per hour.
# Fewer lanes for rl_zoo3: `--hyperparams n_envs:N`.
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
  learning_rate: !!float 3e-4
  buffer_size: 300000
  batch_size: 256
  learning_starts: 10000
  gamma: 0.99
  tau: 0.005
  train_freq: 1
  gradient_steps: 4
  policy_kwargs: "dict(net_arch=[64, 64])"
