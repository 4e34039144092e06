"""``qformer``: BLIP-2-style Q-Former bridge, the uniform-query baseline of the ablation (Table III).

Learned queries (one pool, no task groups, no routing) go through ``layers`` decoder layers: query
self-attention, cross-attention to the fused tokens ``F'_lc``, FFN; then a linear to ``d_llm``. Absent
modalities are masked.
"""

from __future__ import annotations

import torch
from torch import nn

from wild_drive.models.bridges.base import Bridge, BridgeOutput
from wild_drive.models.bridges.layers import DecoderLayer, TokenInput
from wild_drive.registry import register


@register("bridge", "qformer")
class QFormer(Bridge):
    def __init__(
        self,
        *,
        in_dim: int,
        d_llm: int,
        dim: int = 256,
        heads: int = 8,
        num_queries: int = 320,
        layers: int = 4,
        ffn_ratio: float = 4.0,
        dropout: float = 0.0,
    ) -> None:
        super().__init__()
        self.num_queries = self.num_tokens = int(num_queries)
        self.queries = nn.Parameter(torch.randn(self.num_queries, dim) * 0.02)  # (Q, C)
        self.inputs = TokenInput(in_dim=in_dim, dim=dim)
        self.layers = nn.ModuleList(
            DecoderLayer(dim=dim, heads=heads, ffn_ratio=ffn_ratio, dropout=dropout) for _ in range(layers)
        )
        self.out_norm = nn.LayerNorm(dim)
        self.to_llm = nn.Linear(dim, d_llm)

    def forward(self, scene) -> BridgeOutput:
        lidar, camera = self.inputs(scene)
        fused = torch.cat((lidar, camera), dim=1)  # (B, N_l + N_c, C)
        valid = scene.fused_valid
        hidden = self.queries[None].expand(scene.batch_size, -1, -1)  # (B, Q, C)
        for layer in self.layers:
            hidden = layer(hidden, fused, valid)
        tokens = self.to_llm(self.out_norm(hidden))  # (B, Q, d_llm)
        mask = valid.any(-1)[:, None].expand(-1, self.num_queries)  # a sample with no sensor gives no prefix
        return BridgeOutput(tokens=tokens * mask[..., None].to(tokens.dtype), mask=mask)
