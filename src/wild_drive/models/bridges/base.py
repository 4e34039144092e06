"""Bridge contract (paper section III-B): encoder tokens -> LLM prefix tokens ``(B, N, d_llm)`` + mask."""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn


@dataclass
class BridgeOutput:
    tokens: torch.Tensor  # (B, N, d_llm)
    mask: torch.Tensor  # (B, N) bool, True for tokens the LLM attends to
    route_logits: torch.Tensor | None = None  # (B, Q, 3) over [lidar, camera, fusion] (MoRo-Former)
    route_assignment: torch.Tensor | None = None  # (B, Q) long expert index per routed query
    token_task: torch.Tensor | None = (
        None  # (N,) long index into wild_drive.batch.TASKS per token (task-grouped bridges)
    )
    route_task: torch.Tensor | None = None  # (Q_r,) long index into wild_drive.batch.TASKS per routed query


class Bridge(nn.Module):
    """Base class of the ``bridge`` kind. Constructed with ``in_dim`` (D) and ``d_llm`` by the caller."""

    def forward(self, scene: "object") -> BridgeOutput:  # pragma: no cover - abstract
        raise NotImplementedError
