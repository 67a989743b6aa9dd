# PPO for the per-direction blend form of the learning study (see td3_blend.yml for the
# form and the step counts), kept for comparison with the off-policy algorithms.
# RL Zoo format (ppo.yml). 32 lanes × 32 agent steps per rollout (1024 transitions).
MRBaseIsolation-v0:
  n_envs: 32
  n_timesteps: !!float 2e4
  policy: 'MlpPolicy'
  normalize: true
  learning_rate: !!float 3e-4
  n_steps: 32
  batch_size: 256
  n_epochs: 10
  gamma: 0.98
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-0.5)"
