# A variant of agents/hyperparams/learn/sac.yml, not the shipped protocol: 8-step returns in the
# critic's target (SB3's n_steps). The task pays at 100 decisions per second against gamma 0.99's
# 100-decision horizon; one-step targets carry a reward back one decision per update, so the
# precision terms (a centimetre costs about 2 % of a step's reward) reach the critic slowly. The
# critic's action gradient on replayed states of seed 0 is small (|dQ/da| median 0.010), and
# neither a lower target entropy nor CAPS (which removed the chatter) improved tracking by 0.5-0.7M
# steps.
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
  n_steps: 8
  ent_coef: 'auto'
  policy_kwargs: "dict(log_std_init=-1.0, net_arch=[64, 64])"
