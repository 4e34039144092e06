# @package _global_
# The default benchmark: many short drives rather than a few long ones. Frames of one sequence share
# its weather, light and terrain, so what generalises is the number of sequences. At the same cost
# (816 frames, 140-165 s): a probe on the encoders' tokens (slot heads, 300 steps) reached 40 % mean
# validation slot accuracy with 12 x 18 s training sequences and 48 % with 48 x 6 s; the full
# `make demo` gave 42.8 % test mean slot accuracy with 48 x 6 s and 48.1 % with 96 x 3 s at 2 Hz. With
# 192 x 3 s at 1 Hz (three frames a sequence) the slot head on the encoder tokens reads the
# test split's terrain at 76 % (35 % with 96 x 3 s at 2 Hz), and the tiny model's terrain answer rises
# from the majority level to 12 points above it (`make demo`, same recipe otherwise). Doubling the training
# sequences to 384 (1152 frames; the same validation and test sequences, whose seeds do not depend on the
# training count) with half the epochs (8, the same 576 phase-1 steps) lifts the captions' terrain from 34.0 %
# to 79.9 / 47.2 % (seeds 0 / 1; majority 29.2) and difficulty from 39.6 % to 63.2 / 53.5 % (41.7), mean slot
# accuracy 57.9 -> 59.1 / 59.2 %: more distinct scenes for the same steps.
# Every weather and illumination appears in each split; poses at 10 Hz with a 10 s tail so every
# frame has its 10 s future.
splits: {training: 384, validation: 32, testing: 48}
workers: 2
world:
  duration_s: 3.0
  frame_stride: 10
  image_width: 256
  image_height: 144
  lidar: {azimuth_res_deg: 0.8}
