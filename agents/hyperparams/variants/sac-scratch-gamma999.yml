# From-scratch SAC variant of docs/results.md ("RL from scratch"): a 10 s horizon instead of 1 s
# (see ppo-scratch-gamma999.yml for why). Otherwise ../scratch/sac.yml.
#   python -m train --algo sac --base none --seed 0 --hyperparams agents/hyperparams/variants/sac-scratch-gamma999.yml \
#       --eval-freq 10000 --out runs/scratch --name sac-none-gamma999-seed0
QuadAttitudeFaultResidual-v0:
  n_envs: 8
  n_timesteps: !!float 3e5
  policy: 'MlpPolicy'
  normalize: "{'norm_obs': True, 'norm_reward': True, 'gamma': 0.999}"
  learning_rate: !!float 3e-4
  buffer_size: 300000
  learning_starts: 2000
  batch_size: 256
  tau: 0.005
  gamma: 0.999
  train_freq: 1
  gradient_steps: 1
  ent_coef: 'auto'
  policy_kwargs: "dict(log_std_init=-1.0, net_arch=[64, 64])"
