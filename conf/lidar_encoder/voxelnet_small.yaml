# CPU default: 48 x 48 m in front of the vehicle, 0.5 m voxels (96 x 96 BEV), stride 4 -> 24 x 24 tokens (2 m cells).
name: voxelnet
out_dim: ${model_dim}
point_cloud_range: [-24.0, -8.0, -3.0, 24.0, 40.0, 1.0]  # x_min, y_min, z_min, x_max, y_max, z_max (vehicle frame, m)
voxel_size: [0.5, 0.5, 0.5]
max_points_per_voxel: 16
max_voxels: 20000
vfe_widths: [16, 32]
bev_widths: [32, 64, 64]  # full-resolution stage, then one stride-2 stage per entry
# dtype of the BEV CNN (models/precision.py): auto = bf16 autocast where the hardware is fast at it, float32 = exact
bev_dtype: auto
