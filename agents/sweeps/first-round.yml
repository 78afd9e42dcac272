# The first residual experiment (docs/results.md): PPO and SAC on NSMPDC and NPFTC, 3 seeds each,
# the budgets and validation periods of agents/hyperparams/{ppo,sac}.yml and python -m train.experiment.
#   python -m train.sweep agents/sweeps/first-round.yml            # Ray Tune, this machine's cores
#   python -m train.sweep agents/sweeps/first-round.yml --engine local   # the same runs without Ray
name: first-round
search:
  algo: [ppo, sac]
  base: [nsmpdc, npftc]
  seed: [0, 1, 2]
train:
  eval_freq: {ppo: 50000, sac: 10000}
