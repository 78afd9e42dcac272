# SAC from scratch on the learning task (`python -m train --algo sac --base none --interface ctbr`):
# collective thrust and body rates, bounded reward, 5 s training episodes with exploring starts
# (quad_ftc_gym.interface, quad_ftc_gym.envs.learn). Learning to Fly in Seconds' off-policy recipe
# (../shared/paper/RL_FROM_SCRATCH.md section 2): small networks and far fewer gradient steps than
# env steps (64 sub-envs, 4 gradient steps per vector step: one update per 16 transitions), a
# large replay buffer. Warm-up acts with the zero-initialised policy (hover thrust, zero body rates).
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
  policy_kwargs: "dict(log_std_init=-1.0, net_arch=[64, 64])"
