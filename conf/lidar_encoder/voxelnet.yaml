# VoxelNet as Zhou & Tuzel (2018) build it, at their car setting (0.2 x 0.2 x 0.4 m voxels, T = 35, VFE-1(7, 32),
# VFE-2(32, 128), FC 128, three Conv3D middle layers, the RPN's three blocks) on the BEV range of the related
# trajectory work (x in [-32, 32], y in [-16, 32]): 320 x 240 x 10 voxels, stride 8 -> 30 x 40 tokens (1.6 m cells).
name: voxelnet_3d
out_dim: ${model_dim}
point_cloud_range: [-32.0, -16.0, -3.0, 32.0, 32.0, 1.0]  # x_min, y_min, z_min, x_max, y_max, z_max (vehicle frame, m)
voxel_size: [0.2, 0.2, 0.4]
max_points_per_voxel: 35
max_voxels: 40000
vfe_widths: [32, 128]
fc_width: 128
middle_layers:  # Conv3D(k = 3)-BN-ReLU; stride and padding as (z, y, x): the height 10 -> 5 -> 3 -> 2, 64 x 2 = 128 BEV channels
  - {width: 64, stride: [2, 1, 1], padding: [1, 1, 1]}
  - {width: 64, stride: [1, 1, 1], padding: [0, 1, 1]}
  - {width: 64, stride: [2, 1, 1], padding: [1, 1, 1]}
rpn_blocks:  # a stride-2 3x3 Conv2D, then layers - 1 3x3 Conv2Ds, each Conv2D-BN-ReLU
  - {width: 128, layers: 4}
  - {width: 128, layers: 6}
  - {width: 256, layers: 6}
rpn_concat_width: 256  # each block's output on the token grid, concatenated (VoxelNet's 3 x 256)
# the middle layers: auto (spconv on a GPU where a CUDA build imports, else gather_scatter), gather_scatter (ours),
# spconv, dense (torch.nn.functional.conv3d on the full grid: the reference); conv3d_middle.py
sparse: auto
