# A random search over SAC's learning rate and entropy target on NPFTC, with ASHA stopping the
# trials whose best validation score lags at 5, 10 and 20 validations (40k, 90k, 190k agent steps;
# the first validation is at step 0). The budget (300k steps) ends the trials that are never stopped.
#   python -m train.sweep agents/sweeps/sac-npftc-asha.yml
name: sac-npftc-asha
search:
  hyperparams.learning_rate: {loguniform: [1.0e-4, 1.0e-3]}
  hyperparams.target_entropy: {uniform: [-12.0, -4.0]}
num_samples: 8
train: {algo: sac, base: npftc, seed: 0, eval_freq: 10000}
scheduler: {type: asha, grace_period: 5, reduction_factor: 2}
metric: best_score
