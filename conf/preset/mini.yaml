# @package _global_
# The default benchmark: every weather and illumination in each split, ~18 s of frames per
# sequence at 2 Hz (poses at 10 Hz, with a 10 s tail so every frame has its 10 s future).
splits: {training: 12, validation: 5, testing: 5}
workers: 2
world:
  duration_s: 18.0
  frame_stride: 5
  image_width: 256
  image_height: 144
  lidar: {azimuth_res_deg: 0.8}
