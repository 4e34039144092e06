# Build OR-C2P: `python -m wild_drive.build root=DIR out_dir=DIR [build.poses=file] [build.keyframe_stride=5]`.
# Shorthands: `poses=...` and `keyframe_stride=...` at the top level are the same as `build.poses=...`.
defaults:
  - paths: default
  - hydra: default
  - optional local: default
  - _self_

task_name: build
root: ???                       # an ORAD-3D root (training/ validation/ testing/), real or synthetic
out_dir: ${paths.data_dir}/orc2p
poses: kiss_icp                 # kiss_icp (the paper's route) | file (poses.txt, fast) | auto (file where it exists)
keyframe_stride: 1              # one sample every N frames (odometry always uses every frame)
overwrite: false                # replace a benchmark of other settings in out_dir (false: refuse it, naming the difference)

build:
  poses: ${poses}
  keyframe_stride: ${keyframe_stride}
  annotator:                    # registry kind `annotator`: auto (oracle labels, else scene text) | oracle | scene_text | vlm
    name: auto
  splits: null                  # null: every split folder present
  kiss_icp:                     # KISS-ICP options (wild_drive.build.odometry.DEFAULT_KISS); deskew is always off
    max_range: 100.0
    min_range: 2.0
    voxel_size: null            # null: max_range / 100
  check_image: decode           # none | header (size against the sequence's, from the header) | decode (full decode, size, cam_K)
  future_step_s: 0.5            # spacing of the dense future the action vocabulary is fitted on
  future_s: 10.0                # the action's horizon (paper: 10 s)
  action_k: 16                  # K-means clusters of the action vocabulary
  action_rule:                  # geometric rule mapping a trajectory to an action (wild_drive.build.actions)
    stop_speed: 0.5             # m/s mean speed below which -> stop
    turn_angle_deg: 12.0        # endpoint bearing beyond which -> turn
  trajectory_set_k: 64          # at most this many CoverNet set members / MultiPath anchors
  trajectory_set_epsilon: 2.0   # CoverNet epsilon-cover radius, metres (max pointwise distance)
  vocab_from: null              # metadata.json of a built benchmark: reuse its action centres (no refit)
  seed: ${seed}
  progress: true
  workers: 1                    # processes running the sequences' passes (KISS-ICP is per sequence); any N writes the same files

seed: 0
