"""MoRo-Former's intra-task token compression: a branch's K decoded queries of one task -> S tokens.

The paper compresses "intra-task tokens within each branch" without saying how; the ways, by name
(``bridge.compression``):

- ``attention`` (default): S learned seeds per task and branch cross-attend to the branch's queries of that
  task (a Perceiver / Q-Former pooling). Attention pooling is a weighted *sum* of the queries' values, so it
  keeps what the queries saw but not which query saw it.
- ``none`` (not in the paper; `moroformer_tiny`): no compression, each of a branch's K queries is a token (``compressed_tokens`` =
  ``queries_per_task``), as a Q-Former's queries are.

All take ``values (B, T, E, K, C)`` with ``mask (B, T, E, K)`` (True = the query is in the branch) and return
``(B, T, E, S, C)``; a masked query contributes nothing. Each also says which of its tokens exist,
``token_mask(mask) -> (B, T, E, S)``: a pooled token wherever any query is in the branch, a kept query's token
only where that query is.
"""

from __future__ import annotations

import torch
from torch import nn

from wild_drive.models.bridges.layers import CrossAttentionBlock


class BranchPooling:
    """``token_mask`` of the compressions that pool a branch: its S tokens exist when any of its queries is in it."""

    tokens: int

    def token_mask(self, mask: torch.Tensor) -> torch.Tensor:
        return mask.any(-1, keepdim=True).expand(*mask.shape[:-1], self.tokens)  # (B, T, E, K) -> (B, T, E, S)


class SeedCompression(BranchPooling, CrossAttentionBlock):
    """``attention``: S learned seeds per task and branch, a cross-attention block over the branch's queries."""

    def __init__(
        self,
        *,
        tasks: int,
        branches: int,
        queries: int,
        tokens: int,
        dim: int,
        heads: int,
        ffn_ratio: float = 4.0,
        dropout: float = 0.0,
    ) -> None:
        seeds = torch.randn(tasks, branches, tokens, dim) * 0.02  # (T, E, S, C)
        super().__init__(dim=dim, heads=heads, ffn_ratio=ffn_ratio, dropout=dropout)
        self.seeds = nn.Parameter(seeds)
        self.tokens = tokens

    def forward(self, values: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        batch, tasks, branches, k, dim = values.shape
        # a copy, not a view of the parameter: a view made under no_grad requires grad without a grad_fn, which
        # module hooks (FlopCounterMode's tracker) refuse
        seeds = self.seeds.repeat(batch, 1, 1, 1).reshape(batch * tasks * branches, -1, dim)
        out = super().forward(seeds, values.reshape(-1, k, dim), mask.reshape(-1, k))  # (B*T*E, S, C)
        return out.view(batch, tasks, branches, -1, dim)


class NoCompression(nn.Module):
    """``none`` (not in the paper): every decoded query stays a token of its own, so ``tokens`` must equal ``queries``;
    a masked query gives a zero token."""

    def __init__(
        self,
        *,
        tasks: int,
        branches: int,
        queries: int,
        tokens: int,
        dim: int,
        heads: int,
        ffn_ratio: float = 4.0,
        dropout: float = 0.0,
    ) -> None:
        super().__init__()
        if tokens != queries:
            raise ValueError(
                f"moroformer: compression 'none' keeps every query as a token, so compressed_tokens "
                f"({tokens}) must equal queries_per_task ({queries})"
            )

    def forward(self, values: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        return values * mask[..., None].to(values.dtype)  # (B, T, E, K, C), K = S

    def token_mask(self, mask: torch.Tensor) -> torch.Tensor:
        return mask  # (B, T, E, K): each token is its query


COMPRESSIONS = {"attention": SeedCompression, "none": NoCompression}


def build_compression(name: str, **kwargs) -> nn.Module:
    if name not in COMPRESSIONS:
        raise ValueError(f"moroformer: compression must be one of {sorted(COMPRESSIONS)}, got {name!r}")
    return COMPRESSIONS[name](**kwargs)
