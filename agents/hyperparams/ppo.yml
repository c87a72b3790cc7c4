# PPO on MagLev-v0 (rl-baselines3-zoo format): `python train.py --algo ppo` uses this entry.
# Each line says why it is there; the measurements and the variants tried are in
# docs/experiments.md ("PPO").
MagLev-v0: &maglev  # (an anchor: MagLevTwoCoil-v0 below starts from these)
  n_timesteps: !!float 1e6  # about 500 updates of 2048 transitions
  policy: 'MlpPolicy'  # a flat observation vector
  env_kwargs: "dict(episode_seconds=1.0, reference=dict(profile='steps', step_seconds=0.5))"  # training only: many releases, and reference jumps across the range
  eval_env_kwargs: "dict(reference=dict(profile='steps', step_seconds=1.0))"  # the best model must hold the steps too
  n_envs: 64  # with n_steps 32: 2048 transitions per rollout from the batched env
  normalize: "dict(norm_obs=True, norm_reward=False)"  # observations only: the reward is already in [0, 1]
  normalize_actions: true  # a Gaussian around 0 on the raw [0, 1] box sits on w = 0: the ball always drops
  frame_stack: 8  # the recent past: velocity and the response to the last commands
  frame_stack_padding: reset  # the ball starts at rest: copies of the first frame are its true past
  n_steps: 32  # short rollouts over many members
  batch_size: 1024  # two minibatches per epoch: the update stays a small share of the time
  gamma: 0.98  # a 0.1 s horizon at 500 Hz: the ball's time scale
  gae_lambda: 0.95  # SB3's default
  n_epochs: 10  # SB3's default
  ent_coef: 0.0  # exploration comes from log_std_init alone
  learning_rate: lin_5e-4  # decays to 0, so that late updates do not undo the policy
  clip_range: 0.2  # SB3's default
  max_grad_norm: 0.5  # SB3's default
  vf_coef: 0.5  # SB3's default
  policy_kwargs: "dict(log_std_init=-0.5, ortho_init=False, activation_fn=nn.Tanh, net_arch=dict(pi=[64, 64], vf=[64, 64]))"  # small exploration noise on a 1 mm task
MagLevTwoCoil-v0:
  <<: *maglev  # the one-coil settings, on both windings' duties
