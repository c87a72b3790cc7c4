# SAC on MagLev-v0 (rl-baselines3-zoo format). `python train.py --algo sac` uses this entry.
# SB3's SAC defaults (lr 3e-4, batch 256, tau 0.005, [256, 256]) with: gamma 0.98 (a 0.1 s
# horizon, 50 control periods), 4 batched envs with 4 gradient steps per step (one update per
# transition), and a low initial entropy coefficient (auto_0.05: the default 1.0 kept the
# first ~15k steps too noisy to hold the unstable plant long enough to learn from), and the
# last 8 observations stacked (frame_stack 8): with the sensor's noise a one-step difference is
# a poor velocity estimate; with the stack SAC held the ball in 8/10 evaluation episodes at
# 15k steps, without it in none at 40k. frame_stack_padding reset: a new episode's stack holds
# copies of its first frame (the ball starts at rest), not SB3's zeros, which showed the policy an
# impossible jump at every release.
MagLev-v0:
  n_timesteps: !!float 1e5
  policy: 'MlpPolicy'
  n_envs: 4
  normalize: false
  learning_rate: !!float 3e-4
  buffer_size: 1000000
  batch_size: 256
  gamma: 0.98
  tau: 0.005
  train_freq: 1
  gradient_steps: 4
  learning_starts: 1000
  ent_coef: 'auto_0.05'
  frame_stack: 8
  frame_stack_padding: reset
  policy_kwargs: "dict(net_arch=[256, 256])"
