# A variant of agents/hyperparams/learn/sac.yml, not the shipped protocol: target entropy -12
# instead of SB3's default -4 (minus the action's dimension). At -4 SAC keeps a std of about 0.09
# per action (a Gaussian's entropy is 1.42 + ln std), 0.18 rad/s of body-rate noise every 10 ms:
# the precision the task scores is below the noise the critic is trained under, and SAC's
# deterministic policy chatters (validation input energy 4-10x PID's). At -12 the std is about
# 0.012. Does a quieter policy learn the precision?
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
  gradient_steps: 4
  ent_coef: 'auto'
  target_entropy: -12
  policy_kwargs: "dict(log_std_init=-1.0, net_arch=[64, 64])"
