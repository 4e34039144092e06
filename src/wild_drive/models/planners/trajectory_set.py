"""Fixed trajectory sets (CoverNet) and anchors (MultiPath), built from the training split's futures.

The benchmark builder saves both next to the benchmark as ``.npy`` (K, T, 2): ``trajectory_set.npy``
(CoverNet, ``epsilon_cover``) and ``anchors.npy`` (MultiPath, K-means:
``wild_drive.build.trajectory_set.kmeans_anchors``); the planners take that path or the array itself.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch


def load_trajectory_set(source: Any, *, num_steps: int, argument: str = "trajectory_set") -> torch.Tensor:
    """An array-like (K, T, 2) or a ``.npy`` path -> float32 tensor (K, T, 2), checked against ``num_steps``."""
    if source is None:
        raise ValueError(f"{argument} is required: a (K, T, 2) array or the path of a .npy built from training futures")
    if isinstance(source, (str, Path)):
        path = Path(source)
        if not path.is_file():
            raise FileNotFoundError(f"{argument}: no file {path}")
        try:
            source = np.load(path)
        except Exception as err:
            raise ValueError(f"{argument}: {path} is not a readable .npy ({err})") from err
    tensor = torch.as_tensor(np.asarray(source, dtype=np.float32))
    if tensor.dim() != 3 or tensor.shape[-1] != 2 or tensor.shape[1] != num_steps or tensor.shape[0] < 1:
        raise ValueError(f"{argument} must be (K, {num_steps}, 2) for {num_steps} horizons, got {tuple(tensor.shape)}")
    if not torch.isfinite(tensor).all():
        raise ValueError(f"{argument} holds non-finite values")
    return tensor


def _complete(futures: Any, mask: Any | None) -> torch.Tensor:
    futures = torch.as_tensor(np.asarray(futures, dtype=np.float32))  # (S, T, 2)
    if mask is not None:
        futures = futures[torch.as_tensor(np.asarray(mask, dtype=bool)).all(dim=-1)]
    if futures.shape[0] == 0:
        raise ValueError("no training future is complete at every horizon; cannot build a trajectory set")
    return futures


def epsilon_cover(futures: Any, *, epsilon: float, mask: Any | None = None, max_size: int | None = None) -> np.ndarray:
    """Greedy epsilon-cover (CoverNet's fixed set): pick the future covering most uncovered ones.

    Coverage: the largest pointwise distance <= ``epsilon`` metres. futures (S, T, 2) -> (K, T, 2).
    """
    candidates = _complete(futures, mask)  # (S, T, 2)
    distance = torch.linalg.vector_norm(candidates[:, None] - candidates[None], dim=-1).amax(dim=-1)  # (S, S)
    covers = distance <= epsilon
    uncovered = torch.ones(candidates.shape[0], dtype=torch.bool)
    chosen: list[int] = []
    while bool(uncovered.any()) and (max_size is None or len(chosen) < max_size):
        gain = (covers & uncovered[None]).sum(dim=-1)  # (S,)
        best = int(gain.argmax())
        chosen.append(best)
        uncovered &= ~covers[best]
    return candidates[chosen].numpy()
