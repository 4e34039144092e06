# @package _global_
# Prompt variant (not in the paper, issue 50): the instruction and the questions before the bridge tokens, so the whole
# text prompt is one prefix whose KV cache decoding computes once; the paper's order is wild_drive_tiny.
#   python -m wild_drive.train +experiment=wild_drive_tiny_text_first
defaults:
  - wild_drive_tiny

task_name: wild_drive_tiny_text_first
llm:
  prompt_layout: text_first
