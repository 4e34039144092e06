"""``mlp``: LLaVA-style projector, the "no query" baseline: pooled grid tokens -> MLP -> ``d_llm``.

Each modality's grid is average-pooled by its own factor (``lidar_pool``, ``camera_pool``) to cut the
token count, then LLaVA's ``mlp2x_gelu`` maps every pooled token. Output: ``[pooled F_l ; pooled F_c]``;
tokens of an absent modality keep their place with mask False.
"""

from __future__ import annotations

import torch
from torch.nn import functional as F

from wild_drive.models.bridges.base import Bridge, BridgeOutput
from wild_drive.models.bridges.layers import projector
from wild_drive.registry import register


def pool_grid(tokens: torch.Tensor, grid: tuple[int, int], factor: int) -> torch.Tensor:
    """``(B, H*W, D)`` row-major tokens -> ``(B, ceil(H/f)*ceil(W/f), D)`` average-pooled."""
    batch, num, dim = tokens.shape
    if num == 0 or factor == 1:
        return tokens
    image = tokens.transpose(1, 2).reshape(batch, dim, grid[0], grid[1])
    pooled = F.avg_pool2d(image, factor, stride=factor, ceil_mode=True)
    return pooled.flatten(2).transpose(1, 2)


@register("bridge", "mlp")
class MLPProjector(Bridge):
    def __init__(self, *, in_dim: int, d_llm: int, lidar_pool: int = 2, camera_pool: int = 2) -> None:
        super().__init__()
        if lidar_pool < 1 or camera_pool < 1:
            raise ValueError(f"mlp: pool factors must be >= 1, got lidar_pool={lidar_pool}, camera_pool={camera_pool}")
        self.lidar_pool, self.camera_pool = int(lidar_pool), int(camera_pool)
        self.mlp = projector(in_dim=in_dim, out_dim=d_llm)

    def forward(self, scene) -> BridgeOutput:
        lidar = pool_grid(scene.lidar_tokens, scene.lidar_grid, self.lidar_pool)  # (B, N_l', D)
        camera = pool_grid(scene.camera_tokens, scene.camera_grid, self.camera_pool)  # (B, N_c', D)
        mask = torch.cat(
            (
                scene.lidar_present[:, None].expand(-1, lidar.shape[1]),
                scene.camera_present[:, None].expand(-1, camera.shape[1]),
            ),
            dim=1,
        )
        tokens = self.mlp(torch.cat((lidar, camera), dim=1))  # (B, N_l' + N_c', d_llm)
        return BridgeOutput(tokens=tokens * mask[..., None].to(tokens.dtype), mask=mask)
