# @package _global_
# The default benchmark: many short drives rather than a few long ones. Frames of one sequence share
# its weather, light and terrain, so what generalises is the number of sequences: a probe on the
# encoders' tokens (slot heads, 300 steps) reached 40 % mean validation slot accuracy with 12 x 18 s
# training sequences and 48 % with 48 x 6 s ones (weather 0.59 -> 1.0), from the same 816-frame cost.
# Every weather and illumination appears in each split; 6 s of frames per sequence at 2 Hz (poses at
# 10 Hz with a 10 s tail so every frame has its 10 s future).
splits: {training: 48, validation: 8, testing: 12}
workers: 2
world:
  duration_s: 6.0
  frame_stride: 5
  image_width: 256
  image_height: 144
  lidar: {azimuth_res_deg: 0.8}
