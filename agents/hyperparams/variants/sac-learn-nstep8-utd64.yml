# A variant of agents/hyperparams/learn/sac.yml, not the shipped protocol: 8-step critic targets
# and one gradient step per vector step of 64 envs (one update per 64 transitions, a quarter of
# the file's). With 8-step targets, half the updates per transition (sac-learn-nstep8-utd32.yml)
# learned as fast per agent step as the file's four: the samples, not the updates, limit it, and
# SAC's time goes to its updates, so this buys about four times the agent steps per minute.
QuadAttitudeFaultLearn-v0:
  n_envs: 64
  n_timesteps: !!float 5e6
  policy: 'MlpPolicy'
  normalize: "{'norm_obs': True, 'norm_reward': True, 'gamma': 0.99}"
  learning_rate: !!float 5e-4
  buffer_size: 2000000
  learning_starts: 20000
  batch_size: 512
  tau: 0.005
  gamma: 0.99
  train_freq: 1
  gradient_steps: 1
  n_steps: 8
  ent_coef: 'auto'
  policy_kwargs: "dict(log_std_init=-1.0, net_arch=[64, 64])"
