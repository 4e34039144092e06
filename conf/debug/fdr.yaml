# @package _global_
# One batch of train / val / test, to check the whole path runs.
trainer:
  fast_dev_run: true
logger: {}
