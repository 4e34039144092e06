"""Attention blocks shared by every bridge (one definition, pre-LayerNorm, boolean masks).

Masks are boolean with True = attend. A query row whose keys are all masked (an absent modality, a
window that falls off both grids, an empty routing branch) gets a zero attention output instead of the
NaN softmax would give; this is done explicitly in :class:`Attention`, never by zero-filled keys.
"""

from __future__ import annotations

import math

import torch
from torch import nn
from torch.nn import functional as F


class Attention(nn.Module):
    """Multi-head attention ``query (B, Q, C)`` over ``context (B, K, C_kv)`` with a guarded boolean mask."""

    def __init__(self, *, dim: int, heads: int, context_dim: int | None = None, dropout: float = 0.0) -> None:
        super().__init__()
        if dim % heads:
            raise ValueError(f"Attention: dim {dim} is not divisible by heads {heads}")
        context_dim = dim if context_dim is None else context_dim
        self.heads = heads
        self.to_q = nn.Linear(dim, dim)
        self.to_kv = nn.Linear(context_dim, 2 * dim)
        self.out = nn.Linear(dim, dim)
        self.dropout = dropout

    def forward(self, query: torch.Tensor, context: torch.Tensor, mask: torch.Tensor | None = None) -> torch.Tensor:
        """``mask``: None, ``(B, K)`` (key padding) or ``(B, Q, K)``; True = attend. Returns ``(B, Q, C)``."""
        batch, num_q, dim = query.shape
        num_k = context.shape[1]
        if num_k == 0:
            return query.new_zeros(batch, num_q, dim)
        q = self.to_q(query).view(batch, num_q, self.heads, -1).transpose(1, 2)  # (B, h, Q, C/h)
        k, v = self.to_kv(context).view(batch, num_k, 2, self.heads, -1).permute(2, 0, 3, 1, 4)  # (B, h, K, C/h) each
        has_key = None
        if mask is not None:
            mask = mask.bool()
            if mask.dim() == 2:
                mask = mask[:, None, :].expand(batch, num_q, num_k)
            has_key = mask.any(-1)  # (B, Q)
            mask = mask | ~has_key[..., None]  # rows without keys attend everywhere, then are zeroed below
            mask = mask[:, None]  # (B, 1, Q, K)
        p = self.dropout if self.training else 0.0
        out = F.scaled_dot_product_attention(q, k, v, attn_mask=mask, dropout_p=p)  # (B, h, Q, C/h)
        out = out.transpose(1, 2).reshape(batch, num_q, dim)
        if has_key is not None:
            out = out * has_key[..., None].to(out.dtype)
        return self.out(out)


class FeedForward(nn.Sequential):
    def __init__(self, *, dim: int, ratio: float = 4.0, dropout: float = 0.0) -> None:
        hidden = int(dim * ratio)
        super().__init__(
            nn.LayerNorm(dim), nn.Linear(dim, hidden), nn.GELU(), nn.Dropout(dropout), nn.Linear(hidden, dim)
        )


class CrossAttentionBlock(nn.Module):
    """``q + CrossAttn(LN(q), LN(context))`` then ``+ FFN``."""

    def __init__(self, *, dim: int, heads: int, ffn_ratio: float = 4.0, dropout: float = 0.0) -> None:
        super().__init__()
        self.norm_q = nn.LayerNorm(dim)
        self.norm_kv = nn.LayerNorm(dim)
        self.attn = Attention(dim=dim, heads=heads, dropout=dropout)
        self.ffn = FeedForward(dim=dim, ratio=ffn_ratio, dropout=dropout)

    def forward(self, query, context, mask=None, query_pos=None):
        """``query_pos`` (optional, broadcast to ``query``): added to the normalised query where it attends, not to what
        it carries on (DETR's query positional embedding)."""
        normed = self.norm_q(query) if query_pos is None else self.norm_q(query) + query_pos
        query = query + self.attn(normed, self.norm_kv(context), mask)
        return query + self.ffn(query)


class DecoderLayer(nn.Module):
    """Query self-attention (optional ``(Q, Q)`` mask), cross-attention to the context, FFN (Q-Former layer)."""

    def __init__(self, *, dim: int, heads: int, ffn_ratio: float = 4.0, dropout: float = 0.0) -> None:
        super().__init__()
        self.norm_self = nn.LayerNorm(dim)
        self.self_attn = Attention(dim=dim, heads=heads, dropout=dropout)
        self.cross = CrossAttentionBlock(dim=dim, heads=heads, ffn_ratio=ffn_ratio, dropout=dropout)

    def forward(self, query, context, mask=None, self_mask=None, query_pos=None):
        """``query_pos`` (optional ``(Q, C)`` or ``(B, Q, C)``): each query's embedding, added where it attends (its
        self-attention's queries and keys, its cross-attention's queries) in every layer, as DETR does, so queries
        that carry the same content still attend as themselves."""
        normed = self.norm_self(query)
        sm = None if self_mask is None else self_mask[None].expand(query.shape[0], -1, -1)
        placed = normed if query_pos is None else normed + query_pos
        query = query + self.self_attn(placed, placed, sm)
        return self.cross(query, context, mask, query_pos)


def unit_coordinates(coords: torch.Tensor, grid: tuple[int, int]) -> torch.Tensor:
    """Grid cells ``(N, 2)`` [row, col] (centres at integers) -> ``(N, 2)`` in [0, 1] of the grid's extent."""
    scale = coords.new_tensor([max(grid[0], 1), max(grid[1], 1)])
    return (coords + 0.5) / scale


def fourier_frequencies(count: int) -> torch.Tensor:
    """``(count,)`` angular frequencies ``pi * 2^k`` of :func:`fourier_features`."""
    return math.pi * 2.0 ** torch.arange(count, dtype=torch.float32)


def fourier_features(unit: torch.Tensor, freqs: torch.Tensor) -> torch.Tensor:
    """``(N, 2)`` coordinates in [0, 1] -> ``(N, 4F)`` sin / cos at the ``F`` angular frequencies."""
    angles = unit[..., None] * freqs  # (N, 2, F)
    return torch.cat((angles.sin(), angles.cos()), dim=-1).flatten(1)


class TokenInput(nn.Module):
    """Scene tokens ``(B, N, in_dim)`` -> bridge width, plus a modality embedding and a grid-position embedding.

    Positions are each token's grid (row, col) normalised by its grid size, through Fourier features,
    so the same module works for any grid size.
    """

    def __init__(self, *, in_dim: int, dim: int, frequencies: int = 8) -> None:
        super().__init__()
        self.proj = nn.Linear(in_dim, dim)
        self.modality = nn.Embedding(2, dim)
        self.register_buffer("freqs", fourier_frequencies(frequencies), persistent=False)
        self.position = nn.Linear(4 * frequencies, dim)
        self.norm = nn.LayerNorm(dim)
        # small embeddings at init (ViT's 0.02): nn.Embedding's N(0, 1) and the Fourier projection otherwise
        # swamp the content before the LayerNorm (docs/experiments.md)
        nn.init.normal_(self.modality.weight, std=0.02)
        with torch.no_grad():
            self.position.weight.mul_(0.1)
            self.position.bias.zero_()

    def encode_positions(self, coords: torch.Tensor, grid: tuple[int, int]) -> torch.Tensor:
        """``coords (N, 2)`` [row, col] -> ``(N, dim)``."""
        return self.position(fourier_features(unit_coordinates(coords, grid), self.freqs))

    def forward(self, scene) -> tuple[torch.Tensor, torch.Tensor]:
        """Returns ``(lidar (B, N_l, dim), camera (B, N_c, dim))``."""
        lidar = self.proj(scene.lidar_tokens) + self.modality.weight[0]
        lidar = lidar + self.encode_positions(scene.lidar_coords.to(lidar.dtype), scene.lidar_grid)
        camera = self.proj(scene.camera_tokens) + self.modality.weight[1]
        camera = camera + self.encode_positions(scene.camera_coords.to(camera.dtype), scene.camera_grid)
        return self.norm(lidar), self.norm(camera)


def projector(*, in_dim: int, out_dim: int) -> nn.Sequential:
    """LLaVA's ``mlp2x_gelu``: Linear -> GELU -> Linear, hidden width ``out_dim``."""
    return nn.Sequential(nn.Linear(in_dim, out_dim), nn.GELU(), nn.Linear(out_dim, out_dim))
