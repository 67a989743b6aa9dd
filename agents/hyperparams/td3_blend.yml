# TD3 for the per-direction blend form of the learning study (benchmarks/learning_study.py;
# docs/learning_study.md): 2 actions held 0.5 s (action_repeat 100), so one agent step is
# 100 env steps and an episode of a 60 s record is 120 agent steps. RL Zoo format (ppo.yml).
# Off-policy settings for a slow, low-dimensional decision: every transition is kept
# (buffer 2e5 ≥ the run's agent steps), 16 gradient steps per vector step of 32 lanes
# (0.5 per transition), exploration noise 0.3 in [-1, 1] (±0.15 in blend weight).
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
  noise_type: 'normal'
  noise_std: 0.3
  policy_kwargs: "dict(net_arch=[64, 64])"
