# @package _global_
# MoRo-Former variant (not in the paper): phase-1 training steps sample, per sample, the stacked layout or one
# available expert for every routed query (so the LLM also reads routed tokens before phase 2 freezes it).
#   python -m wild_drive.train +experiment=wild_drive_tiny_sampled_phase1
defaults:
  - wild_drive_tiny

task_name: wild_drive_tiny_sampled_phase1
phase:
  phase1_train_routing: sampled
