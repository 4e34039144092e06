# @package _global_
# Seconds on a CPU: the whole two-phase path on a tiny world, for tests.
defaults:
  - override /logger: csv
task_name: smoke
