# SAC for the per-direction blend form of the learning study (see td3_blend.yml for the
# form and the step counts). RL Zoo format (ppo.yml). Entropy coefficient learned.
MRBaseIsolation-v0:
  n_envs: 32
  n_timesteps: !!float 2e4
  policy: 'MlpPolicy'
  normalize: true
  learning_rate: !!float 1e-3
  buffer_size: 200000
  batch_size: 256
  learning_starts: 1000
  gamma: 0.98
  tau: 0.005
  train_freq: 1
  gradient_steps: 16
  ent_coef: 'auto'
  policy_kwargs: "dict(net_arch=[64, 64])"
