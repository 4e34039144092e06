# Paper setting, with the BEV protocol of the related trajectory work (x in [-32, 32], y in [-16, 32],
# 0.16 m voxels): 400 x 300 BEV, stride 8 -> 38 x 50 tokens (1.28 m cells).
name: voxelnet
out_dim: ${model_dim}
point_cloud_range: [-32.0, -16.0, -3.0, 32.0, 32.0, 1.0]
voxel_size: [0.16, 0.16, 0.4]
max_points_per_voxel: 32
max_voxels: 60000
vfe_widths: [32, 64]
bev_widths: [64, 64, 128, 128]
# dtype of the BEV CNN (models/precision.py): auto = bf16 autocast where the hardware is fast at it, float32 = exact
bev_dtype: auto
