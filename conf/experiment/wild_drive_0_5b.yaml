# @package _global_
# Wild-Drive-0.5B (paper Tables I-II): DINOv3 ViT-S/16 (frozen), VoxelNet, MoRo-Former 5 x 64 queries,
# Qwen2.5-0.5B-Instruct with LoRA r=16 alpha=16, GRU planner. Needs the real weights (see README)
# and a GPU; without the weights it stops with an error naming the missing files.
defaults:
  - override /camera_encoder: dinov3_vits16
  - override /lidar_encoder: voxelnet
  - override /bridge: moroformer
  - override /llm: qwen2_5_0_5b
  - override /planner: gru
  - override /phase: two_phase

task_name: wild_drive_0_5b
model_dim: 256
data:
  batch_size: 8
  num_workers: 8
trainer:
  max_epochs: 12
  precision: bf16-mixed
