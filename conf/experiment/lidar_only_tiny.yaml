# @package _global_
# Ablation (Table III, "w/ V.Net & Q-F" at CPU size): LiDAR only, Q-Former bridge, one phase. Also the captioning
# table's LiDAR-LLM-like row (wild_drive.tables.spec).
defaults:
  - wild_drive_tiny
  - override /camera_encoder: null
  - override /bridge: qformer_tiny
  - override /phase: phase1

task_name: lidar_only_tiny
