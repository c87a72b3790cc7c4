# A2C on MagLev-v0 (rl-baselines3-zoo format): a starting point, smoke-tested only, not tuned.
MagLev-v0:
  n_timesteps: !!float 1e6
  policy: 'MlpPolicy'
  n_envs: 16
  normalize: true
  n_steps: 16
  gamma: 0.98
  gae_lambda: 0.95
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  learning_rate: lin_7e-4
  use_rms_prop: true
  policy_kwargs: "dict(log_std_init=-2, ortho_init=False, net_arch=dict(pi=[64, 64], vf=[64, 64]))"
