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
# env_kwargs (the training env only) and eval_env_kwargs (the best-model choice): the reference
# jumps to a new random gap every 1 s (profile steps); trained on one reference per episode,
# the three seeds lost the ball on the leaderboard's 3.5-7 mm steps (steps 8-50 %, tracking
# 0-56 %). With the steps profile alone (seed 0): 100 % on all eight scenarios, but the duty
# flipped between ~0 and ~1 at every step (chatter 0.13, lqr 0.08) and the ball sagged 3 mm
# on weak plants (randomised RMS 0.158 mm). Hence, in training only, a chatter weight of 0.2
# (reward weights 0.45 / 0.35 / 0.2 instead of 0.5 / 0.4 / 0.1): randomised RMS 0.135 mm.
# normalize (observations only; train.py stacks, then normalises, for the off-policy
# algorithms): the integral component (index 6) moves by ~0.07 per second at a 0.1 mm error, too
# little for the network to use unscaled; seed 0: no failure in 400 randomised episodes (4
# episode sets, benchmarks/eval_sets.py) against 4 without it.
# Seeds 0-2 with this file: randomised 100 / 100 / 98 %, RMS 0.134 / 0.138 / 0.131 mm (lqr 100 %,
# 0.113 mm); leaderboard score 97.70 / 99.78 / 99.52 (lqr 99.73).
# Not kept (seed 0, randomised success / RMS): gamma 0.99 100 % / 0.174 mm; chatter weight 0.3 100 % / 0.163.
# Later (same measure): PPO's 1 s training episodes with a jump every 0.5 s 100 % / 0.146;
# frame_stack 16 84 % / 0.130; frame_stack 12 100 % / 0.188; lin_3e-4 with target_entropy -2
# 98 % / 0.219; a [64, 64] actor (critics [256, 256]) 100 % / 0.143; gSDE (use_sde) 99 % / 0.204.
# Later still: 3-step returns (n_steps: 3, SB3's NStepReplayBuffer) 98 % / 0.316; a training-reward
# fine_scale of 0.25 mm 100 % / 0.146; target_entropy -2 100 % / 0.198; lin_5e-4 99 % / 0.165.
# And: integral_time 0.05 (a 4x faster error integral) 93 % / 0.224; reward weights 0.25 / 0.55 /
# 0.2 (more on the fine term) 100 % / 0.158; 2 s episodes (100 plants in 100k steps, not 67) 100 % /
# 0.180; target_entropy 0 (duty noise ~0.18, not ~0.07) 100 % / 0.156, +0.5 never held the ball
# well (stopped at 47k); gamma 0.97 99 % / 0.168, 0.96 100 % / 0.134 (seed 1: 0.175, this file
# 0.138); tau 0.02 99 % / 0.149; learning_rate 1e-3 100 % / 0.142, 6e-4 100 % / 0.174;
# gradient_steps 8 (two updates per transition) stopped at 40k, behind this file; two experiment
# patches of the env: a low-passed duty (0.1 s) in place of the previous reading 97 % / 0.141, a
# squared chatter penalty (chatter_weight dw^2) 100 % / 0.171. Where the rest is: slow integral
# action (README, benchmarks/offset_decay.py).
# Second session of 2026-12-14 (seed 0 / seed 1; this file 0.134 / 0.138): the error integral
# divided by a fixed std (reverted hook normalize_fixed, commit 383570c) 0.03: 0.120 / 0.183,
# 0.05: 0.156, 0.02: 99 % / 0.145; duty-change actions (reverted incremental_actions, b425aca)
# max step 0.25: 99 % / 0.224, 0.1: 0.243; exactly calibrated sensors in training
# (randomization sensor_gain and sensor_offset 0) 0.152 / 0.158; the integrated error clipped to
# +-0.5 V (an env patch) 0.151 / 0.149; a reward penalty 0.1 min(|integral| / 0.1, 1) (an env
# patch) 0.140 / 0.150. From 50-70k steps on this file's checkpoints sit at 0.134-0.162 mm (a
# plateau, README).
# 2026-12-15 (seed 0; this file 0.134): integral separation, the env's integral_band (README),
# 0.6 mm 99 % / 0.121 with `steps` 100 % (this file 83 %), seeds 1 / 2 99 % / 0.171 and 99 % /
# 0.127 (mean 0.140, this file's 0.134: not kept); 0.3 mm lost balls that sagged beyond the band
# (92 / 93 % at 70k, seeds 0 / 1, stopped); 1 mm 0.154. The reward on the noiseless measured gap
# 99 % / 0.169; batch_size 512 0.173, with gradient_steps 2 82 % / 0.181; n_critics 1 0.148;
# LayerNorm critics 99 % / 0.158; the actor weights of the 70-100k checkpoints averaged 0.140
# (the checkpoints 0.134-0.159).
# 2026-12-15, second session (seeds 0 / 1; this file 0.134 / 0.138): control_period 0.004 with
# substeps 2, 0.147 / 0.141; a leaky 0.6 mm band (a quarter rate beyond it) 0.159 / 95 % 0.169;
# activation_fn nn.Tanh 98 % 0.159 / 0.148; a linear observation-to-mean path in the actor 0.134 /
# 98 % 0.160; an alpha-beta velocity estimate in place of the previous reading 97 % 0.135 / 0.144;
# the same with a 0.6 mm band 99 % 0.147 / 0.132; a training jump every 1.5 s 0.184 / 0.145.
# 2026-12-17 (experiment patches; seed 0 unless noted; the shipped file's checkpoints: 0.190 at 50k,
# 0.138 at 70k): only the fast components in the older stacked frames 99 % 0.188 at 70k; a reward
# shift of 0.9 for the critic (exact reparameterisation) 93 % 0.258 at 50k; pink exploration noise
# 100 % 0.196 (seed 1: 91 % 0.312 at 50k); seed 1, integral_band 0.6 mm with the integral at a fixed
# std of 0.03 96 % 0.150 at 70k (97 % 0.138 at 60k).
# 2026-12-18: an asymmetric actor-critic (critics also see the true gap error and velocity, the
# holding duty and the sensor's calibration error; commit 96536ff, reverted), seeds 0 / 1 / 2 at 70k:
# 99 % 0.167 / 97 % 0.146 / 99 % 0.152 (at 50k 0.145 / 0.146 / 0.167: faster early, same plateau);
# with integral_band 0.6 mm, seed 1: 0.126-0.145 from 40k to 70k, 97-100 % (98 % 0.136 at 70k).
# Also 2026-12-18: SAC as a residual agent on lqr (the `residual` key, agents/residual.py, README
# "Residual agents"), this file's settings with residual "dict(base='lqr', scale=0.3,
# observe='only')" and 30k steps, seeds 0 / 1 / 2: best models 100 % 0.114 / 0.114 / 0.116 (the
# periodic evaluation chose the 1000-step models, lqr plus an untrained correction), final models
# 100 % 0.117 / 97 % 0.113 / 100 % 0.121; seed 0 at 10k steps 98 % / 0.107. With the readings
# (observe false) seed 0 100 % / 0.125 at 40k; scale 0.1 0.116 at 30k; readings and lqr's state
# 98 % / 0.142 at 20k. Not kept.
MagLev-v0:
  n_timesteps: !!float 1e5
  policy: 'MlpPolicy'
  env_kwargs: "dict(reference=dict(profile='steps', step_seconds=1.0), reward=dict(error_weight=0.45, fine_weight=0.35, chatter_weight=0.2))"
  eval_env_kwargs: "dict(reference=dict(profile='steps', step_seconds=1.0))"
  n_envs: 4
  normalize: "dict(norm_obs=True, norm_reward=False)"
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
