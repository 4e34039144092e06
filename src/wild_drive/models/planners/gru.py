"""The paper's planner (section III-C, after GenAD): ``s`` -> two MLP layers -> ``z`` -> GRU rollout.

    z = MLP(s)                                  # action latent (B, latent)
    y_t = GRU([z_m, y_{t-1}, dt_t], h_{t-1})    # one step per horizon, mode m's latent z_m = z + e_m
    waypoint_t = waypoint_{t-1} + head(h_t)     # (B, M, T, 2); the M mode scores by a head on z
Loss: winner-takes-all squared L2 (the paper's L_waypoint) plus cross-entropy on the mode scores.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn

from wild_drive.batch import HORIZONS_S
from wild_drive.models.planners.base import Planner, check_context, context_mlp
from wild_drive.models.planners.losses import winner_takes_all
from wild_drive.registry import register


@register("planner", "gru")
class GRUPlanner(Planner):
    def __init__(
        self,
        *,
        context_dim: int,
        horizons: Sequence[float] = HORIZONS_S,
        num_modes: int = 6,
        latent_dim: int = 256,
        hidden_dim: int = 256,
        classification_weight: float = 1.0,
        dropout: float = 0.0,
    ) -> None:
        super().__init__(context_dim=context_dim, horizons=horizons, num_modes=num_modes)
        self.classification_weight = float(classification_weight)
        self.to_latent = context_mlp(context_dim, hidden_dim, latent_dim, dropout=dropout)
        self.mode_embedding = nn.Parameter(torch.randn(num_modes, latent_dim) * 0.02)
        self.initial_state = nn.Linear(latent_dim, hidden_dim)
        self.cell = nn.GRUCell(latent_dim + 3, hidden_dim)  # input: z_m, previous waypoint (2), dt (1)
        self.step_head = nn.Linear(hidden_dim, 2)
        # the mode scores from the context alone: a linear score of z + e_m is w.z + w.e_m, whose softmax over the modes
        # drops w.z, so every frame would get the same scores
        self.score_head = nn.Linear(latent_dim, num_modes)
        gaps = torch.diff(torch.tensor((0.0,) + self.horizons))
        self.register_buffer("time_steps", gaps, persistent=False)  # (T,) seconds between horizons

    def forward(self, context: torch.Tensor) -> dict[str, torch.Tensor]:
        check_context(self, context)
        batch, modes = context.shape[0], self.num_modes
        shared = self.to_latent(context)  # (B, latent)
        latent = shared[:, None] + self.mode_embedding  # (B, M, latent)
        flat = latent.reshape(batch * modes, -1)  # (B*M, latent)
        state = torch.tanh(self.initial_state(flat))  # (B*M, hidden)
        point = flat.new_zeros(batch * modes, 2)
        points = []
        for dt in self.time_steps:  # the T horizons, one GRU step each
            step_input = torch.cat([flat, point, dt.expand(batch * modes, 1)], dim=-1)
            state = self.cell(step_input, state)
            point = point + self.step_head(state) * dt  # displacement scales with the time gap
            points.append(point)
        trajs = torch.stack(points, dim=1).reshape(batch, modes, len(self.horizons), 2)  # (B, M, T, 2)
        return {"trajs": trajs, "logits": self.score_head(shared)}  # logits (B, M)

    def loss(self, pred: dict[str, torch.Tensor], target: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        return winner_takes_all(pred, target, mask, classification_weight=self.classification_weight)
