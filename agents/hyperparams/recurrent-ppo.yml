# RecurrentPPO (sb3-contrib, `pip install -e '.[contrib]'`) hyperparameters per env id, in the rl-baselines3-zoo
# layout (see agents/hyperparams.py). For output feedback with an LSTM instead of the 4-frame stack:
#   python train.py --env BAUVYaw-v0 --algo recurrent-ppo --env-kwargs observation=output
# train.py gives the network one feature frame (n_stack = 1, the 6 output-mode features): the LSTM is the memory.
#
# How the values were chosen (not tuned on any evaluation): the PPO settings of ppo.yml's BAUVYaw-v0 section, so the
# two agents differ in their memory only (same rollout length, batch, epochs, discount, learning rate, clipping,
# initial exploration noise, tanh activations and orthogonal initialization), plus the recurrent policy of
# rl-zoo3's tuned ppo_lstm entries (PendulumNoVel-v1, CartPoleNoVel-v1): one LSTM layer of 64 units, a separate
# critic LSTM (enable_critic_lstm, sb3-contrib's default) and one hidden layer of 64 after it per head (LSTM + one
# layer: the depth of ppo.yml's two layers). rl-zoo3's ortho_init=False and ReLU are not taken over: they would be a
# second difference to the PPO agent. batch_size counts steps, as in PPO (RecurrentPPO cuts it into sequences).
# No *Train-v0 sections for the zoo route: rl_zoo3 names this algorithm ppo_lstm, and its FeatureWrapper(env) would
# stack 4 frames.
BAUVYaw-v0:
  n_envs: 8
  n_timesteps: !!float 2e6
  policy: 'MlpLstmPolicy'
  normalize: false   # the FeatureWrapper's features are already scaled
  n_steps: 512
  batch_size: 512
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: !!float 3e-4
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  policy_kwargs: "dict(log_std_init=-1.5, lstm_hidden_size=64, n_lstm_layers=1, enable_critic_lstm=True,
                       net_arch=dict(pi=[64], vf=[64]))"
