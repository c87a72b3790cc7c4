# PPO on MagLev-v0 (rl-baselines3-zoo format). `python train.py --algo ppo` uses this entry.
# 16 batched envs x 128 steps per rollout (488 updates in 1M steps), 10 epochs of 256-sample
# minibatches, normalised observations and rewards, gamma 0.98. normalize_actions: the policy
# acts in [-1, 1] mapped onto the duty [0, 1] (a Gaussian around 0 on the raw [0, 1] box sits on
# w = 0: the ball always drops, 0 % success); frame_stack 8 for the velocity; log_std -0.5
# (std 0.3 in [-1, 1], 0.15 in duty). 1M-step probes on seed 0 (randomised scenario, success /
# RMS): log_std -2: 76 % / 0.31 mm, -1: 85 % / 0.23, -0.5: 94 % / 0.28, 0: 53 % / 0.18;
# 64 envs x 64 steps: 72 %; frame_stack 16: 90 %. Then, with 20 fixed evaluation episodes
# (seed 0): frame_stack_padding reset (copies of the first frame, not zeros, before an episode's
# first step: the ball starts at rest) took the best RMS from 0.54 to 0.20 mm; the env's
# sensor_error component to 0.11; a linear learning-rate decay (lin_3e-4) removed the late
# collapses (the constant rate dropped to 80-95 % success after 600k steps), harness randomised
# scenario 98 % / 0.119 mm. gamma 0.99: 97 % / 0.137 mm; training on 1.5 mm start offsets: 97 % /
# 0.117 mm. env_kwargs (the training env only): the reference jumps to a new random gap every
# 1 s (profile steps), so that the agent also learns to move the ball across the range; with one
# reference per episode and 1 mm start offsets every trained agent dropped the ball on the
# leaderboard's 3.5-7 mm steps (seed 0: steps 0 -> 100 %, tracking 0 -> 69 % for the final model).
# eval_env_kwargs: the periodic evaluation (the best-model choice) plays the same profile; on the
# default fixed-reference episodes it chose early models that had not learned the steps. Seeds
# 0-2 with this file: randomised scenario 100 / 99 / 100 %, RMS 0.138 / 0.172 / 0.133 mm (lqr
# 100 %, 0.113 mm); leaderboard score 99.61 / 95.06 / 93.27 (lqr 99.73).
# Not kept (seed 0, 1M steps, harness `randomized` success / RMS; benchmarks/eval_sets.py gives
# the mean over 4 episode sets): n_epochs 20 (3 seeds): 99 / 98 / 99 %, 0.119 / 0.125 / 0.151 mm;
# over 4 sets a mean RMS of 0.123 / 0.130 / 0.145 (this file 0.138 / 0.177 / 0.131, lqr 0.123) but
# 16 lost episodes in 1200 (this file 5); the same with error_scale 4 mm (2 seeds) 0.146 / 0.134;
# error_scale 4 mm 100 % / 0.126 (steps 33 %); chatter weight 0.2 97 % / 0.155; gamma 0.99
# 100 % / 0.168; +-25 % plant randomisation in training 99 % / 0.162; 1.5 mm start offsets
# 99 % / 0.146; step_seconds 1.5 93 % / 0.167; gSDE (sde_sample_freq 4 / 16) 83 % / 99 %, steps 0 %;
# collection-heavy batches (the speed target): 64 x 32 steps, 5 epochs of 512 97 % / 0.223;
# 32 x 64, 10 of 512 100 % / 0.178; 128 x 16, 5 / 10 epochs of 512 97 % / 0.152, 99 % / 0.149;
# 128 x 32, 5 epochs of 1024, lr 1e-3 / 5e-4 92 % / 0.181, 97 % / 0.176.
MagLev-v0:
  n_timesteps: !!float 1e6
  policy: 'MlpPolicy'
  env_kwargs: "dict(reference=dict(profile='steps', step_seconds=1.0))"
  eval_env_kwargs: "dict(reference=dict(profile='steps', step_seconds=1.0))"
  n_envs: 16
  normalize: true
  normalize_actions: true
  frame_stack: 8
  frame_stack_padding: reset
  n_steps: 128
  batch_size: 256
  gamma: 0.98
  gae_lambda: 0.95
  n_epochs: 10
  ent_coef: 0.0
  learning_rate: lin_3e-4
  clip_range: 0.2
  max_grad_norm: 0.5
  vf_coef: 0.5
  policy_kwargs: "dict(log_std_init=-0.5, ortho_init=False, activation_fn=nn.Tanh, net_arch=dict(pi=[64, 64], vf=[64, 64]))"
