# @package _global_
# Overfit a single batch: the loss must go to ~0 if the model can learn at all.
trainer:
  overfit_batches: 1
  max_epochs: 50
