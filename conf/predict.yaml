# Predictions a user can look at: `python -m wild_drive.predict ckpt=PATH input=testing limit=8`.
defaults:
  - paths: default
  - hydra: default
  - optional local: default
  - _self_

task_name: predict
ckpt: ???
# an OR-C2P split of manifest_dir (training | validation | testing), an ORAD-3D sequence folder, or one frame's file
input: testing
manifest_dir: ${paths.data_dir}/orc2p
root: null            # the ORAD-3D root of the manifests (null: the one in their metadata.json)
sequence: null        # OR-C2P input: only this sequence's samples
timestamp: null       # OR-C2P input: only the sample of this timestamp
limit: null           # the first N frames
image_size: null      # [height, width] to resize images to (null: the checkpoint's training size, else as stored)
batch_size: 1
decoding: structured  # greedy | structured | speculative
quantize: none        # none | int8 (CPU) | nf4 (CUDA)
max_new_tokens: 96    # greedy decoding's cap
warmup: true          # one untimed call first (caches, kernel choice)
threads: null         # torch.set_num_threads (null: torch's default)
figures: true
gif: true
out_dir: ${hydra:runtime.output_dir}
