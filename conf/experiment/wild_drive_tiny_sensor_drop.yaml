# @package _global_
# Variant (not in the paper, whose phase 1 drops no sensor): phase 1 drops the camera or the LiDAR with p = 1/3 each,
# as phase 2 does.
#   python -m wild_drive.train +experiment=wild_drive_tiny_sensor_drop
defaults:
  - wild_drive_tiny

task_name: wild_drive_tiny_sensor_drop
phase:
  phase1_modality_drop: true
