# SAC for MRBaseIsolation-v0 before issue #27's throughput defaults (4 lanes, one gradient step of
# 256 per 16 decisions): the `sac-old` arm of benchmarks/bench_throughput.py and the SAC runs of
# docs/learning_study_scale_sac.md. RL Zoo format; see ppo.yml for how the keys are read.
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
  learning_rate: !!float 3e-4
  buffer_size: 300000
  batch_size: 256
  learning_starts: 2000
  gamma: 0.99
  tau: 0.005
  train_freq: 4
  gradient_steps: 1
  policy_kwargs: "dict(net_arch=[64, 64])"
