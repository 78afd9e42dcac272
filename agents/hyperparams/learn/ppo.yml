# PPO from scratch on the learning task (`python -m train --algo ppo --base none --interface ctbr`):
# collective thrust and body rates, bounded reward, 5 s training episodes with exploring starts
# (quad_ftc_gym.interface, quad_ftc_gym.envs.learn). The massively parallel recipe (Rudin et al.
# 2021; ../shared/paper/RL_FROM_SCRATCH.md section 3): 1024 sub-envs in one compiled batch, short
# rollouts (32 agent steps: a batch of 32,768), few epochs over large minibatches. The action head
# is zeroed: a fresh agent commands hover thrust and zero body rates.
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
  policy_kwargs: "dict(log_std_init=-0.7, ortho_init=True, activation_fn=nn.Tanh, net_arch=dict(pi=[64, 64], vf=[128, 128]))"
