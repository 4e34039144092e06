"""Whether a bridge's queries still differ: the within-task query collapse of decoded queries.

A task's K learned queries are meant to read different parts of the scene. If their outputs move together
from sample to sample, the task carries one query's worth of the scene (docs/experiments.md).
"""

from __future__ import annotations

import torch
from torch.nn import functional as F


def query_collapse(outputs: torch.Tensor, task_of_query: torch.Tensor) -> torch.Tensor:
    """Mean cosine between different queries of one task, over their sample-dependent parts.

    ``outputs (B, Q, C)`` decoded queries of B samples (B >= 2), ``task_of_query (Q,)`` long. Each query's mean
    over the batch is removed first, so a constant per-query offset does not count as a difference. Returns
    ``(T,)`` for the tasks ``0..T-1``: 1 = every query of the task varies the same way (collapsed), about 0
    for independent queries; NaN for a task with fewer than two queries.
    """
    if outputs.shape[0] < 2:
        raise ValueError(f"query_collapse needs at least two samples, got {outputs.shape[0]}")
    varying = F.normalize(outputs - outputs.mean(0, keepdim=True), dim=-1)  # (B, Q, C)
    similarity = torch.einsum("bqc,bpc->qp", varying, varying) / outputs.shape[0]  # (Q, Q)
    num_tasks = int(task_of_query.max()) + 1
    result = torch.full((num_tasks,), float("nan"), dtype=outputs.dtype)
    for task in range(num_tasks):
        index = (task_of_query == task).nonzero().squeeze(1)
        k = index.numel()
        if k >= 2:
            block = similarity[index][:, index]
            result[task] = (block.sum() - block.diagonal().sum()) / (k * (k - 1))
    return result
