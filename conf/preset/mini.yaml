# @package _global_
# The default benchmark (`make demo`, the tables): many short drives, three frames each, every weather and
# illumination in each split; poses at 10 Hz with a 10 s tail so every frame has its 10 s future.
splits: {training: 384, validation: 32, testing: 48}
workers: 2
world:
  duration_s: 3.0
  frame_stride: 10
  image_width: 256
  image_height: 144
  lidar: {azimuth_res_deg: 0.8}
