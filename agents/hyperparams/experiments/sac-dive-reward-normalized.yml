# SAC on DivePlane-v0 with the reward normalization of the PPO dive agents (ppo.yml's
# normalize), otherwise sac.yml's DivePlane-v0 settings: the terminal penalty makes returns of
# order -1e5, which the critic must fit unscaled without it (docs/rl.md, the dive-plane seeds).
# python train.py --env DivePlane-v0 --algo sac --hyperparams agents/hyperparams/experiments/sac-dive-reward-normalized.yml ...
DivePlane-v0:
  n_envs: 1
  n_timesteps: 150000.0
  policy: MlpPolicy
  env_wrapper: agents.features.FeatureWrapper
  normalize: dict(norm_obs=False, norm_reward=True)
  learning_rate: 0.0003
  buffer_size: 200000
  batch_size: 256
  learning_starts: 2000
  gamma: 0.995
  tau: 0.01
  train_freq: 1
  gradient_steps: 1
  ent_coef: auto
  policy_kwargs: dict(net_arch=[64, 64])
