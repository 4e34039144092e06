name: voxelnet
