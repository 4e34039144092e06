# @package _global_
# The Q-Former row trained with the camera or the LiDAR dropped (p = 1/3 each; BEV-LLM drops none): fixed fusion
# that has seen single-sensor frames.
#   python -m wild_drive.train +experiment=qformer_tiny_sensor_drop
defaults:
  - qformer_tiny

task_name: qformer_tiny_sensor_drop
phase:
  phase1_modality_drop: true
