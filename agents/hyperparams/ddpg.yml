# DDPG on MagLev-v0 (rl-baselines3-zoo format): a starting point, smoke-tested only, not tuned.
MagLev-v0:
  n_timesteps: !!float 1e5
  policy: 'MlpPolicy'
  n_envs: 4
  normalize: "dict(norm_obs=True, norm_reward=False)"
  learning_rate: !!float 1e-3
  buffer_size: 300000
  batch_size: 256
  gamma: 0.98
  tau: 0.005
  train_freq: 1
  gradient_steps: 2
  learning_starts: 5000
  noise_type: 'normal'
  noise_std: 0.05
  policy_kwargs: "dict(net_arch=[256, 256])"
