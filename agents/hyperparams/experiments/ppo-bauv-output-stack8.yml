# PPO on BAUVYaw-v0 output feedback with 8 feature frames instead of 4 (2 s of history instead of
# 1 s at T = 0.125 s), otherwise ppo.yml's BAUVYaw-v0 settings: the output-feedback agents see only
# psi and the command, so the frame stack is their memory of the plant (docs/rl.md).
# python train.py --env BAUVYaw-v0 --algo ppo --env-kwargs observation=output \
#     --hyperparams agents/hyperparams/experiments/ppo-bauv-output-stack8.yml ...
BAUVYaw-v0:
  n_envs: 8
  n_timesteps: 2000000.0
  policy: MlpPolicy
  env_wrapper: agents.features.FeatureWrapper
  normalize: false
  frame_stack: 8
  n_steps: 512
  batch_size: 512
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: 0.0003
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  policy_kwargs: "dict(log_std_init=-1.5, net_arch=dict(pi=[64, 64], vf=[64, 64]))"
