# PPO on BAUVYaw-v0 with a 2.7x smaller initial exploration noise (log_std_init -2.5: a std of
# 0.08 of the bias limit instead of 0.22), otherwise ppo.yml's BAUVYaw-v0 settings: the agents'
# own exploration noise is larger than the tracking errors the best baselines reach (docs/rl.md).
# python train.py --env BAUVYaw-v0 --algo ppo --hyperparams agents/hyperparams/experiments/ppo-bauv-low-std.yml ...
BAUVYaw-v0:
  n_envs: 8
  n_timesteps: 2000000.0
  policy: MlpPolicy
  env_wrapper: agents.features.FeatureWrapper
  normalize: false
  n_steps: 512
  batch_size: 512
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: 0.0003
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  policy_kwargs: "dict(log_std_init=-2.5, net_arch=dict(pi=[64, 64], vf=[64, 64]))"
