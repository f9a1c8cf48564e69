# PPO hyperparameters per env id, in the rl-baselines3-zoo layout (see agents/hyperparams.py).
# Training env: randomized commands and plant factors (domain randomization, train.py defaults).
BAUVYaw-v0:
  n_envs: 8
  n_timesteps: !!float 2e6
  policy: 'MlpPolicy'
  normalize: false   # the features are already scaled (agents/features.py)
  n_steps: 512
  batch_size: 512
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: !!float 3e-4
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  policy_kwargs: "dict(log_std_init=-1.5, net_arch=dict(pi=[64, 64], vf=[64, 64]))"

DivePlane-v0:
  n_envs: 8
  n_timesteps: !!float 2e6
  policy: 'MlpPolicy'
  # features already scaled; rewards normalized: a terminated episode costs ~1e5 (remaining
  # steps at the bound's cost), which a value net learns slowly unscaled (attempt 1, docs/rl.md)
  normalize: "dict(norm_obs=False, norm_reward=True)"
  n_steps: 512
  batch_size: 512
  n_epochs: 10
  gamma: 0.995       # 0.05-s steps: a horizon of about 10 s, the settling time scale
  gae_lambda: 0.95
  learning_rate: !!float 3e-4
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  policy_kwargs: "dict(log_std_init=-1.5, net_arch=dict(pi=[64, 64], vf=[64, 64]))"
