# Search spaces of `python train.py --algo <algo> -optimize` (docs/tuning.md), one entry per
# algorithm. Each key is a hyperparameter of the zoo entry; the sampled value replaces the
# entry's (agents/hyperparams/<algo>.yml, or --hyperparams FILE) for that trial. Forms:
#   name: {type: float, low: 1.0e-5, high: 1.0e-3, log: true}       # optional: step, schedule: linear (lin_<value>)
#   name: {type: int, low: 1, high: 20}                              # optional: step, log
#   name: {type: categorical, choices: [0.98, 0.99, 0.995]}          # numbers, text, true/false, null
# The entries follow rl-baselines3-zoo's samplers (rl_zoo3/hyperparams_opt.py) at this task's scale.
# Edit freely, or give another file with --search-space FILE.
ppo:
  learning_rate: {type: float, low: 1.0e-4, high: 2.0e-3, log: true, schedule: linear}
  n_steps: {type: categorical, choices: [16, 32, 64]}
  batch_size: {type: categorical, choices: [256, 512, 1024, 2048]}
  n_epochs: {type: categorical, choices: [5, 10, 20]}
  gamma: {type: categorical, choices: [0.95, 0.98, 0.99]}
  gae_lambda: {type: categorical, choices: [0.9, 0.95, 0.98]}
  clip_range: {type: categorical, choices: [0.1, 0.2, 0.3]}
  ent_coef: {type: float, low: 1.0e-8, high: 1.0e-2, log: true}
  max_grad_norm: {type: categorical, choices: [0.3, 0.5, 1.0]}
  frame_stack: {type: categorical, choices: [2, 4, 8]}
  policy_kwargs:
    type: categorical
    choices:
      - "dict(log_std_init=-0.5, ortho_init=False, activation_fn=nn.Tanh, net_arch=dict(pi=[64, 64], vf=[64, 64]))"
      - "dict(log_std_init=-1.0, ortho_init=False, activation_fn=nn.Tanh, net_arch=dict(pi=[64, 64], vf=[64, 64]))"
      - "dict(log_std_init=-0.5, ortho_init=False, activation_fn=nn.Tanh, net_arch=dict(pi=[128, 128], vf=[128, 128]))"
      - "dict(log_std_init=-1.0, ortho_init=False, activation_fn=nn.ReLU, net_arch=dict(pi=[64, 64], vf=[64, 64]))"
sac:
  learning_rate: {type: float, low: 3.0e-5, high: 1.0e-3, log: true}
  batch_size: {type: categorical, choices: [64, 128, 256, 512]}
  gamma: {type: categorical, choices: [0.95, 0.98, 0.99]}
  tau: {type: categorical, choices: [0.002, 0.005, 0.01, 0.02]}
  gradient_steps: {type: categorical, choices: [1, 2, 4]}
  learning_starts: {type: categorical, choices: [500, 1000, 2000]}
  ent_coef: {type: categorical, choices: ["auto", "auto_0.1", "auto_0.05", "auto_0.01"]}
  frame_stack: {type: categorical, choices: [2, 4, 8]}
  reward_shift: {type: categorical, choices: [0.0, 0.9, 0.97]}
  residual:
    type: categorical
    choices:
      - "dict(base='lqr', scale=0.15, observe='only', penalty=0.02)"
      - "dict(base='lqr', scale=0.3, observe='only', penalty=0.02)"
      - "dict(base='lqr', scale=0.1, observe='only', penalty=0.02)"
      - "dict(base='lqr', scale=0.3, observe='only', penalty=0.0)"
      - "dict(base='lqr', scale=0.3, observe=True, penalty=0.02)"
  policy_kwargs: {type: categorical, choices: ["dict(net_arch=[64, 64])", "dict(net_arch=[256, 256])", "dict(net_arch=[400, 300])"]}
a2c:
  learning_rate: {type: float, low: 1.0e-4, high: 2.0e-3, log: true, schedule: linear}
  n_steps: {type: categorical, choices: [8, 16, 32]}
  gamma: {type: categorical, choices: [0.95, 0.98, 0.99]}
  gae_lambda: {type: categorical, choices: [0.9, 0.95, 0.98, 1.0]}
  ent_coef: {type: float, low: 1.0e-8, high: 1.0e-2, log: true}
  max_grad_norm: {type: categorical, choices: [0.3, 0.5, 1.0, 2.0]}
  normalize_actions: {type: categorical, choices: [true, false]}
  frame_stack: {type: categorical, choices: [2, 4, 8]}
  policy_kwargs:
    type: categorical
    choices:
      - "dict(log_std_init=-2, ortho_init=False, activation_fn=nn.Tanh, net_arch=dict(pi=[64, 64], vf=[64, 64]))"
      - "dict(log_std_init=-1, ortho_init=False, activation_fn=nn.Tanh, net_arch=dict(pi=[64, 64], vf=[64, 64]))"
      - "dict(log_std_init=-2, ortho_init=False, activation_fn=nn.Tanh, net_arch=dict(pi=[256, 256], vf=[256, 256]))"
      - "dict(log_std_init=-2, ortho_init=False, activation_fn=nn.ReLU, net_arch=dict(pi=[64, 64], vf=[64, 64]))"
td3:
  learning_rate: {type: float, low: 3.0e-5, high: 3.0e-3, log: true}
  batch_size: {type: categorical, choices: [64, 128, 256, 512]}
  gamma: {type: categorical, choices: [0.95, 0.98, 0.99]}
  tau: {type: categorical, choices: [0.002, 0.005, 0.01, 0.02]}
  gradient_steps: {type: categorical, choices: [1, 2, 4]}
  learning_starts: {type: categorical, choices: [1000, 2000, 5000]}
  noise_type: {type: categorical, choices: ["normal", "ornstein-uhlenbeck", null]}  # null: no action noise
  noise_std: {type: float, low: 0.01, high: 0.5, log: true}
  frame_stack: {type: categorical, choices: [2, 4, 8]}
  reward_shift: {type: categorical, choices: [0.0, 0.9, 0.97]}
  residual:
    type: categorical
    choices:
      - null
      - "dict(base='lqr', scale=0.15, observe='only', penalty=0.02)"
      - "dict(base='lqr', scale=0.3, observe='only', penalty=0.02)"
  policy_kwargs: {type: categorical, choices: ["dict(net_arch=[64, 64])", "dict(net_arch=[256, 256])", "dict(net_arch=[400, 300])"]}
ddpg:
  learning_rate: {type: float, low: 3.0e-5, high: 3.0e-3, log: true}
  batch_size: {type: categorical, choices: [64, 128, 256, 512]}
  gamma: {type: categorical, choices: [0.95, 0.98, 0.99]}
  tau: {type: categorical, choices: [0.002, 0.005, 0.01, 0.02]}
  gradient_steps: {type: categorical, choices: [1, 2, 4]}
  learning_starts: {type: categorical, choices: [1000, 2000, 5000]}
  noise_type: {type: categorical, choices: ["normal", "ornstein-uhlenbeck", null]}  # null: no action noise
  noise_std: {type: float, low: 0.01, high: 0.5, log: true}
  frame_stack: {type: categorical, choices: [2, 4, 8]}
  reward_shift: {type: categorical, choices: [0.0, 0.9, 0.97]}
  residual:
    type: categorical
    choices:
      - null
      - "dict(base='lqr', scale=0.15, observe='only', penalty=0.02)"
      - "dict(base='lqr', scale=0.3, observe='only', penalty=0.02)"
  policy_kwargs: {type: categorical, choices: ["dict(net_arch=[64, 64])", "dict(net_arch=[256, 256])", "dict(net_arch=[400, 300])"]}
tqc:
  learning_rate: {type: float, low: 3.0e-5, high: 1.0e-3, log: true}
  batch_size: {type: categorical, choices: [64, 128, 256, 512]}
  gamma: {type: categorical, choices: [0.95, 0.98, 0.99]}
  tau: {type: categorical, choices: [0.002, 0.005, 0.01, 0.02]}
  gradient_steps: {type: categorical, choices: [1, 2, 4]}
  learning_starts: {type: categorical, choices: [1000, 2000, 5000]}
  ent_coef: {type: categorical, choices: ["auto", "auto_0.1", "auto_0.05", "auto_0.01"]}
  top_quantiles_to_drop_per_net: {type: categorical, choices: [0, 1, 2, 5]}  # of SB3-contrib's 25 per critic
  frame_stack: {type: categorical, choices: [2, 4, 8]}
  reward_shift: {type: categorical, choices: [0.0, 0.9, 0.97]}
  residual:
    type: categorical
    choices:
      - null
      - "dict(base='lqr', scale=0.15, observe='only', penalty=0.02)"
      - "dict(base='lqr', scale=0.3, observe='only', penalty=0.02)"
  policy_kwargs:
    type: categorical
    choices: ["dict(net_arch=[64, 64], n_critics=2)", "dict(net_arch=[256, 256], n_critics=2)", "dict(net_arch=[400, 300], n_critics=2)"]
