# SAC from scratch (`python -m train --algo sac --base none`): no base controller, the agent's action is
# the env's action (beta 1, held for 10 control steps like a residual). The residual SAC's file
# (../sac.yml) with SB3's default entropy target (-4, minus the action dimension) and a wider start of
# the exploration (log std -1). Warm-up steps act with the zero-initialised policy (hover thrust,
# no torques, plus exploration), not uniform actions, which tip the vehicle over in a fraction of a second.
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
  ent_coef: 'auto'
  policy_kwargs: "dict(log_std_init=-1.0, net_arch=[64, 64])"
