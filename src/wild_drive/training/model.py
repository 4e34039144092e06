"""``WildDrive``: the components of one experiment, built from the registry, wired as in Fig. 2.

    camera / LiDAR encoders -> SceneFeatures -> bridge (MoRo-Former, Q-Former, MLP) -> LLM
    -> planning-token state ``s`` -> planner

A slot head built with ``llm_tokens`` (not in the paper) appends one token per caption slot to what the LLM reads
(:meth:`WildDrive.with_slot_tokens`).

Baselines are the same class with components left out by config: ``lidar_encoder: null``
(camera-only), ``camera_encoder: null`` (LiDAR-only), ``llm: null`` (a classical planner on pooled
encoder features, no captions).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import torch
from torch import nn

from wild_drive import registry
from wild_drive.batch import Batch
from wild_drive.models.heads.base import slot_targets


@dataclass
class StepOutput:
    planner: dict[str, torch.Tensor]          # trajs (B, M, T, 2), logits (B, M)
    losses: dict[str, torch.Tensor]           # text, waypoint, slots, scene_slots (those that apply)
    route_logits: torch.Tensor | None = None  # (B, Q, 3)
    route_assignment: torch.Tensor | None = None


ENCODER_WARMUP_NEEDS = ("the encoder warm-up (phase1_encoder_epochs) needs a scene_slot_head, a freespace_head or an "
                        "obstacle_head (its only losses)")


def pool_scene(scene) -> torch.Tensor:
    """(B, D) masked mean of the valid fused tokens: the classical planners' context."""
    tokens, valid = scene.fused_tokens, scene.fused_valid.float()  # (B, N, D), (B, N)
    return (tokens * valid[..., None]).sum(1) / valid.sum(1, keepdim=True).clamp(min=1.0)


def append_tokens(bridged, extra: torch.Tensor, extra_task: torch.Tensor):
    """``BridgeOutput`` with ``extra (B, S, d_llm)`` appended after its tokens (always attended); ``extra_task (S,)``
    names their tasks in ``token_task`` where the bridge names its own."""
    tokens = torch.cat((bridged.tokens, extra.to(bridged.tokens.dtype)), dim=1)  # (B, N + S, d_llm)
    mask = torch.cat((bridged.mask, bridged.mask.new_ones(extra.shape[:2])), dim=1)  # (B, N + S)
    token_task = None if bridged.token_task is None else torch.cat((bridged.token_task, extra_task.to(bridged.token_task.device)))
    return replace(bridged, tokens=tokens, mask=mask, token_task=token_task)


def _maybe_build(kind: str, cfg: Any, **extra: Any) -> nn.Module | None:
    if cfg is None or (hasattr(cfg, "get") and cfg.get("name") is None):
        return None
    return registry.build(kind, cfg, **extra)


class WildDrive(nn.Module):
    def __init__(
        self,
        *,
        camera_encoder: Any,
        lidar_encoder: Any,
        bridge: Any,
        llm: Any,
        planner: Any,
        model_dim: int,
        slot_head: Any = None,
        scene_slot_head: Any = None,
        freespace_head: Any = None,
        obstacle_head: Any = None,
    ) -> None:
        super().__init__()
        self.camera_encoder = _maybe_build("camera_encoder", camera_encoder)
        self.lidar_encoder = _maybe_build("lidar_encoder", lidar_encoder)
        widths = {e.out_dim for e in (self.camera_encoder, self.lidar_encoder) if e is not None}
        if not widths:
            raise ValueError("an experiment needs at least one of camera_encoder / lidar_encoder")
        if widths != {model_dim}:
            raise ValueError(f"encoder widths {sorted(widths)} must both equal model_dim={model_dim} (D of F'_lc)")
        self.llm = _maybe_build("llm", llm)
        if self.llm is not None:
            self.bridge = _maybe_build("bridge", bridge, in_dim=model_dim, d_llm=self.llm.hidden_size)
            if self.bridge is None:
                raise ValueError("an LLM needs a bridge (bridge=moroformer | qformer | mlp)")
            context_dim = self.llm.hidden_size
        else:
            self.bridge = None  # classical planner: pooled encoder features, no captions
            context_dim = model_dim
        self.planner = registry.build("planner", planner, context_dim=context_dim)
        # optional L_slots on the tokens the LLM reads (the bridge's; the fused scene tokens without an LLM)
        self.slot_head = _maybe_build("slot_head", slot_head, in_dim=context_dim)
        if hasattr(self.slot_head, "bind_llm"):  # a head that scores values with the LLM's word embeddings
            if self.llm is None:
                raise ValueError(f"slot_head={slot_head.get('name')} reads the LLM's word embeddings: the experiment has no LLM")
            self.slot_head.bind_llm(self.llm)
        # optional L_scene_slots on the fused encoder tokens F'_lc (before the bridge); its slot tokens for the LLM
        # (llm_tokens) are the LLM's width
        writes_tokens = self.llm is not None and hasattr(scene_slot_head, "get") and scene_slot_head.get("llm_tokens")
        self.scene_slot_head = _maybe_build("slot_head", scene_slot_head, in_dim=model_dim,
                                            **({"token_dim": self.llm.hidden_size} if writes_tokens else {}))
        feeding = [key for key, head in (("slot_head", self.slot_head), ("scene_slot_head", self.scene_slot_head))
                   if head is not None and head.feeds_llm]
        if feeding and self.llm is None:
            raise ValueError(f"{feeding[0]}.llm_tokens writes tokens for the LLM: the experiment has no LLM")
        if len(feeding) > 1:
            raise ValueError("slot_head and scene_slot_head both set llm_tokens: one head writes the LLM's slot tokens")
        # optional L_freespace: the road fraction of each encoder cell (batches with a gt_image mask)
        self.freespace_head = _maybe_build("freespace_head", freespace_head, in_dim=model_dim)
        # optional L_obstacle: the BEV cell of the labelled obstacle (batches with its location)
        self.obstacle_head = _maybe_build("obstacle_head", obstacle_head, in_dim=model_dim)

    # ---------------------------------------------------------------- pieces
    def encode(self, batch: Batch):
        from wild_drive.models.scene import encode_scene

        scene = encode_scene(self.camera_encoder, self.lidar_encoder, batch)
        if getattr(self.bridge, "proposal_tasks", ()):  # only a bridge that places queries at its peaks reads it
            scene.bev_heatmap = self.obstacle_heatmap(scene)
        return scene

    def obstacle_heatmap(self, scene) -> torch.Tensor | None:
        """``(B, N_l)`` the obstacle head's cell logits without the "no obstacle" one, detached (proposals only:
        ``L_obstacle`` alone trains the head); None without the head or a LiDAR encoder."""
        if self.obstacle_head is None or not scene.num_lidar:
            return None
        with torch.no_grad():
            return self.obstacle_head(scene)[:, :-1]

    @property
    def routed(self) -> bool:
        """Whether the bridge has a modality router (MoRo-Former): phase 2 applies."""
        return self.bridge is not None and hasattr(self.bridge, "router_parameters")

    def set_routing(self, mode: str) -> None:
        if self.routed:
            self.bridge.routing = mode

    # ---------------------------------------------------------------- steps
    def forward(self, batch: Batch) -> StepOutput:
        """Teacher-forced pass: L_text on the caption, L_waypoint on the planner's output."""
        scene = self.encode(batch)
        losses: dict[str, torch.Tensor] = {}
        route_logits = route_assignment = None
        # (N_l + N_c, 3) where each encoder token lies, for the heads that read the encoder tokens
        positions = scene.token_positions() if self.slot_head is not None or self.scene_slot_head is not None else None
        token_logits = None  # the logits of the head that wrote the LLM's slot tokens, if one did
        if self.llm is not None:
            bridged = self.bridge(scene)
            prefix, token_logits = self.with_slot_tokens(scene, bridged, batch.labels, positions)
            out = self.llm(prefix.tokens, prefix.mask, list(batch.caption))
            losses["text"] = out.loss
            context = out.plan_state  # (B, d_llm)
            route_logits, route_assignment = bridged.route_logits, bridged.route_assignment
            read_tokens, read_mask, token_task, read_positions = bridged.tokens, bridged.mask, bridged.token_task, None
        else:
            context = pool_scene(scene)  # (B, D)
            read_tokens, read_mask, token_task, read_positions = scene.fused_tokens, scene.fused_valid, None, positions
        token_head = self.token_head  # None, or (it needs an LLM) the head whose logits token_logits are
        if token_head is not None and token_head is self.slot_head:  # it already read the bridge tokens
            losses["slots"] = self.slot_head.loss_from_logits(token_logits, batch.labels)
        elif self.slot_head is not None:
            losses["slots"] = self.slot_head.loss(read_tokens, read_mask, batch.labels, token_task, read_positions)
        scene_logits = token_logits if token_head is not None and token_head is self.scene_slot_head else None
        losses.update(self.encoder_head_losses(scene, batch, positions, scene_logits))
        pred = self.planner(context)
        losses["waypoint"] = self.planner.loss(pred, batch.waypoints, batch.waypoint_mask)
        return StepOutput(pred, losses, route_logits, route_assignment)

    @property
    def has_encoder_heads(self) -> bool:
        """Whether a head reads the encoder tokens directly (what the encoder warm-up trains)."""
        return any(h is not None for h in (self.scene_slot_head, self.freespace_head, self.obstacle_head))

    def encoder_head_losses(self, scene, batch: Batch, positions: torch.Tensor | None,
                            scene_logits: list[torch.Tensor] | None = None) -> dict[str, torch.Tensor]:
        """The losses of the heads that read the encoder tokens directly: ``L_scene_slots`` (from ``scene_logits``
        where the scene head already read them for the LLM), ``L_freespace``, ``L_obstacle`` (the last two only for
        batches with their targets)."""
        losses: dict[str, torch.Tensor] = {}
        if scene_logits is not None:
            losses["scene_slots"] = self.scene_slot_head.loss_from_logits(scene_logits, batch.labels)
        elif self.scene_slot_head is not None:
            losses["scene_slots"] = self.scene_slot_head.loss(scene.fused_tokens, scene.fused_valid, batch.labels,
                                                              positions=positions)
        for key, head in (("freespace", self.freespace_head), ("obstacle", self.obstacle_head)):  # dense targets
            loss = head.loss(scene, batch) if head is not None else None  # None: the batch has no target
            if loss is not None:
                losses[key] = loss
        return losses

    def encoder_losses(self, batch: Batch) -> dict[str, torch.Tensor]:
        """The encoder warm-up of phase 1 (``phase1_encoder_epochs``): only :meth:`encoder_head_losses`; neither the
        bridge, the LLM nor the planner runs."""
        if not self.has_encoder_heads:
            raise ValueError(ENCODER_WARMUP_NEEDS)
        scene = self.encode(batch)
        positions = scene.token_positions() if self.scene_slot_head is not None else None  # (N_l + N_c, 3)
        return self.encoder_head_losses(scene, batch, positions)

    @property
    def token_head(self):
        """The slot head that writes one token per slot for the LLM (``llm_tokens``), or None: ``slot_head`` reads
        the bridge's tokens, ``scene_slot_head`` the encoders'."""
        return next((h for h in (self.slot_head, self.scene_slot_head) if h is not None and h.feeds_llm), None)

    def bridge_for_llm(self, scene, labels=None) -> tuple[Any, list[torch.Tensor] | None]:
        """The prefix the LLM reads: the bridge's output, then the :attr:`token_head`'s per-slot tokens (then also its
        logits, S x ``(B, |vocab_s|)``, else None; :meth:`with_slot_tokens`)."""
        return self.with_slot_tokens(scene, self.bridge(scene), labels)

    def with_slot_tokens(self, scene, bridged, labels=None,
                         positions: torch.Tensor | None = None) -> tuple[Any, list[torch.Tensor] | None]:
        """``bridged`` with the :attr:`token_head`'s per-slot tokens appended, and that head's logits; ``bridged`` and
        None without one. ``labels`` (the batch's, in training) let the head write the true values instead of its own
        (``token_teacher_forcing``); no other head reads the appended tokens. ``positions``: ``scene.token_positions()``
        when the caller has them already (the head on the encoder tokens reads them)."""
        head = self.token_head
        if head is None:
            return bridged, None
        if head is self.slot_head:
            logits = head(bridged.tokens, bridged.mask, bridged.token_task)
        else:
            logits = head(scene.fused_tokens, scene.fused_valid,
                          positions=scene.token_positions() if positions is None else positions)
        targets = None
        if labels is not None and self.training:
            targets = slot_targets(labels, head.vocab).to(logits[0].device)  # (B, S)
        return append_tokens(bridged, head.value_tokens(logits, targets), head.slot_task), logits

    def route(self, batch: Batch):
        """Router logits only (phase 2): (B, Q, 3) over [LiDAR, camera, fusion]."""
        return self.bridge(self.encode(batch))

    @torch.no_grad()
    def predict(self, batch: Batch, max_new_tokens: int = 96) -> tuple[list[str] | None, dict[str, torch.Tensor], Any]:
        """Inference: greedy captions, then the planner on the planning-token state."""
        scene = self.encode(batch)
        if self.llm is None:
            return None, self.planner(pool_scene(scene)), None
        bridged, _ = self.bridge_for_llm(scene)
        texts, plan_state = self.llm.generate(bridged.tokens, bridged.mask, max_new_tokens=max_new_tokens)
        return texts, self.planner(plan_state), bridged
