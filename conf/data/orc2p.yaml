defaults:
  - orc2p_schema   # typed (wild_drive.config_schema.DataConfig): data.batch_size=abc fails at composition
  - _self_

# OR-C2P manifests written by `python -m wild_drive.build` (training.jsonl / validation.jsonl / testing.jsonl).
manifest_dir: ${paths.data_dir}/orc2p
batch_size: 8
num_workers: 0
# Resize images to (height, width) at load time (cam_K is scaled with them); null keeps the stored size.
image_size: null
# Cap on points per cloud (random subsample, seeded); null keeps all.
max_points: null
# Training-split augmentations, applied in order at load time (wild_drive.data.dataset.augmentations):
# e.g. [mirror] or [{name: mirror, p: 0.5}] (the scene reflected left <-> right, answers swapped with it).
augmentations: []
# Keep each frame's decoded arrays (image, points, masks, calibration) in memory after its first read, so with
# num_workers 0 the epochs after the first read no file again (the mini world's 1152 training frames: 380 MiB;
# a training epoch's loading 6.5 s from the files, 1.0 s from the cache on a 2-core CPU).
cache_frames: false
# Frozen encoders' outputs cached per frame and augmentation state (wild_drive.training.encoder_cache), so a row whose
# encoders an encoder stage trained (encoders_from), and phase 2, run them once per frame, not in every step: null (run
# them every step), auto (the files beside encoders_from's checkpoint, in encoder_tokens/), or a folder.
encoder_cache: null
