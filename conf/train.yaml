# Training: `python -m wild_drive.train +experiment=wild_drive_tiny` (see conf/experiment/).
# Component groups name a registry entry (`name:`) plus its keyword arguments.
defaults:
  - paths: default
  - data: orc2p
  - camera_encoder: tiny
  - lidar_encoder: voxelnet_small
  - bridge: moroformer_tiny
  - llm: qwen2_tiny
  - planner: gru
  - slot_head: null           # optional auxiliary L_slots (conf/slot_head/)
  - phase: two_phase
  - trainer: default
  - logger: wandb
  - callbacks: default
  - hydra: default
  - optional local: default
  - debug: null
  - _self_

task_name: train
seed: 0
# Width shared by the encoders' outputs and the bridge's input (D in the paper).
model_dim: 128
# Optional second slot head on the fused encoder tokens F'_lc (loss `scene_slots`), e.g. {name: attention_pool}.
scene_slot_head: null
# Optional free-space head on the encoder cells (loss `freespace`; needs gt_image masks), e.g. {name: cells}.
freespace_head: null
# Optional obstacle head on the LiDAR BEV cells (loss `obstacle`; needs the synthetic world's labels/), e.g. {name: cells}
# (the chosen obstacle's cell) or {name: cells_roles} (and every listed obstacle's role).
obstacle_head: null
# A synthetic world preset (conf/preset/): build it and its OR-C2P in the default data folder when the training manifest
# is missing there (wild_drive.data.embedded; null: never). Other data paths are never written.
build_if_missing: null
# Run the test split with the best checkpoint after fitting.
test: true
# Resume: a checkpoint path; `last`: this run directory's run (an error where it holds none); `auto`: as `last`, or a new
# run where the directory holds none.
ckpt_path: null
# Start weights (for example phase 2 from phase 1's checkpoint).
init_from: null
# An encoder stage's checkpoint (`phase=encoders`): phase 1 starts from its encoders and the heads on their tokens, keeps
# the encoders fixed and skips its own warm-up (its epochs are taken off phase 1's), so rows share one set of encoders.
encoders_from: null
