# PPO as used for the shipped agent:ppo (residual over hierarchical): gamma 0.995, log_std_init -1.5.
# RL Zoo format; see ppo.yml for how the keys are read.
MRBaseIsolation-v0:
  n_envs: 16
  n_timesteps: !!float 5e5
  policy: 'MlpPolicy'
  normalize: true
  learning_rate: !!float 3e-4
  n_steps: 256
  batch_size: 1024
  n_epochs: 5
  gamma: 0.995
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-1.5)"
