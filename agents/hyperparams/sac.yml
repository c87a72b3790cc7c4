# SAC on MagLev-v0 (rl-baselines3-zoo format). `python train.py --algo sac` uses this entry.
# SAC as a residual agent on the lqr baseline (agents/residual.py, README "Residual agents"): the
# duty is clip(w_lqr + 0.3 a, 0, 1) with a in [-1, 1] the agent's action, so training starts
# from a controller that holds every randomised plant and the agent learns what LQR leaves.
# residual observe 'only': the agent sees lqr's state (its Kalman observer's gap, velocity,
# current and bias estimates, its error integral, command, prefilter lag and reference), not the
# noisy readings; on the readings it passed the sensor noise to the duty (steady RMS 0.10 mm
# against lqr's 0.077). penalty 0.02: a training-reward cost of 0.02 |a| a step, so the
# correction stays at zero where it does not pay.
# reward_shift 0.97 (agents.sb3.VecRewardShift; training only): 0.97 less per step, 0.97 / (1 -
# gamma) less at a termination, an exact reparameterisation (every action value moves by -48.5).
# The held ball earns ~0.975 a step, so unshifted action values sit near 49 and a 0.01 mm better
# gap error is ~0.1 % of them; shifted, around a controller that holds every plant, the values
# are those differences.
# env_kwargs (the training env only): 1 s episodes, one reference each, released at rest +-1 mm
# from it: what `randomized` plays, three times as many releases per step as 3 s episodes (PPO's
# file found the same). No eval_env_kwargs: the periodic evaluation (the best-model choice) plays
# the default env, 20 fixed 3 s episodes.
# frame_stack 8 (padding reset), normalize (observations), gamma 0.98, 4 envs with 4 gradient
# steps per step, ent_coef auto_0.05: as the from-scratch file before it (git 0363f56), whose
# reasons its comments give.
# Seeds 0-2 with this file: randomised 100 / 100 / 100 %, RMS 0.104 / 0.109 / 0.102 mm (best
# models; final models 0.108 / 0.108 / 0.105; lqr 100 %, 0.113 mm). Without the residual (SAC
# from scratch, the file before, 100k steps): 100 / 100 / 98 %, 0.134 / 0.138 / 0.131 mm (lqr
# 100 %, 0.113 mm); the ~60 variants of it tried are in README "SAC tried and not kept".
# Residual variants not kept (README): the steps profile in training (a jump every 1 s) with the
# readings, lqr's state or both, scale 0.1 or 0.3, with or without the penalty: final models
# 0.113-0.142 mm, best models the untrained corrections; observe 'setpoint' (the prefilter lag
# and the reference alone, a learned feedforward) lost balls (90-95 % in periodic evaluations).
MagLev-v0:
  n_timesteps: 20000
  policy: 'MlpPolicy'
  env_kwargs: "dict(episode_seconds=1.0)"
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
  residual: "dict(base='lqr', scale=0.3, observe='only', penalty=0.02)"
  reward_shift: 0.97
