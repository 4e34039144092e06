# @package _global_
# MoRo-Former variant (not in the paper): the experts' cross-attention of a located query stays inside its eq.-2
# window, as the router's does; the drivable area's queries are located too.
#   python -m wild_drive.train +experiment=wild_drive_tiny_expert_windows
defaults:
  - wild_drive_tiny

task_name: wild_drive_tiny_expert_windows
bridge:
  expert_windows: true
  located_tasks: [drivable, terrain, obstacle, suggestion]
