# A variant of agents/hyperparams/learn/ppo.yml, not the shipped protocol: exploration starts at
# std 0.2 (log std -1.6) instead of 0.5 (-0.7). With -0.7 the log std of seed 0 was still -1.9 at
# 12M steps and -2.75 at 24M, while its validation score kept falling: is it the noise the agent
# trains under, not the steps, that keeps its altitude and yaw loops slow?
QuadAttitudeFaultLearn-v0:
  n_envs: 1024
  n_timesteps: !!float 1.2e7
  policy: 'MlpPolicy'
  normalize: "{'norm_obs': True, 'norm_reward': True, 'gamma': 0.99}"
  n_steps: 32
  batch_size: 8192
  n_epochs: 4
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: !!float 3e-4
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 1.0
  max_grad_norm: 0.5
  policy_kwargs: "dict(log_std_init=-1.6, ortho_init=True, activation_fn=nn.Tanh, net_arch=dict(pi=[64, 64], vf=[128, 128]))"
