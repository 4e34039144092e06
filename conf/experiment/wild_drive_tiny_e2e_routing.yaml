# @package _global_
# MoRo-Former variant (not in the paper; FusionXDrive's reading): one phase, the router trained end to end with the
# LLM's loss (hard Gumbel-softmax samples, Switch load-balancing loss L_route_balance), no phase 2, evaluated
# hard-routed.
#   python -m wild_drive.train +experiment=wild_drive_tiny_e2e_routing
defaults:
  - wild_drive_tiny
  - override /phase: phase1

task_name: wild_drive_tiny_e2e_routing
phase:
  phase1_train_routing: gumbel
