# PPO on MagLev-v0 for rl-baselines3-zoo itself (`python -m rl_zoo3.train --algo ppo --env MagLev-v0
# --gym-packages maglev_gym -conf agents/hyperparams/zoo/ppo.yml`): agents/hyperparams/ppo.yml in
# the keys the zoo knows. Its normalize_actions is gymnasium's RescaleAction here; its reset
# padding of the frame stack has no zoo key (the zoo pads with zeros).
MagLev-v0:
  n_timesteps: !!float 1e6
  policy: 'MlpPolicy'
  env_kwargs: {episode_seconds: 1.0, reference: {profile: steps, step_seconds: 0.5}}
  n_envs: 64
  normalize: "dict(norm_obs=True, norm_reward=False)"
  env_wrapper:
    - gymnasium.wrappers.RescaleAction:
        min_action: -1.0
        max_action: 1.0
  frame_stack: 8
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
