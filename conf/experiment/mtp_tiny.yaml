# @package _global_
# Table II classical baseline at CPU size: mtp on pooled camera + LiDAR encoder features, no LLM.
defaults:
  - wild_drive_tiny
  - override /bridge: null
  - override /llm: null
  - override /planner: mtp
  - override /phase: phase1

task_name: mtp_tiny
scene_slot_head: null  # no LLM: slot_head already reads the fused encoder tokens
