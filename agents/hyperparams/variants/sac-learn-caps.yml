# A variant of agents/hyperparams/learn/sac.yml, not the shipped protocol: CAPS smoothness
# penalties on the actor (agents.residual.ResidualSAC; Mysore et al. 2021). SAC's deterministic
# policy on ctbr-fine2 chatters: its thrust flips between +0.8 and -0.9 at every decision (seed 0,
# validation schedules), 4-10x PID's input energy, at an entropy coefficient of 4e-4 (a lower
# target entropy did not change it at 0.5M steps). The weights are of the size of the critic's
# action gradient on replayed states of that run (|dQ/da| median 0.010, mean 0.018).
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
  caps_temporal: 0.01
  caps_spatial: 0.01
  caps_sigma: 0.1
  policy_kwargs: "dict(log_std_init=-1.0, net_arch=[64, 64])"
