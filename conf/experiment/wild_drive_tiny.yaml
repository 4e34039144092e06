# @package _global_
# The CPU default (README demo): tiny camera CNN, VoxelNet (small), MoRo-Former (tiny), qwen2_tiny, GRU.
# Trains phase 1 then phase 2 on the synthetic mini world:
#   python -m wild_drive.train +experiment=wild_drive_tiny
defaults:
  - override /camera_encoder: tiny
  - override /lidar_encoder: voxelnet_small
  - override /bridge: moroformer_tiny
  - override /llm: qwen2_tiny
  - override /planner: gru
  - override /phase: two_phase

task_name: wild_drive_tiny
model_dim: 128
data:
  batch_size: 16
trainer:
  max_epochs: 8
phase:
  settings:
    1:
      # everything trains from scratch at this size: a higher learning rate than LoRA fine-tuning
      optimizer: {lr: 1.0e-3, weight_decay: 0.01, warmup_steps: 30}
