# @package _global_
trainer:
  limit_train_batches: 4
  limit_val_batches: 2
  limit_test_batches: 2
  max_epochs: 2
