# SAC on MagLev-v0 (rl-baselines3-zoo format): `python train.py --algo sac` uses this entry.
# A residual agent on the lqr baseline. Each line says why it is there; the measurements and
# the variants tried are in docs/experiments.md ("SAC").
MagLev-v0: &maglev  # (an anchor: MagLevTwoCoil-v0 below starts from these)
  n_timesteps: 20000  # a correction on a controller that already holds the ball: a short budget
  policy: 'MlpPolicy'  # a flat observation vector
  env_kwargs: "dict(episode_seconds=1.0)"  # training only: 1 s releases, what `randomized` plays, 3x as many per step
  n_envs: 4  # a few plants at a time in the replay buffer
  normalize: "dict(norm_obs=True, norm_reward=False)"  # observations only: the reward is already in [0, 1]
  learning_rate: !!float 3e-4  # SAC's default
  buffer_size: 1000000  # every transition of the run is kept
  batch_size: 256  # SAC's default
  gamma: 0.98  # a 0.1 s horizon at 500 Hz: the ball's time scale
  tau: 0.005  # SAC's default
  train_freq: 1  # an update after every step of the 4 envs
  gradient_steps: 4  # one update per transition over the 4 envs
  learning_starts: 1000  # a first buffer of lqr plus random corrections
  ent_coef: 'auto_0.05'  # a small starting entropy weight: lqr already holds the ball
  frame_stack: 8  # the recent past: velocity and the response to the last commands
  frame_stack_padding: reset  # the ball starts at rest: copies of the first frame are its true past
  policy_kwargs: "dict(net_arch=[256, 256])"  # SB3's usual size for SAC's actor and critics
  residual: "dict(base='lqr', scale=0.15, observe='only', penalty=0.02)"  # corrects lqr's duty by up to 0.15 (a small authority: why, docs/experiments.md), sees lqr's state, pays 0.02 |a| a step
  reward_shift: 0.97  # the held ball earns ~0.97 a step: shifted, the critic resolves the small differences
# The coupled-coil plant (bias and control winding, two duties): the same residual agent with a
# smaller authority per winding (why: docs/experiments.md, "two-coil SAC")
MagLevTwoCoil-v0:
  <<: *maglev
  residual: "dict(base='lqr', scale=0.1, observe='only', penalty=0.02)"  # each winding's lqr duty by up to 0.1; 0.02 |a| summed over both
