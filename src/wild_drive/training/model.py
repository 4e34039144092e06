"""``WildDrive``: the components of one experiment, built from the registry, wired as in Fig. 2.

    camera / LiDAR encoders -> SceneFeatures -> bridge (MoRo-Former, Q-Former, MLP) -> LLM
    -> planning-token state ``s`` -> planner

The LLM reads the prompt and the bridge's tokens, nothing else: the auxiliary heads (slot heads, free-space and
obstacle heads) add losses, none of them writes into the LLM.

Baselines are the same class with components left out by config: ``lidar_encoder: null``
(camera-only), ``camera_encoder: null`` (LiDAR-only), ``llm: null`` (a classical planner on pooled
encoder features, no captions).
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass, replace
from typing import Any

import torch
from torch import nn

from wild_drive import registry
from wild_drive.batch import Batch
from wild_drive.models.bridges.moroformer import switch_balance_loss


@dataclass
class StepOutput:
    planner: dict[str, torch.Tensor]  # trajs (B, M, T, 2), logits (B, M)
    losses: dict[str, torch.Tensor]  # text, waypoint, slots, scene_slots (those that apply)
    route_logits: torch.Tensor | None = None  # (B, Q, 3)
    route_assignment: torch.Tensor | None = None


ENCODER_WARMUP_NEEDS = (
    "the encoder warm-up (phase1_encoder_epochs) needs a scene_slot_head, a freespace_head or an "
    "obstacle_head (its only losses)"
)


def pool_scene(scene) -> torch.Tensor:
    """(B, D) masked mean of the valid fused tokens: the classical planners' context."""
    tokens, valid = scene.fused_tokens, scene.fused_valid.float()  # (B, N, D), (B, N)
    return (tokens * valid[..., None]).sum(1) / valid.sum(1, keepdim=True).clamp(min=1.0)


def in_dtype_of(module: nn.Module, x: torch.Tensor) -> torch.Tensor:
    """``x`` in ``module``'s parameter dtype: an LLM kept in its snapshot's bf16 (``llm.dtype: auto``) hands its
    planning state to a float32 planner (outside autocast, e.g. ``trainer.precision=32-true``)."""
    param = next(module.parameters(), None)
    return x if param is None or not param.is_floating_point() else x.to(param.dtype)


BRIDGE_TOKENS = ("own", "shuffled")


def swap_bridge_tokens(bridged):
    """``BridgeOutput`` whose sample i carries the tokens (and mask) of sample ``(i + B // 2) mod B``: in a split read in
    order (a sequence's frames one after another) that is a frame of another sequence. What the captions still get
    right then, they did not read from the bridge (``bridge_tokens=shuffled`` in ``python -m wild_drive.eval``)."""
    batch = bridged.tokens.shape[0]
    if batch < 2:
        raise ValueError(
            "bridge_tokens=shuffled swaps the bridge tokens between samples: it needs batches of 2 or more"
        )
    order = (torch.arange(batch, device=bridged.tokens.device) + batch // 2) % batch
    return replace(bridged, tokens=bridged.tokens[order], mask=bridged.mask[order])


def component_seed(base: int, key: str) -> int:
    """The seed a component's initial weights are drawn from: the run's seed and the component's own key, so a row's
    bridge, LLM and planner start the same whichever other components the experiment has."""
    return (int(base) + zlib.crc32(key.encode())) % 2**63


def _maybe_build(kind: str, cfg: Any, *, seed: int, key: str | None = None, **extra: Any) -> nn.Module | None:
    if cfg is None or (hasattr(cfg, "get") and cfg.get("name") is None):
        return None
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(component_seed(seed, key or kind))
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
        seed = torch.initial_seed()  # each component draws from its own generator (component_seed)
        self.camera_encoder = _maybe_build("camera_encoder", camera_encoder, seed=seed)
        self.lidar_encoder = _maybe_build("lidar_encoder", lidar_encoder, seed=seed)
        widths = {e.out_dim for e in (self.camera_encoder, self.lidar_encoder) if e is not None}
        if not widths:
            raise ValueError("an experiment needs at least one of camera_encoder / lidar_encoder")
        if widths != {model_dim}:
            raise ValueError(f"encoder widths {sorted(widths)} must both equal model_dim={model_dim} (D of F'_lc)")
        self.llm = _maybe_build("llm", llm, seed=seed)
        if self.llm is not None:
            self.bridge = _maybe_build("bridge", bridge, seed=seed, in_dim=model_dim, d_llm=self.llm.hidden_size)
            if self.bridge is None:
                raise ValueError("an LLM needs a bridge (bridge=moroformer | qformer | mlp)")
            context_dim = self.llm.hidden_size
        else:
            self.bridge = None  # classical planner: pooled encoder features, no captions
            context_dim = model_dim
        self.planner = _maybe_build("planner", planner, seed=seed, context_dim=context_dim)
        if self.planner is None:
            raise ValueError("an experiment needs a planner (planner=gru | mtp | covernet | multipath)")
        # optional L_slots on the tokens the LLM reads (the bridge's; the fused scene tokens without an LLM)
        self.slot_head = _maybe_build("slot_head", slot_head, seed=seed, in_dim=context_dim)
        if hasattr(self.slot_head, "bind_llm"):  # a head that scores values with the LLM's word embeddings
            if self.llm is None:
                raise ValueError(
                    f"slot_head={slot_head.get('name')} reads the LLM's word embeddings: the experiment has no LLM"
                )
            self.slot_head.bind_llm(self.llm)
        # optional L_scene_slots on the fused encoder tokens F'_lc (before the bridge): a probe, it writes nothing for the LLM
        self.scene_slot_head = _maybe_build(
            "slot_head", scene_slot_head, seed=seed, key="scene_slot_head", in_dim=model_dim
        )
        # optional L_freespace: the road fraction of each encoder cell (batches with a gt_image mask)
        self.freespace_head = _maybe_build("freespace_head", freespace_head, seed=seed, in_dim=model_dim)
        # optional L_obstacle: the BEV cell of the labelled obstacle (batches with its location)
        self.obstacle_head = _maybe_build("obstacle_head", obstacle_head, seed=seed, in_dim=model_dim)

    # ---------------------------------------------------------------- pieces
    def encode(self, batch: Batch):
        """The fused scene tokens; a batch that carries a frozen encoder's cached output (``extras["camera_tokens"]``,
        ``extras["lidar_tokens"]``: :mod:`wild_drive.data.encoder_tokens`) reads it in place of that encoder."""
        from wild_drive.models.scene import encode_scene

        cached = {kind: batch.extras.get(f"{kind}_tokens") for kind in ("camera", "lidar")}
        for kind, encoder in (("camera", self.camera_encoder), ("lidar", self.lidar_encoder)):
            if cached[kind] is None or encoder is None:
                continue
            if torch.is_grad_enabled() and any(p.requires_grad for p in encoder.parameters()):
                raise ValueError(
                    f"the batch carries cached {kind} encoder tokens, but the {kind} encoder trains: "
                    "a cache serves frozen encoders only (data.encoder_cache)"
                )
        return encode_scene(
            self.camera_encoder, self.lidar_encoder, batch, camera_features=cached["camera"], lidar_bev=cached["lidar"]
        )

    @property
    def routed(self) -> bool:
        """Whether the bridge has a modality router (MoRo-Former): phase 2 applies."""
        return self.bridge is not None and hasattr(self.bridge, "router_parameters")

    def set_routing(self, mode: str) -> None:
        if self.routed:
            self.bridge.routing = mode

    # ---------------------------------------------------------------- steps
    def forward(self, batch: Batch) -> StepOutput:
        """Teacher-forced pass, Fig. 2: encoders -> bridge -> LLM (L_text) -> planner (L_waypoint); then the auxiliary
        heads' losses, which read the bridge's or the encoders' tokens and write nothing for the LLM."""
        scene = self.encode(batch)
        bridged = self.bridge(scene) if self.llm is not None else None
        if bridged is not None:
            out = self.llm(bridged.tokens, bridged.mask, list(batch.caption))
            losses: dict[str, torch.Tensor] = {"text": out.loss}
            context = in_dtype_of(self.planner, out.plan_state)  # (B, d_llm)
        else:
            losses, context = {}, pool_scene(scene)  # (B, D): a classical planner on the pooled encoder tokens
        pred = self.planner(context)
        losses["waypoint"] = self.planner.loss(pred, batch.waypoints, batch.waypoint_mask)
        losses.update(self.auxiliary_losses(scene, bridged, batch))
        route_logits = bridged.route_logits if bridged is not None else None
        route_assignment = bridged.route_assignment if bridged is not None else None
        return StepOutput(pred, losses, route_logits, route_assignment)

    def auxiliary_losses(self, scene, bridged, batch: Batch) -> dict[str, torch.Tensor]:
        """Every loss beyond the paper's, in one place: ``L_slots`` on the tokens the LLM reads (the bridge's; the fused
        encoder tokens without an LLM), then :meth:`encoder_head_losses`."""
        positions = scene.token_positions() if self.slot_head is not None or self.scene_slot_head is not None else None
        losses: dict[str, torch.Tensor] = {}
        if self.slot_head is not None and bridged is not None:
            losses["slots"] = self.slot_head.loss(bridged.tokens, bridged.mask, batch.labels, bridged.token_task)
        elif self.slot_head is not None:
            losses["slots"] = self.slot_head.loss(scene.fused_tokens, scene.fused_valid, batch.labels, None, positions)
        if bridged is not None and self.routed and self.bridge.routing == "gumbel" and self.training:
            losses["route_balance"] = switch_balance_loss(bridged.route_logits, bridged.route_assignment)
        losses.update(self.encoder_head_losses(scene, batch, positions))
        return losses

    @property
    def has_encoder_heads(self) -> bool:
        """Whether a head reads the encoder tokens directly (what the encoder warm-up trains)."""
        return any(h is not None for h in (self.scene_slot_head, self.freespace_head, self.obstacle_head))

    def encoder_head_losses(self, scene, batch: Batch, positions: torch.Tensor | None) -> dict[str, torch.Tensor]:
        """The losses of the heads that read the encoder tokens directly: ``L_scene_slots``, ``L_freespace``,
        ``L_obstacle`` (the last two only for batches with their targets)."""
        losses: dict[str, torch.Tensor] = {}
        if self.scene_slot_head is not None:
            losses["scene_slots"] = self.scene_slot_head.loss(
                scene.fused_tokens, scene.fused_valid, batch.labels, positions=positions
            )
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

    def route(self, batch: Batch):
        """Router logits only (phase 2): (B, Q, 3) over [LiDAR, camera, fusion]."""
        return self.bridge(self.encode(batch))

    @torch.no_grad()
    def predict(
        self, batch: Batch, max_new_tokens: int = 96, bridge_tokens: str = "own", decoder: Any = None
    ) -> tuple[list[str] | None, dict[str, torch.Tensor], Any]:
        """Inference: greedy captions, then the planner on the planning-token state. ``bridge_tokens="shuffled"``: the
        LLM reads another sample's bridge tokens (:func:`swap_bridge_tokens`). ``decoder``: a caption decoder
        ``decoder(llm, tokens, mask, batch) -> (texts, plan_state)`` instead of greedy ``generate``
        (:func:`wild_drive.inference.decoding.build_decoder`)."""
        if bridge_tokens not in BRIDGE_TOKENS:
            raise ValueError(f"bridge_tokens must be one of {BRIDGE_TOKENS}, got {bridge_tokens!r}")
        scene = self.encode(batch)
        if self.llm is None:
            return None, self.planner(pool_scene(scene)), None
        bridged = self.bridge(scene)
        read = swap_bridge_tokens(bridged) if bridge_tokens == "shuffled" else bridged
        if decoder is not None:
            texts, plan_state = decoder(self.llm, read.tokens, read.mask, batch)
        else:
            texts, plan_state = self.llm.generate(read.tokens, read.mask, max_new_tokens=max_new_tokens)
        return texts, self.planner(in_dtype_of(self.planner, plan_state)), bridged
