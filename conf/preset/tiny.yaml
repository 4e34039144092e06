# @package _global_
# Seconds to generate: tests. Two short training sequences, one validation, one testing.
splits: {training: 2, validation: 1, testing: 1}
world:
  duration_s: 2.0
  frame_stride: 1
  image_width: 128
  image_height: 72
  lidar: {azimuth_res_deg: 1.0}
  write_pcd: true
  write_car_bin: true
  write_dense_depth: true
  margin_m: 45.0
