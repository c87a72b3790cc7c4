# TQC (sb3-contrib) on MagLev-v0 (rl-baselines3-zoo format): a starting point, smoke-tested only, not tuned.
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
  gradient_steps: 2
  learning_starts: 5000
  top_quantiles_to_drop_per_net: 2
  policy_kwargs: "dict(net_arch=[256, 256], n_critics=2)"
