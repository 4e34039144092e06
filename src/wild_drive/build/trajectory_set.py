"""MultiPath's anchors: K-means on the training split's waypoints (CoverNet's set is an epsilon-cover,
``wild_drive.models.planners.trajectory_set.epsilon_cover``).

Input: the training split's waypoints (N, T, 2) at ``HORIZONS_S`` of frames with every horizon
valid. Output: (K, T, 2) float32 centres, ``K = min(k, number of distinct trajectories)``, sorted
by endpoint distance so the file is stable. Saved as ``<out_dir>/anchors.npy``.
"""

from __future__ import annotations

import numpy as np


def kmeans_anchors(waypoints: np.ndarray, *, k: int = 64, seed: int = 0) -> np.ndarray:
    from sklearn.cluster import KMeans

    waypoints = np.asarray(waypoints, dtype=float)
    if waypoints.ndim != 3 or waypoints.shape[-1] != 2 or len(waypoints) == 0:
        raise ValueError(f"trajectory_set needs full-horizon waypoints (N>0, T, 2), got {waypoints.shape}")
    flat = waypoints.reshape(len(waypoints), -1)
    k = int(min(k, len(np.unique(flat.round(6), axis=0))))
    centres = KMeans(n_clusters=k, n_init=4, random_state=seed).fit(flat).cluster_centers_
    centres = centres.reshape(k, *waypoints.shape[1:])
    order = np.argsort(np.linalg.norm(centres[:, -1], axis=1), kind="stable")
    return centres[order].astype(np.float32)
