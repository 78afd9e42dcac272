# From-scratch PPO variant of docs/results.md ("RL from scratch"): a 10 s horizon instead of 1 s.
# With gamma 0.99 at the agent's 100 Hz the discount horizon is 1 s, and the from-scratch agents of
# ../scratch/ppo.yml drift (altitude, yaw) for 6-8 s before the crash that the termination penalty
# prices: the penalty is discounted to nothing where the drift starts. gamma 0.999 (and GAE lambda
# 0.98, longer rollouts) sees it. Otherwise ../scratch/ppo.yml.
#   python -m train --algo ppo --base none --seed 0 --hyperparams agents/hyperparams/variants/ppo-scratch-gamma999.yml \
#       --eval-freq 50000 --out runs/scratch --name ppo-none-gamma999-seed0
QuadAttitudeFaultResidual-v0:
  n_envs: 16
  n_timesteps: !!float 2e6
  policy: 'MlpPolicy'
  normalize: "{'norm_obs': True, 'norm_reward': True, 'gamma': 0.999}"
  n_steps: 1024
  batch_size: 1024
  n_epochs: 10
  gamma: 0.999
  gae_lambda: 0.98
  learning_rate: !!float 3e-4
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  policy_kwargs: "dict(log_std_init=-1.0, ortho_init=True, activation_fn=nn.Tanh, net_arch=dict(pi=[64, 64], vf=[64, 64]))"
