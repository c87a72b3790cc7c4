# SAC on MagLev-v0 for rl-baselines3-zoo itself (`python -m rl_zoo3.train --algo sac --env MagLev-v0
# --gym-packages maglev_gym -conf agents/hyperparams/zoo/sac.yml`). The shipped sac.yml is a
# residual agent on lqr (agents.residual), which the zoo does not build: this is a plain SAC.
# The 8 frames are stacked per env (FrameStackObservation, padded with the first frame as sac.yml's
# frame_stack_padding: reset), not by the zoo's frame_stack: with VecNormalize inside it, an
# off-policy replay buffer gets unstacked observations (stable-baselines3#693).
MagLev-v0:
  n_timesteps: !!float 1e5
  policy: 'MlpPolicy'
  env_kwargs: {episode_seconds: 1.0}
  n_envs: 4
  normalize: "dict(norm_obs=True, norm_reward=False)"
  env_wrapper:
    - gymnasium.wrappers.FrameStackObservation:
        stack_size: 8
    - gymnasium.wrappers.FlattenObservation
  learning_rate: !!float 3e-4
  buffer_size: 1000000
  batch_size: 256
  gamma: 0.98
  tau: 0.005
  train_freq: 1
  gradient_steps: 4
  learning_starts: 1000
  ent_coef: 'auto_0.05'
  policy_kwargs: "dict(net_arch=[256, 256])"
