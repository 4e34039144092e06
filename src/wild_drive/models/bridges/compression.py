"""MoRo-Former's intra-task token compression: a branch's K decoded queries of one task -> S tokens.

The paper compresses "intra-task tokens within each branch" without saying how; the ways, by name
(``bridge.compression``):

- ``attention`` (default): S learned seeds per task and branch cross-attend to the branch's queries of that
  task (a Perceiver / Q-Former pooling). Attention pooling is a weighted *sum* of the queries' values, so it
  keeps what the queries saw but not which query saw it.
- ``ordered`` (not in the paper): each query is projected to ``r = S * C / K`` features and the K projections,
  in query order, are flattened and mapped by a per-task linear layer to the S tokens (then an FFN). Query i's
  features land in their own input columns, so a token can tell what the query with reference point i saw
  from what query j saw (which side an obstacle is on, where the free space is). Parameters: 117k at the tiny
  size (52k for the seeds), 21.5M at the paper's 5 x 64 queries, width 256, 8 tokens (0.8M for the seeds).
  Measured on the tiny default, with eq.-2 windows: the slot head reads more off its tokens, the LLM's captions
  less (docs/tiny-recipe.md, "Its queries collapse"); not adopted.
- ``none`` (not in the paper): no compression, each of a branch's K queries is a token (``compressed_tokens`` =
  ``queries_per_task``), as a Q-Former's queries are.

All take ``values (B, T, E, K, C)`` with ``mask (B, T, E, K)`` (True = the query is in the branch) and return
``(B, T, E, S, C)``; a masked query contributes nothing. Each also says which of its tokens exist,
``token_mask(mask) -> (B, T, E, S)``: a pooled token wherever any query is in the branch, a kept query's token
only where that query is.
"""

from __future__ import annotations

import torch
from torch import nn

from wild_drive.models.bridges.layers import CrossAttentionBlock, FeedForward


class BranchPooling:
    """``token_mask`` of the compressions that pool a branch: its S tokens exist when any of its queries is in it."""

    tokens: int

    def token_mask(self, mask: torch.Tensor) -> torch.Tensor:
        return mask.any(-1, keepdim=True).expand(*mask.shape[:-1], self.tokens)  # (B, T, E, K) -> (B, T, E, S)


class SeedCompression(BranchPooling, CrossAttentionBlock):
    """The seeds' cross-attention block itself (its parameters keep the names of the block they were before)."""

    def __init__(self, *, tasks: int, branches: int, queries: int, tokens: int, dim: int, heads: int,
                 ffn_ratio: float = 4.0, dropout: float = 0.0) -> None:
        seeds = torch.randn(tasks, branches, tokens, dim) * 0.02  # (T, E, S, C), drawn first: the RNG order of before
        super().__init__(dim=dim, heads=heads, ffn_ratio=ffn_ratio, dropout=dropout)
        self.seeds = nn.Parameter(seeds)
        self.tokens = tokens

    def forward(self, values: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        batch, tasks, branches, k, dim = values.shape
        seeds = self.seeds[None].expand(batch, -1, -1, -1, -1).reshape(batch * tasks * branches, -1, dim)
        out = super().forward(seeds, values.reshape(-1, k, dim), mask.reshape(-1, k))  # (B*T*E, S, C)
        return out.view(batch, tasks, branches, -1, dim)


class OrderedCompression(BranchPooling, nn.Module):
    def __init__(self, *, tasks: int, branches: int, queries: int, tokens: int, dim: int, heads: int,
                 ffn_ratio: float = 4.0, dropout: float = 0.0) -> None:
        super().__init__()
        self.tokens, self.dim = tokens, dim
        per_query = max(1, tokens * dim // queries)
        self.norm = nn.LayerNorm(dim)
        self.reduce = nn.Linear(dim, per_query)
        flat_in, flat_out = queries * per_query, tokens * dim
        self.weight = nn.Parameter(torch.randn(tasks, flat_in, flat_out) * flat_in ** -0.5)  # (T, K*r, S*C)
        self.bias = nn.Parameter(torch.zeros(tasks, flat_out))
        self.ffn = FeedForward(dim=dim, ratio=ffn_ratio, dropout=dropout)

    def forward(self, values: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        batch, tasks, branches, k, _ = values.shape
        reduced = self.reduce(self.norm(values)) * mask[..., None].to(values.dtype)  # (B, T, E, K, r)
        flat = reduced.flatten(3)  # (B, T, E, K*r), query i in columns [i*r, (i+1)*r)
        out = torch.einsum("btei,tio->bteo", flat, self.weight) + self.bias[None, :, None]  # (B, T, E, S*C)
        out = out.view(batch, tasks, branches, self.tokens, self.dim)
        return out + self.ffn(out)


class NoCompression(nn.Module):
    """``none`` (not in the paper): every decoded query stays a token of its own, so ``tokens`` must equal ``queries``;
    a masked query gives a zero token."""

    def __init__(self, *, tasks: int, branches: int, queries: int, tokens: int, dim: int, heads: int,
                 ffn_ratio: float = 4.0, dropout: float = 0.0) -> None:
        super().__init__()
        if tokens != queries:
            raise ValueError(f"moroformer: compression 'none' keeps every query as a token, so compressed_tokens "
                             f"({tokens}) must equal queries_per_task ({queries})")

    def forward(self, values: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        return values * mask[..., None].to(values.dtype)  # (B, T, E, K, C), K = S

    def token_mask(self, mask: torch.Tensor) -> torch.Tensor:
        return mask  # (B, T, E, K): each token is its query


COMPRESSIONS = {"attention": SeedCompression, "ordered": OrderedCompression, "none": NoCompression}


def build_compression(name: str, **kwargs) -> nn.Module:
    if name not in COMPRESSIONS:
        raise ValueError(f"moroformer: compression must be one of {sorted(COMPRESSIONS)}, got {name!r}")
    return COMPRESSIONS[name](**kwargs)
