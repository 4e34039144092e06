# @package _global_
# Table II classical baseline at CPU size: covernet on pooled camera + LiDAR encoder features, no LLM.
defaults:
  - wild_drive_tiny
  - override /bridge: null
  - override /llm: null
  - override /planner: covernet
  - override /phase: phase1

task_name: covernet_tiny
scene_slot_head: null  # no LLM: slot_head already reads the fused encoder tokens
