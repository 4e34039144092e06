# @package _global_
# MoRo-Former variant (not in the paper): a learned embedding per query, added wherever it attends (DETR's query
# positions).
#   python -m wild_drive.train +experiment=wild_drive_tiny_query_identity
defaults:
  - wild_drive_tiny

task_name: wild_drive_tiny_query_identity
bridge:
  query_identity: true
