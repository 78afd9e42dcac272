# PPO from scratch (`python -m train --algo ppo --base none`): no base controller, the agent's action is
# the env's action (beta 1, held for 10 control steps like a residual). The residual PPO's file
# (../ppo.yml) with SB3's default learning rate and a wider start of the exploration: log std -1
# (std 0.37 of the action range) instead of -2, since there is no base to stay close to. The action
# head is zeroed (agents.residual.zero_residual_output): a fresh agent commands hover thrust and no torques.
QuadAttitudeFaultResidual-v0:
  n_envs: 16
  n_timesteps: !!float 2e6
  policy: 'MlpPolicy'
  normalize: "{'norm_obs': True, 'norm_reward': True, 'gamma': 0.99}"
  n_steps: 256
  batch_size: 512
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: !!float 3e-4
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  policy_kwargs: "dict(log_std_init=-1.0, ortho_init=True, activation_fn=nn.Tanh, net_arch=dict(pi=[64, 64], vf=[64, 64]))"
