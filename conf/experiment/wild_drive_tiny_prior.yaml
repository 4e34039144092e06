# @package _global_
# The MoRo-Former recipe before the paper-literal default, every departure at once: windowed experts, within-task
# self-attention, query identity, no compression (90 tokens stacked), a +-25 degree fan 9-27 m ahead, tasks not
# routed on the fusion expert, sampled phase-1 layouts and the phase-1 sensor drop.
#   python -m wild_drive.train +experiment=wild_drive_tiny_prior
defaults:
  - wild_drive_tiny

task_name: wild_drive_tiny_prior
bridge:
  located_tasks: [drivable, terrain, obstacle, suggestion]
  fixed_expert: fusion
  compressed_tokens: 6
  compression: none
  reference_y: [9.0, 27.0]
  reference_half_angle: 25.0
  expert_windows: true
  self_attention: task
  query_identity: true
phase:
  phase1_train_routing: sampled
  phase1_modality_drop: true
