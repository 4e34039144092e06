# @package _global_
# Captioning comparison (Table I, "LLaVA-like" at CPU size): camera only, LLaVA's MLP projector on 2 x 2-pooled camera
# cells (no queries), one phase.
defaults:
  - camera_only_tiny
  - override /bridge: mlp

task_name: llava_tiny
