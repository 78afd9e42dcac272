# SAC from scratch on the learning task with 8-step critic targets (docs/from-scratch.md): the
# learning task's SAC file (agents/hyperparams/learn/sac.yml) with n_steps 8, on ctbr-fine2, five
# seeds of 1.5M agent steps, validated and checkpointed as python -m train.experiment does.
#   python -m train.sweep agents/sweeps/learn-sac-nstep.yml --engine local --jobs 2 --storage runs
name: learn-sac-nstep
search:
  algo: [sac]
  base: [none]
  seed: [0, 1, 2, 3, 4]
budget: 0.3
train:
  interface: ctbr-fine2
  eval_freq: 100000
  checkpoint_freq: 500000
hyperparams: {sac: {n_steps: 8}}
