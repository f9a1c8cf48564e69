# PPO on BAUVYaw-v0 with the rewards normalized (VecNormalize(norm_obs=False, norm_reward=True)),
# otherwise ppo.yml's BAUVYaw-v0 settings: for a reward whose scale is changed by the env's
# error_scale (a 1-deg error scale makes a bound's cost 8100 per step; docs/rl.md).
# python train.py --env BAUVYaw-v0 --algo ppo --env-kwargs error_scale=0.017453292519943295 \
#     --hyperparams agents/hyperparams/experiments/ppo-bauv-reward-normalized.yml ...
BAUVYaw-v0:
  n_envs: 8
  n_timesteps: 2000000.0
  policy: MlpPolicy
  env_wrapper: agents.features.FeatureWrapper
  normalize: "dict(norm_obs=False, norm_reward=True)"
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
