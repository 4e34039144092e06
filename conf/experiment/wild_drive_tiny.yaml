# @package _global_
# Wild-Drive at CPU size (the embedded default, `make demo`): tiny camera CNN, VoxelNet (small), MoRo-Former (tiny),
# qwen2_tiny, GRU. The LLM reads the prompt and the bridge's tokens only. Beyond the paper: auxiliary slot heads on the
# bridge tokens (L_slots) and on the encoder tokens (L_scene_slots, a probe), dense obstacle targets (L_obstacle,
# L_roles), the mirror augmentation and an encoder warm-up; docs/experiments.md says why each is here.
#   python -m wild_drive.train +experiment=wild_drive_tiny
defaults:
  - override /camera_encoder: tiny
  - override /lidar_encoder: voxelnet_small
  - override /bridge: moroformer_tiny
  - override /llm: qwen2_tiny
  - override /planner: gru
  - override /slot_head: attention_pool
  - override /phase: two_phase

task_name: wild_drive_tiny
build_if_missing: mini      # a fresh checkout builds the mini world and its OR-C2P in data/ (default paths only)
model_dim: 128
scene_slot_head: {name: attention_pool, positions: true}
obstacle_head: {name: cells_roles}
data:
  batch_size: 16
  augmentations: [mirror]   # training scenes reflected left <-> right, answers swapped with them
  cache_frames: true        # frames decoded once (380 MiB), not in every epoch
trainer:
  max_epochs: 19            # 12 encoder warm-up epochs, then 7 of the bridge, LLM and planner (72 steps each)
phase:
  phase1_encoder_epochs: 12
  phase1_freeze_encoders: true
  phase1_restart_schedule: true
  settings:
    phase1:
      optimizer: {lr: 1.0e-3, weight_decay: 0.01, warmup_steps: 20}  # from scratch: higher than LoRA's rate
      loss_weights: {text: 1.0, waypoint: 0.005, slots: 1.0, scene_slots: 1.0}  # L_waypoint in m^2
    phase2:
      max_epochs: 1
