# MultiPath: K-means anchors (K, T, 2) from the training futures
# (wild_drive.models.planners.trajectory_set.kmeans_trajectories), classification + residuals.
name: multipath
anchors: ${data.manifest_dir}/anchors.npy
horizons: [1.0, 2.0, 5.0, 10.0]
hidden_dim: 256
regression_weight: 1.0
dropout: 0.0
