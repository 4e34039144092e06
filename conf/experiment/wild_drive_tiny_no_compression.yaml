# @package _global_
# MoRo-Former variant (not in the paper): no eq.-5 compression, every decoded query a token of its branch
# (5 x 3 x 6 = 90 LLM tokens stacked, 30 routed, against the default's 30 slots).
#   python -m wild_drive.train +experiment=wild_drive_tiny_no_compression
defaults:
  - wild_drive_tiny

task_name: wild_drive_tiny_no_compression
bridge:
  compression: none
  compressed_tokens: 6
