# @package _global_
# Table II classical baseline at CPU size: multipath on pooled camera + LiDAR encoder features, no LLM.
defaults:
  - wild_drive_tiny
  - override /bridge: null
  - override /llm: null
  - override /planner: multipath
  - override /phase: phase1

task_name: multipath_tiny
scene_slot_head: null  # no LLM: slot_head already reads the fused encoder tokens
