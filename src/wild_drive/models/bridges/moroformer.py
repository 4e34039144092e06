"""``moroformer``: Modality Routing Transformer with grouped queries (paper section III-B).

- Eq. 1: T tasks x K learnable queries, plus a learnable group embedding ``E_g`` per task.
- Eq. 2: the queries of the located tasks (the routed ones, plus ``located_tasks``) have fixed 3D reference points
  (:func:`.masks.reference_grid`, a fan inside the camera's view), projected onto the BEV and camera grids through the
  sample's calibration; ``M_i`` is the window around both projections.
- Eq. 3: the router (masked cross-attention inside ``M_i``, then an MLP on that and four availability flags) gives
  ``p_i = [p_l, p_c, p_lc]`` for the routed tasks; ``m_i = argmax p_i`` over the experts whose input is present.
  The other tasks use ``fixed_expert`` (``all``: every expert's branch, stacked as in phase 1).
- Eq. 4: three query decoders (self-attention over all queries, cross-attention, FFN) over ``F'_l``, ``F'_c`` and
  ``F'_lc``; every expert decodes every query over every valid token of its modality set ("CrossAttn(Q_D^m, F'_m)").
- Eq. 5: per task and branch the branch's queries are compressed to S tokens (:mod:`.compression`), giving
  ``[S_D^l ; S_D^c ; S_D^lc]`` task after task (``T * 3 * S`` tokens), then an MLP to ``d_llm``. A branch with no
  query, or whose modality is absent, gives tokens with mask False.

Departures from the paper, each an option with its own row (docs/architecture.md, "MoRo-Former variants"):
``expert_windows`` (the experts' cross-attention of a located query kept inside its eq.-2 window, not only the
router's), ``self_attention="task"`` (queries attend to their own task's queries only), ``query_identity`` (a learned
embedding per query added wherever it attends, DETR's query positions), ``compression="none"`` (every query a token).

``routing`` (settable at any time): ``"all"`` (phase 1: every expert's output of every query, the branches stacked);
``"sampled"`` (phase-1 training: per sample, the stacked layout or one available expert for every routed query, the four
with equal chance, so the LLM also learns to read routed tokens before phase 2 freezes it); ``"hard"`` (phase 2 and
inference: each query keeps its assigned expert's output; in training the straight-through mix
``sum_m (onehot_m + p_m - sg(p_m)) y_m``, so a downstream loss reaches the router); ``"gumbel"`` (not in the paper:
FusionXDrive's routing trained end to end in phase 1, a hard Gumbel-softmax sample of ``p_i`` in training, with
:func:`switch_balance_loss`; argmax as ``"hard"`` in evaluation).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import torch
from torch import nn
from torch.nn import functional as F

from wild_drive.batch import TASKS
from wild_drive.models.bridges.base import Bridge, BridgeOutput
from wild_drive.models.bridges.compression import build_compression
from wild_drive.models.bridges.layers import CrossAttentionBlock, DecoderLayer, TokenInput, projector
from wild_drive.models.bridges.masks import local_mask, reference_grid
from wild_drive.registry import register

EXPERTS = ("lidar", "camera", "fusion")
LIDAR_EXPERT, CAMERA_EXPERT, FUSION_EXPERT = 0, 1, 2
ROUTING_MODES = ("all", "hard", "sampled", "gumbel")
SELF_ATTENTION = ("all", "task")  # every query attends to every query (the paper), or to its own task's only


def expert_availability(lidar_present: torch.Tensor, camera_present: torch.Tensor) -> torch.Tensor:
    """``(B, 3)`` bool: which experts have their input (fusion needs either modality)."""
    lidar, camera = lidar_present.bool(), camera_present.bool()
    return torch.stack((lidar, camera, lidar | camera), dim=-1)


def route_targets(lidar_present: torch.Tensor, camera_present: torch.Tensor) -> torch.Tensor:
    """Phase-2 labels (section III-D): LiDAR-only -> 0, camera-only -> 1, both -> 2; ``(B,)`` long.

    A sample with neither modality gets -100 (cross-entropy's ignore index).
    """
    lidar, camera = lidar_present.bool(), camera_present.bool()
    target = torch.full(lidar.shape, -100, dtype=torch.long, device=lidar.device)
    target[lidar & ~camera] = LIDAR_EXPERT
    target[camera & ~lidar] = CAMERA_EXPERT
    target[lidar & camera] = FUSION_EXPERT
    return target


def switch_balance_loss(route_logits: torch.Tensor, route_assignment: torch.Tensor) -> torch.Tensor:
    """The Switch Transformer's load-balancing loss over the routed queries: ``E * sum_e f_e P_e`` with ``f_e`` the share
    of queries assigned to expert e and ``P_e`` the mean router probability of e (1.0 when balanced, up to E when one
    expert takes every query with certainty). ``route_logits (B, Q_r, E)``, ``route_assignment (B, Q_r)``."""
    experts = route_logits.shape[-1]
    share = F.one_hot(route_assignment, experts).float().flatten(0, 1).mean(0)  # (E,)
    prob = route_logits.float().softmax(-1).flatten(0, 1).mean(0)  # (E,)
    return experts * (share * prob).sum()


@dataclass
class RoutedQueries:
    expert_outputs: torch.Tensor  # (B, 3, Q, C) every expert's decoding of every query
    route_logits: torch.Tensor  # (B, Q_r, 3) routed queries only
    assignment: torch.Tensor  # (B, Q) long expert per query (router's argmax or the task's fixed expert; -1: all)
    aggregated: torch.Tensor  # (B, Q, C) each query's assigned expert output (straight-through in hard training)
    branch_inputs: torch.Tensor  # (B, 3, Q, C) what each branch compresses
    branch_mask: torch.Tensor  # (B, 3, Q) bool, which queries each branch compresses
    available: torch.Tensor  # (B, 3) bool, which experts had their input


@register("bridge", "moroformer")
class MoRoFormer(Bridge):
    def __init__(
        self,
        *,
        in_dim: int,
        d_llm: int,
        dim: int = 256,
        heads: int = 8,
        tasks: Sequence[str] = TASKS,
        queries_per_task: int = 64,
        routed_tasks: Sequence[str] = ("terrain", "obstacle", "suggestion"),
        located_tasks: Sequence[str] | None = None,
        fixed_expert: str = "fusion",
        expert_layers: int = 2,
        router_layers: int = 1,
        compressed_tokens: int = 8,
        compression: str = "attention",
        window_lidar: float = 5.0,
        window_camera: float = 5.0,
        reference_x: Sequence[float] = (-10.0, 10.0),
        reference_y: Sequence[float] = (6.0, 36.0),
        reference_z: float = -1.7,
        reference_half_angle: float | None = 20.0,
        routing: str = "all",
        expert_windows: bool = False,
        self_attention: str = "all",
        query_identity: bool = False,
        ffn_ratio: float = 4.0,
        dropout: float = 0.0,
    ) -> None:
        super().__init__()
        self.tasks = tuple(tasks)
        unknown = sorted(set(routed_tasks) - set(self.tasks))
        if unknown:
            raise ValueError(f"moroformer: routed_tasks {unknown} are not among tasks {self.tasks}")
        if fixed_expert not in (*EXPERTS, "all"):
            raise ValueError(
                f"moroformer: fixed_expert (of the tasks not routed) must be one of {(*EXPERTS, 'all')}, "
                f"got {fixed_expert!r}"
            )
        if self_attention not in SELF_ATTENTION:
            raise ValueError(f"moroformer: self_attention must be one of {SELF_ATTENTION}, got {self_attention!r}")
        self.expert_windows, self.self_attention = bool(expert_windows), self_attention
        self.routed_tasks = tuple(t for t in self.tasks if t in routed_tasks)
        located = self.routed_tasks if located_tasks is None else tuple(located_tasks)
        unlocated = sorted(set(self.routed_tasks) - set(located))
        if unlocated or sorted(set(located) - set(self.tasks)):
            raise ValueError(
                f"moroformer: located_tasks {list(located)} must be among tasks {self.tasks} and include every "
                f"routed task (missing {unlocated}): a routed query needs a reference point"
            )
        self.located_tasks = tuple(t for t in self.tasks if t in located)
        self.in_dim, self.d_llm, self.dim = int(in_dim), int(d_llm), int(dim)
        self.queries_per_task, self.compressed_tokens = int(queries_per_task), int(compressed_tokens)
        self.window_lidar, self.window_camera = float(window_lidar), float(window_camera)
        self.routing = routing
        num_tasks, k = len(self.tasks), self.queries_per_task
        self.num_queries = num_tasks * k
        self.num_tokens = num_tasks * len(EXPERTS) * self.compressed_tokens

        self.queries = nn.Parameter(torch.randn(self.num_queries, dim) * 0.02)  # (T*K, C)
        self.group_embed = nn.Parameter(torch.randn(num_tasks, dim) * 0.02)  # E_g (T, C)
        # (Q, C) each query's identity where it attends, in every layer (DETR's query positions); None: off
        self.query_pos = nn.Parameter(torch.randn(self.num_queries, dim)) if query_identity else None
        self.inputs = TokenInput(in_dim=in_dim, dim=dim)
        self.experts = nn.ModuleList(
            nn.ModuleList(
                DecoderLayer(dim=dim, heads=heads, ffn_ratio=ffn_ratio, dropout=dropout) for _ in range(expert_layers)
            )
            for _ in EXPERTS
        )
        self.router_blocks = nn.ModuleList(
            CrossAttentionBlock(dim=dim, heads=heads, ffn_ratio=ffn_ratio, dropout=dropout)
            for _ in range(router_layers)
        )
        self.router_head = nn.Sequential(
            nn.LayerNorm(dim + 4), nn.Linear(dim + 4, dim), nn.GELU(), nn.Linear(dim, len(EXPERTS))
        )
        self.compress = build_compression(
            compression,
            tasks=num_tasks,
            branches=len(EXPERTS),
            queries=k,
            tokens=self.compressed_tokens,
            dim=dim,
            heads=heads,
            ffn_ratio=ffn_ratio,
            dropout=dropout,
        )
        self.out_norm = nn.LayerNorm(dim)
        self.to_llm = projector(in_dim=dim, out_dim=d_llm)  # eq. 5's MLPs

        task_of_query = torch.arange(num_tasks).repeat_interleave(k)  # (Q,)
        routed = torch.tensor([self.tasks[t] in self.routed_tasks for t in task_of_query.tolist()])
        located_q = torch.tensor([self.tasks[t] in self.located_tasks for t in task_of_query.tolist()])
        # -1: routed (the router decides) or in every branch (fixed_expert "all")
        fixed_assignment = torch.tensor(
            [
                -1 if self.tasks[t] in self.routed_tasks or fixed_expert == "all" else EXPERTS.index(fixed_expert)
                for t in task_of_query.tolist()
            ]
        )
        fixed_membership = torch.zeros(len(EXPERTS), self.num_queries, dtype=torch.bool)  # (3, Q)
        not_routed = ~routed
        if fixed_expert == "all":
            fixed_membership[:, not_routed] = True
        else:
            fixed_membership[EXPERTS.index(fixed_expert), not_routed] = True
        grid = reference_grid(
            k, x_range=reference_x, y_range=reference_y, z=reference_z, half_angle_deg=reference_half_angle
        )  # (K, 3)
        self.register_buffer("task_of_query", task_of_query, persistent=False)
        self.register_buffer("routed_query_index", routed.nonzero().squeeze(1), persistent=False)  # (Q_r,)
        self.register_buffer("fixed_assignment", fixed_assignment, persistent=False)
        self.register_buffer("fixed_membership", fixed_membership, persistent=False)
        self.register_buffer("located_query_index", located_q.nonzero().squeeze(1), persistent=False)  # (Q_loc,)
        # where each routed query sits among the located ones
        self.register_buffer("routed_in_located", routed[located_q].nonzero().squeeze(1), persistent=False)  # (Q_r,)
        self.register_buffer(
            "reference_points", grid.repeat(len(self.located_tasks), 1), persistent=False
        )  # (Q_loc, 3)
        within_task = task_of_query[:, None] == task_of_query[None, :]  # (Q, Q)
        self.register_buffer("self_mask", within_task if self_attention == "task" else None, persistent=False)
        token_task = torch.tensor([TASKS.index(t) if t in TASKS else -1 for t in self.tasks])
        self.register_buffer(
            "token_task", token_task.repeat_interleave(len(EXPERTS) * self.compressed_tokens), persistent=False
        )  # (N,)
        self.register_buffer("route_task", token_task[task_of_query[routed]], persistent=False)  # (Q_r,)

    @property
    def routing(self) -> str:
        return self._routing

    @routing.setter
    def routing(self, mode: str) -> None:
        if mode not in ROUTING_MODES:
            raise ValueError(f"moroformer: routing must be one of {ROUTING_MODES}, got {mode!r}")
        self._routing = mode

    def router_parameters(self) -> list[nn.Parameter]:
        """What phase 2 trains (the routing function); everything else stays frozen."""
        return [*self.router_blocks.parameters(), *self.router_head.parameters()]

    def grouped_queries(self) -> torch.Tensor:
        """Eq. 1: ``(Q, C)`` queries plus their task's group embedding."""
        return self.queries + self.group_embed[self.task_of_query]

    def project_references(self, scene) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """pi_l and pi_c of the located queries' points: BEV ``(B, Q_loc, 2)``, camera ``(B, Q_loc, 2)``, in front ``(B, Q_loc)``."""
        points = self.reference_points[None].expand(scene.batch_size, -1, -1).to(scene.cam_K.dtype)  # (B, Q_loc, 3)
        camera_centres, visible = scene.project_to_camera(points)
        return scene.project_to_bev(points), camera_centres, visible

    def local_windows(self, scene) -> torch.Tensor:
        """Eq. 2 for the located queries of every sample, AND the tokens' validity: ``(B, Q_loc, N_l + N_c)``."""
        bev, camera_centres, visible = self.project_references(scene)
        mask = local_mask(
            bev_centres=bev,
            lidar_coords=scene.lidar_coords,
            window_lidar=self.window_lidar,
            camera_centres=camera_centres,
            camera_visible=visible,
            camera_coords=scene.camera_coords,
            window_camera=self.window_camera,
        )
        return mask & scene.fused_valid[:, None]

    def router_mask(self, scene) -> torch.Tensor:
        """Eq. 2 for the routed queries: ``(B, Q_r, N_l + N_c)``."""
        return self.local_windows(scene)[:, self.routed_in_located]

    def expert_masks(self, scene, local: torch.Tensor) -> tuple[torch.Tensor, ...]:
        """Key masks of the three experts: every valid token of ``F'_l``, ``F'_c``, ``F'_lc`` (``(B, N_m)``, eq. 4);
        with ``expert_windows`` ``(B, Q, N_m)``, each located query only its eq.-2 window ``local (B, Q_loc, N_l + N_c)``
        in that expert's modality (the other tasks every valid token)."""
        valids = (scene.lidar_valid, scene.camera_valid, scene.fused_valid)
        if not self.expert_windows:
            return valids
        n_l = scene.num_lidar
        masks = []
        for valid, window in zip(valids, (local[..., :n_l], local[..., n_l:], local)):
            full = valid[:, None].expand(-1, self.num_queries, -1).clone()  # (B, Q, N_m)
            full[:, self.located_query_index] = window
            masks.append(full)
        return tuple(masks)

    def route(self, scene, queries: torch.Tensor, fused: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """Routed queries ``(B, Q_r, C)`` and their windows ``mask (B, Q_r, N_l + N_c)`` -> router logits ``(B, Q_r, 3)``."""
        hidden = queries
        for block in self.router_blocks:
            hidden = block(hidden, fused, mask)
        n_l = scene.num_lidar
        flags = torch.stack(
            (
                scene.lidar_present[:, None].expand_as(mask[..., 0]),
                scene.camera_present[:, None].expand_as(mask[..., 0]),
                mask[..., :n_l].any(-1),
                mask[..., n_l:].any(-1),
            ),
            dim=-1,
        ).to(hidden.dtype)  # (B, Q_r, 4)
        return self.router_head(torch.cat((hidden, flags), dim=-1))

    def route_and_decode(self, scene) -> RoutedQueries:
        batch = scene.batch_size
        lidar, camera = self.inputs(scene)  # (B, N_l, C), (B, N_c, C)
        fused = torch.cat((lidar, camera), dim=1)  # (B, N_l + N_c, C)
        queries = self.grouped_queries()[None].expand(batch, -1, -1)  # (B, Q, C)
        local = self.local_windows(scene)  # (B, Q_loc, N_l + N_c)

        outputs = []
        for expert, context, valid in zip(self.experts, (lidar, camera, fused), self.expert_masks(scene, local)):
            hidden = queries
            for layer in expert:
                hidden = layer(hidden, context, valid, self.self_mask, self.query_pos)
            outputs.append(hidden)
        expert_outputs = torch.stack(outputs, dim=1)  # (B, 3, Q, C)

        logits = self.route(
            scene, queries[:, self.routed_query_index], fused, local[:, self.routed_in_located]
        )  # (B, Q_r, 3)
        available = expert_availability(scene.lidar_present, scene.camera_present)  # (B, 3)
        choosable = logits.masked_fill(
            ~available[:, None], float("-inf")
        )  # an absent modality's expert is never chosen
        sampling = self.routing == "gumbel" and self.training and torch.is_grad_enabled()
        if sampling:  # Gumbel-max: a sample of p_i (FusionXDrive's end-to-end routing; argmax at inference)
            gumbel = -torch.empty_like(choosable).exponential_().log()
            choosable = choosable + gumbel
        choice = choosable.argmax(-1)  # (B, Q_r)
        assignment = self.fixed_assignment[None].expand(batch, -1).clone()
        assignment[:, self.routed_query_index] = choice  # (B, Q)
        weights = self.membership(assignment).to(expert_outputs.dtype)  # (B, 3, Q)
        if self.routing in ("hard", "gumbel") and self.training and torch.is_grad_enabled():
            # straight-through: value = the assigned expert's output, gradient = softmax-weighted mix,
            # so dL/dp_m compares every expert's output at the query's slot
            probs = choosable.softmax(-1).nan_to_num(0.0).permute(0, 2, 1)  # (B, 3, Q_r)
            weights = weights.clone()
            weights[:, :, self.routed_query_index] = weights[:, :, self.routed_query_index] + probs - probs.detach()
        aggregated = (expert_outputs * weights[..., None]).sum(1)  # (B, Q, C); a task in every branch: their sum

        if self.routing == "all":
            branch_mask = torch.ones_like(weights, dtype=torch.bool)
            branch_inputs = expert_outputs
        elif self.routing == "sampled":
            branch_mask = self.sampled_branches(available)  # (B, 3, Q)
            branch_inputs = expert_outputs * branch_mask[..., None].to(expert_outputs.dtype)
        else:  # hard, gumbel
            branch_mask = self.membership(assignment)
            branch_inputs = self.hard_branches(expert_outputs, aggregated, weights)
        branch_mask = branch_mask & available[:, :, None]
        return RoutedQueries(expert_outputs, logits, assignment, aggregated, branch_inputs, branch_mask, available)

    def membership(self, assignment: torch.Tensor) -> torch.Tensor:
        """``(B, 3, Q)`` bool branches of a hard ``assignment (B, Q)``: a query's expert's, or for -1 (a task not
        routed, ``fixed_expert="all"``) every branch."""
        chosen = F.one_hot(assignment.clamp(min=0), len(EXPERTS)).permute(0, 2, 1).bool()  # (B, 3, Q)
        return torch.where((assignment >= 0)[:, None], chosen, self.fixed_membership[None])

    def hard_branches(
        self, expert_outputs: torch.Tensor, aggregated: torch.Tensor, weights: torch.Tensor
    ) -> torch.Tensor:
        """``(B, 3, Q, C)`` what each branch compresses under hard routing: a routed query's aggregated output in its
        expert's branch (the straight-through value), a query not routed its branches' own outputs."""
        routed = self.routed_query_index
        inputs = expert_outputs * weights.detach()[..., None]  # (B, 3, Q, C)
        inputs[:, :, routed] = aggregated[:, None, routed] * weights.detach()[:, :, routed, None]
        return inputs

    def with_expert(self, routed: RoutedQueries, expert: int) -> BridgeOutput:
        """The LLM's tokens with every routed query hard-assigned to ``expert`` (the fixed tasks keep theirs), from
        decoded queries (:meth:`route_and_decode`): what the LLM reads if the router chose that expert everywhere."""
        assignment = routed.assignment.clone()
        assignment[:, self.routed_query_index] = expert  # (B, Q)
        member = self.membership(assignment)  # (B, 3, Q)
        branch_inputs = routed.expert_outputs * member[..., None].to(routed.expert_outputs.dtype)  # (B, 3, Q, C)
        forced = RoutedQueries(
            routed.expert_outputs,
            routed.route_logits,
            assignment,
            branch_inputs.sum(1),
            branch_inputs,
            member & routed.available[:, :, None],
            routed.available,
        )
        return self.output(forced)

    def sampled_branches(self, available: torch.Tensor) -> torch.Tensor:
        """``(B, 3, Q)`` bool branch membership of the ``"sampled"`` mode (global torch RNG)."""
        batch, experts = available.shape
        pick = torch.randint(experts + 1, (batch,), device=available.device)  # 0..2 one expert, 3: all branches
        usable = torch.cat((available, available.new_ones(batch, 1)), dim=1).gather(1, pick[:, None]).squeeze(1)
        pick = torch.where(usable, pick, experts)
        assignment = self.fixed_assignment[None].expand(batch, -1).clone()
        assignment[:, self.routed_query_index] = pick.clamp(max=experts - 1)[:, None]
        single = self.membership(assignment)  # (B, 3, Q)
        return torch.where((pick == experts)[:, None, None], torch.ones_like(single), single)

    def compress_branches(self, routed: RoutedQueries) -> tuple[torch.Tensor, torch.Tensor]:
        """Per task and branch, that branch's queries -> S tokens: ``(B, T*3*S, C)`` and mask."""
        batch = routed.branch_inputs.shape[0]
        num_tasks, k, s, e = len(self.tasks), self.queries_per_task, self.compressed_tokens, len(EXPERTS)
        values = routed.branch_inputs.view(batch, e, num_tasks, k, self.dim).transpose(1, 2)  # (B, T, 3, K, C)
        mask = routed.branch_mask.view(batch, e, num_tasks, k).transpose(1, 2)  # (B, T, 3, K)
        compressed = self.compress(values, mask)  # (B, T, 3, S, C)
        token_mask = self.compress.token_mask(mask).reshape(batch, num_tasks * e * s)
        return compressed.reshape(batch, num_tasks * e * s, self.dim), token_mask

    def forward(self, scene) -> BridgeOutput:
        return self.output(self.route_and_decode(scene))

    def output(self, routed: RoutedQueries) -> BridgeOutput:
        """Compression and the eq.-5 MLP of decoded queries (:meth:`route_and_decode`): the LLM's tokens."""
        compressed, mask = self.compress_branches(routed)  # (B, N, C), (B, N)
        tokens = self.to_llm(self.out_norm(compressed)) * mask[..., None].to(compressed.dtype)  # (B, N, d_llm)
        return BridgeOutput(
            tokens=tokens,
            mask=mask,
            route_logits=routed.route_logits,
            route_assignment=routed.assignment[:, self.routed_query_index],
            token_task=self.token_task,
            route_task=self.route_task,
        )
