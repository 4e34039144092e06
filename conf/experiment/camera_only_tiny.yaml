# @package _global_
# Ablation (Table III, "w/ DINOv3 & Q-F" at CPU size): camera only, Q-Former bridge, one phase.
defaults:
  - wild_drive_tiny
  - override /lidar_encoder: null
  - override /bridge: qformer_tiny
  - override /phase: phase1

task_name: camera_only_tiny
obstacle_head: null  # it reads the LiDAR BEV cells
