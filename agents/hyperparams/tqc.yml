# TQC (sb3-contrib, `pip install -e '.[contrib]'`: SAC with distributional quantile critics, which drop the
# top quantiles of each critic against overestimation) hyperparameters per env id, in the rl-baselines3-zoo
# layout (see agents/hyperparams.py); SAC's settings (sac.yml) with TQC's own: 2 critics of 25 quantiles, the
# top 2 of each dropped (the TQC paper's and the zoo's defaults).
# The *Train-v0 sections: the same settings for rl_zoo3 on the registered training ids (see ppo.yml).
BAUVYaw-v0: &bauv
  n_envs: 1
  n_timesteps: !!float 1.5e5
  policy: 'MlpPolicy'
  env_wrapper: agents.features.FeatureWrapper
  normalize: false   # the FeatureWrapper's features are already scaled
  learning_rate: !!float 3e-4
  buffer_size: 200000
  batch_size: 256
  learning_starts: 2000
  gamma: 0.99
  tau: 0.01
  train_freq: 1
  gradient_steps: 1
  ent_coef: 'auto'
  top_quantiles_to_drop_per_net: 2
  policy_kwargs: "dict(net_arch=[64, 64], n_critics=2, n_quantiles=25)"

BAUVYawTrain-v0:
  <<: *bauv

BAUVYawOutputTrain-v0:
  <<: *bauv

DivePlane-v0: &dive
  n_envs: 1
  n_timesteps: !!float 1.5e5
  policy: 'MlpPolicy'
  env_wrapper: agents.features.FeatureWrapper
  normalize: false   # the FeatureWrapper's features are already scaled
  learning_rate: !!float 3e-4
  buffer_size: 200000
  batch_size: 256
  learning_starts: 2000
  gamma: 0.995
  tau: 0.01
  train_freq: 1
  gradient_steps: 1
  ent_coef: 'auto'
  top_quantiles_to_drop_per_net: 2
  policy_kwargs: "dict(net_arch=[64, 64], n_critics=2, n_quantiles=25)"

DivePlaneTrain-v0:
  <<: *dive
