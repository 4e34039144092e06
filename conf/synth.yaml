# Synthetic off-road world in the ORAD-3D layout:
#   python -m wild_drive.synth preset=mini out_dir=DIR seed=0
# The Python API (wild_drive.synth.make_world) merges the same `world` block with conf/preset/<name>.yaml.
defaults:
  - _self_              # first, so that the preset overrides these defaults
  - preset: mini
  - override hydra/job_logging: stdout

out_dir: ???
seed: 0
# Sequences per split folder; every weather and illumination appears in a split of >= 5 sequences.
splits:
  training: 2
  validation: 1
  testing: 1
# Processes rendering sequences in parallel (1 = in this process).
workers: 1
progress: true
# Replace a world of other settings in out_dir (false: refuse it, naming the settings that differ).
overwrite: false

world:
  rate_hz: 10
  duration_s: 4.0          # seconds of sensor frames per sequence
  frame_stride: 1          # a sensor frame every n-th 10 Hz tick (poses.txt has every tick)
  pose_tail_s: 10.0        # poses.txt runs this long past the last frame (the last frames keep a 10 s future)
  image_width: 256         # cam_K is scaled from ORAD-3D's 1280x720 intrinsics
  image_height: 144
  lidar:
    azimuth_res_deg: 0.6   # 40 beams x 600 azimuths
    max_range_m: 120.0
  write_pcd: false         # lidar_data_car_cord/*.pcd (ASCII, large)
  write_car_bin: false     # lidar_data_car_cord_bin/*.bin
  write_dense_depth: false # dense_depth/*.png (uint16, metres x 256)
  write_gt_image: true     # gt_image/<ts>_fillcolor.png (road / non-road / sky, the free-space ground truth)
  speeds: {easy: 6.0, moderate: 4.0, hard: 2.2}
  lateral_accel: 1.5
  stop_gap_m: 7.0
  track_width_m: [4.0, 5.5]
  max_curvature: 0.035
  segment_m: [15.0, 40.0]
  severity_p: 0.3
  block_probability: 0.35
  partial_probability: 0.35
  beside_probability: 0.45
  event_spacing_m: [16.0, 32.0]
  first_event_m: [15.0, 25.0]      # arc length of the first event on / beside the track
  block_at_m: null                 # arc length of a track block; null: 15 m + 45-80 % of the frames' reach at moderate speed
  beside_offset_m: [0.3, 1.8]      # a beside obstacle's centre: this far beyond the track edge plus its clearance
  partial_inset_m: [0.2, 0.9]      # a partial obstacle's centre: this far inside the track edge
  block_offset_m: [0.4, 0.8]       # a block's centre: this far to a random side of the track centre
  margin_m: 60.0
  grid_res_m: 0.3
  hill_amplitude_m: 2.5
  tree_spacing_m: 7.0

hydra:
  output_subdir: null
  run:
    dir: .
  job:
    chdir: false
