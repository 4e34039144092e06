# @package _global_
# wild_drive_tiny whose phase-2 router learns route_target=loss (per routed task, the expert whose tokens give the frozen
# LLM the lowest loss on that task's answer) instead of the availability labels (not in the paper). Phase 2 only, from a
# wild_drive_tiny phase-1 checkpoint:
#   python -m wild_drive.train +experiment=wild_drive_tiny_route_loss init_from=RUN/train/phase1/checkpoints/last.ckpt
defaults:
  - wild_drive_tiny
  - override /phase: phase2

task_name: wild_drive_tiny_route_loss
phase:
  route_target: loss
