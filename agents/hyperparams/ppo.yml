# PPO on MagLev-v0 (rl-baselines3-zoo format). `python train.py --algo ppo` uses this entry.
# 16 batched envs x 128 steps per rollout (488 updates in 1M steps), 10 epochs of 256-sample
# minibatches, normalised observations and rewards, gamma 0.98, and a small initial action
# noise (log_std -3.5: std 0.03 in duty; larger noise knocks the unstable ball off too soon).
MagLev-v0:
  n_timesteps: !!float 1e6
  policy: 'MlpPolicy'
  n_envs: 16
  normalize: true
  n_steps: 128
  batch_size: 256
  gamma: 0.98
  gae_lambda: 0.95
  n_epochs: 10
  ent_coef: 0.0
  learning_rate: !!float 3e-4
  clip_range: 0.2
  max_grad_norm: 0.5
  vf_coef: 0.5
  policy_kwargs: "dict(log_std_init=-3.5, ortho_init=False, activation_fn=nn.Tanh, net_arch=dict(pi=[64, 64], vf=[64, 64]))"
