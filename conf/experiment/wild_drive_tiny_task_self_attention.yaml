# @package _global_
# MoRo-Former variant (not in the paper): each query's self-attention sees its own task's queries only.
#   python -m wild_drive.train +experiment=wild_drive_tiny_task_self_attention
defaults:
  - wild_drive_tiny

task_name: wild_drive_tiny_task_self_attention
bridge:
  self_attention: task
