# PPO on MagLev-v0 (rl-baselines3-zoo format). `python train.py --algo ppo` uses this entry.
# 64 batched envs x 32 steps per rollout (2048 transitions, 488 updates in 1M steps), 10 epochs
# of two 1024-sample minibatches, gamma 0.98, a linear learning-rate decay from 5e-4 (lin_5e-4:
# with a constant rate PPO collapsed late, to 80-95 % success after 600k steps).
# normalize: the observations only; the rewards stay raw (norm_reward=False). The reward is
# already in [0, 1] per step. VecNormalize's reward scaling divides it by the running std of the
# discounted return, a std that shrinks as the policy gets good. Seeds 0-2 with raw rewards:
# randomised 100 / 100 / 100 %, RMS 0.102 / 0.106 / 0.114 mm (lqr 100 %, 0.113 mm); with scaled
# rewards (the last file) 100 / 100 / 100 %, 0.116 / 0.119 / 0.115 mm.
# normalize_actions: the policy acts in [-1, 1] mapped onto the duty
# [0, 1] (a Gaussian around 0 on the raw [0, 1] box sits on w = 0: the ball always drops);
# frame_stack 8 for the velocity, frame_stack_padding reset (copies of the first frame before an
# episode's first step, as the ball starts at rest; SB3's zeros showed an impossible jump at
# every release); log_std -0.5.
# The batch shape is the speed target's: the update is the same work for any VecEnv, so the
# batched env only pays off where collection is a fair share of the time. The last file's
# 16 envs x 128 steps with 10 epochs of 256-sample minibatches spent 2/3 of the time in 80
# minibatches per rollout (native / DummyVecEnv 1.05x); this one has 20 (1.32-1.36x, README).
# env_kwargs (the training env only): episodes of 1 s, the reference jumping to a new random gap
# every 0.5 s (profile steps). Each episode starts at rest +-1 mm from its reference, as the
# harness's `randomized` episodes do, and the ball must also be moved across the range (the
# `steps` and `tracking` scenarios). With 3 s episodes and a jump every 1 s (the last file)
# the three seeds gave 100 / 99 / 100 %, RMS 0.138 / 0.172 / 0.133 mm on `randomized` (lqr
# 100 %, 0.113 mm), their error in a few episodes per hundred, where a ball released below
# the reference on a strong plant overshot by 2-6 mm; with 1 s episodes, three times as many
# releases: 100 / 100 / 100 %, 0.116 / 0.119 / 0.115 mm (the worst episode, 0.77 mm for the
# last file's seed 2, at 0.31-0.37 mm).
# eval_env_kwargs: the periodic evaluation (the best-model choice) plays 3 s episodes with a
# jump every 1 s; on fixed-reference episodes it chose early models that had not learned the
# steps.
# Where the rest of the error is: at a release (t = 0) the policy gives too much duty, most on
# strong plants (light ball, high E / R), and the ball overshoots upwards by 1-3 mm. The
# observation's error integral (index 6) is 0 at a release but settles near +0.01-0.03 while the
# policy holds the ball, and the policy uses it as part of its feed-forward (README).
# Not kept, 1M steps, seeds 0 / 1 / 2, harness `randomized` success / RMS (mm; this file
# 100 / 100 / 100 %, 0.102 / 0.106 / 0.114):
# - with raw rewards (this file): +-20 % plant randomisation 0.114 / 0.121 / 0.126; 0.6 s
#   episodes 0.106 / 98 % 0.096 / 0.112 (seed 1 lost two balls after 2.4 s, longer than any
#   training episode; `steps` 83 % on two seeds); reward error_scale 3 mm 0.176 / 0.109 / 99 %
#   0.105; gamma 0.97 0.116 / 0.107 / 0.122; frame_stack 12 0.121 / 0.116 / 96 % 0.124,
#   frame_stack 4 99 % 0.118 / 95 % 0.106 / 99 % 0.107; the integral's start value randomised +-0.05 in
#   training (an experiment patch of the env) 0.112 / 0.116 / 0.125; max_grad_norm 1.0 99 % 0.118 /
#   0.114 / 99 % 0.110, 0.25 98 % 0.128 / 99 % 0.109 / 0.117; vf_coef 1.0 0.112 / 0.114 / 99 %
#   0.115, 0.25 0.123 / 0.112 / 0.120; clip_range 0.1 0.127 / 0.111 / 99 % 0.114; lin_7e-4 0.116 /
#   0.111 / 98 % 0.108; lin_3.5e-4 0.124 / 99 % 0.112 / 98 % 0.110; a low-passed duty (0.1 s,
#   an experiment patch of the env, in place of the previous reading; it starts at the holding
#   duty) 98 % 0.111 / 98 % 0.113 / 98 % 0.107, `steps` 67-100 %, `tracking` 69-81 %. This file
#   is the best point found, in a neighbourhood at 0.110-0.120 mm.
# - with scaled rewards (norm_reward true), 1 s episodes: log_std_init -1 0.119 / 99 % 0.119 /
#   0.128 (`steps` 50-67 %), with +-20 % 0.137 / 98 % 0.149 / 0.157; gae_lambda 0.9 0.119 / 0.129;
#   batch_size 2048 0.120 / 0.138.
# Earlier, scaled rewards, seed 0 unless noted (that file 100 % / 0.116):
# - 1 s episodes: +-20 % plant randomisation in training 100 / 100 / 100 %,
#   0.110 / 0.114 / 0.130 (3 seeds); with frame_stack 12 100 / 100 / 99 %, 0.105 / 0.112 / 0.167
#   (3 seeds); frame_stack 12 alone 0.123; frame_stack 16 (with +-20 %) 0.097 mm, but 25 % on
#   `steps`, whose balls start 3.5-7 mm from the reference (training starts within 1 mm), and
#   95 % / 0.178 with +-15 %;
#   with 2 mm start offsets 0.112 and 67 % on `steps`; 4 mm offsets 0.155; +-25 % 0.175;
#   gamma 0.97 98 % / 0.112, 0.99 0.119; reward fine_scale 0.3 mm 0.133; error / fine
#   weights 0.6 / 0.3 0.122; a step every 0.25 s 0.122; 0.6 s episodes 98 % / 0.117;
#   1.5 s episodes 0.124; 64 x 64 steps, 10 epochs of 2048, lin_7e-4 0.115 (with +-20 %:
#   0.122 / 0.123, 2 seeds; and 15 epochs 0.127); error_scale 3 mm (with +-20 %) 0.122 but 33 %
#   on `steps`; 128 envs x 16 steps 0.114.
# - 3 s episodes, this batch shape: 100 / 100 / 99 %, 0.140 / 0.129 / 0.162 (3 seeds); lin_1e-3
#   0.178, lin_3e-4 0.158, 15 epochs 0.152, [128, 128] 0.139, gae_lambda 0.99 0.152,
#   clip_range 0.1 0.142, log_std_init -1 0.136; 64 x 64, 10 epochs of 2048, lin_1e-3 0.169.
# - 3 s episodes, 16 x 128 (the last file): n_epochs 20 (3 seeds) 99 / 98 / 99 %, 0.119 /
#   0.125 / 0.151; error_scale 4 mm 0.126 (33 % on `steps`); chatter weight 0.2 0.155; gamma
#   0.99 0.168; +-25 % 0.162; 1.5 mm start offsets 0.146; step_seconds 1.5 93 % / 0.167; gSDE
#   0 % on `steps`; 64-128 envs x 16-32 steps with 5-10 epochs of 512-1024 0.149-0.223.
# - earlier probes (20 evaluation episodes): log_std -2 / -1 / 0 76 / 85 / 53 % success;
#   frame_stack 16 90 %; the env's sensor_error observation took the best RMS from 0.20 to
#   0.11 mm, frame_stack_padding reset from 0.54 to 0.20.
MagLev-v0:
  n_timesteps: !!float 1e6
  policy: 'MlpPolicy'
  env_kwargs: "dict(episode_seconds=1.0, reference=dict(profile='steps', step_seconds=0.5))"
  eval_env_kwargs: "dict(reference=dict(profile='steps', step_seconds=1.0))"
  n_envs: 64
  normalize: "dict(norm_obs=True, norm_reward=False)"
  normalize_actions: true
  frame_stack: 8
  frame_stack_padding: reset
  n_steps: 32
  batch_size: 1024
  gamma: 0.98
  gae_lambda: 0.95
  n_epochs: 10
  ent_coef: 0.0
  learning_rate: lin_5e-4
  clip_range: 0.2
  max_grad_norm: 0.5
  vf_coef: 0.5
  policy_kwargs: "dict(log_std_init=-0.5, ortho_init=False, activation_fn=nn.Tanh, net_arch=dict(pi=[64, 64], vf=[64, 64]))"
