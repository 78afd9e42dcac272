# PPO variant tried in docs/results.md: initial log std -1 instead of -2 (std 0.37 instead of 0.14); otherwise agents/hyperparams/ppo.yml, 1M steps.
#   python -m train --algo ppo --base nsmpdc --seed 0 --hyperparams agents/hyperparams/variants/ppo-explore.yml \
#       --eval-freq 50000 --out runs/ppo-variants --name ppo-explore
QuadAttitudeFaultResidual-v0:
  n_envs: 16
  n_timesteps: !!float 1e6
  policy: 'MlpPolicy'
  normalize: "{'norm_obs': True, 'norm_reward': True, 'gamma': 0.99}"
  n_steps: 256
  batch_size: 512
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: !!float 1e-4
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  # log_std_init -2: exploration std 0.14 of the residual range (0.007 of the env's action range
  # with beta 0.05); the action head is zeroed by agents.residual.zero_residual_output.
  policy_kwargs: "dict(log_std_init=-1.0, ortho_init=True, activation_fn=nn.Tanh, net_arch=dict(pi=[64, 64], vf=[64, 64]))"
