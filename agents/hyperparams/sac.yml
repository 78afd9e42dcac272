# Residual SAC defaults, in the format of RL Baselines3 Zoo (hyperparams/sac.yml there):
#   python -m rl_zoo3.train --algo sac --env QuadAttitudeFaultResidual-v0 --gym-packages quad_ftc_gym \
#       -conf agents/hyperparams/sac.yml
# `python -m train` reads the same file (agents/hyperparams.py). Warm-up steps act with the
# (zero-initialised) policy instead of uniform noise: agents.residual.ResidualSAC.
QuadAttitudeFaultResidual-v0:
  n_envs: 8
  n_timesteps: !!float 3e5
  policy: 'MlpPolicy'
  normalize: "{'norm_obs': True, 'norm_reward': True, 'gamma': 0.99}"
  learning_rate: !!float 3e-4
  buffer_size: 300000
  learning_starts: 2000
  batch_size: 256
  tau: 0.005
  gamma: 0.99
  train_freq: 1
  gradient_steps: 1
  ent_coef: 'auto_0.01'
  target_entropy: -8.0
  # log_std_init -2 sets the state-independent start of the log-std head (see ResidualSAC).
  policy_kwargs: "dict(log_std_init=-2.0, net_arch=[64, 64])"
