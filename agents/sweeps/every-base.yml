# Residual SAC and PPO on the fixed controllers added after the first experiment (the leaderboard's
# npftc-implicit, indi and pid), with the first experiment's protocol (agents/sweeps/first-round.yml).
#   python -m train.sweep agents/sweeps/every-base.yml
name: every-base
search:
  algo: [ppo, sac]
  base: [npftc-implicit, indi, pid]
  seed: [0, 1, 2]
train:
  eval_freq: {ppo: 50000, sac: 10000}
