# SAC on DivePlane-v0 with a third of sac.yml's learning rate (1e-4) and half its target-network
# rate (tau 0.005, SB3's and the zoo's default), otherwise sac.yml's DivePlane-v0 settings: the
# sac.yml seeds' held-out return peaks after 10 000-20 000 steps and then falls (docs/rl.md, the
# dive-plane seeds); slower critic and actor updates are the usual remedy.
# python train.py --env DivePlane-v0 --algo sac --hyperparams agents/hyperparams/experiments/sac-dive-slow.yml ...
DivePlane-v0:
  n_envs: 1
  n_timesteps: 150000.0
  policy: MlpPolicy
  env_wrapper: agents.features.FeatureWrapper
  normalize: false
  learning_rate: 0.0001
  buffer_size: 200000
  batch_size: 256
  learning_starts: 2000
  gamma: 0.995
  tau: 0.005
  train_freq: 1
  gradient_steps: 1
  ent_coef: auto
  policy_kwargs: dict(net_arch=[64, 64])
