# @package _global_
# Seconds on a CPU: both phases for a few steps on the tiny world, through the real entry point.
#   python -m wild_drive.train +experiment=smoke paths.data_dir=DIR_WITH_orc2p
defaults:
  - override /camera_encoder: tiny
  - override /lidar_encoder: voxelnet_small
  - override /bridge: moroformer_tiny
  - override /llm: qwen2_tiny
  - override /planner: gru
  - override /slot_head: attention_pool
  - override /phase: two_phase
  - override /logger: csv
  - override /callbacks: default

task_name: smoke
model_dim: 64
scene_slot_head: {name: attention_pool}
max_new_tokens: 24
data:
  batch_size: 4
trainer:
  max_epochs: 1
  limit_train_batches: 3
  limit_val_batches: 2
  limit_test_batches: 1
  log_every_n_steps: 1
phase:
  settings:
    phase2:
      max_epochs: 1
callbacks:
  progress_bar: null
