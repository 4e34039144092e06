# @package _global_
# Copy to conf/local/default.yaml and edit.
paths:
  data_dir: /datasets/ORAD-3D
  weights_dir: /models
