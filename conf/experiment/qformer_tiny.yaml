# @package _global_
# Ablation (Table III, "w/ DINOv3 & V.Net & Q-F" at CPU size): Q-Former bridge with as many queries
# as MoRo-Former's tiny config; one phase (no router). Also the captioning table's BEV-LLM-like row and the planning
# table's BEV-LLM-GRU (wild_drive.tables.spec).
defaults:
  - wild_drive_tiny
  - override /bridge: qformer_tiny
  - override /phase: phase1

task_name: qformer_tiny
