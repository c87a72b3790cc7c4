# SAC on MagLev-v0 (rl-baselines3-zoo format). `python train.py --algo sac` uses this entry.
MagLev-v0:
  n_timesteps: !!float 1e5
  policy: 'MlpPolicy'
  n_envs: 4
  normalize: "dict(norm_obs=True, norm_reward=False)"
  learning_rate: !!float 7.3e-4
  buffer_size: 300000
  batch_size: 256
  ent_coef: 'auto'
  gamma: 0.98
  tau: 0.02
  train_freq: 1
  gradient_steps: 4
  learning_starts: 2000
  policy_kwargs: "dict(net_arch=[256, 256])"
  env_kwargs: "dict(episode_seconds=1.0)"  # training episodes only (shorter: more starts); evaluation uses the default env
