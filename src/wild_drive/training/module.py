"""The two training phases of section III-D as one LightningModule on one code path.

Phase 1: every MoRo-Former query goes through every expert, outputs stacked, no sensor drop;
``L_total = w_text * L_text + w_waypoint * L_waypoint`` (+ ``w_slots * L_slots`` when the experiment has a
``slot_head``, ``w_scene_slots * L_scene_slots`` with a ``scene_slot_head`` on the fused encoder tokens and
``w_freespace * L_freespace`` with a ``freespace_head`` on the encoder cells, ``w_obstacle * L_obstacle`` with an
``obstacle_head`` on the BEV cells: auxiliary terms that are not in the paper); trainable: LLM adapters (or the whole tiny
LLM), bridge, planner, LiDAR encoder, camera encoder unless it is frozen pretrained (then only what it names in
``trainable_parameters``: DINOv3's projection to ``model_dim``, which would otherwise stay a random matrix).
With ``phase1_encoder_epochs`` the first epochs of phase 1 are an encoder warm-up (not in the paper): only
those encoder-token losses are computed (:meth:`WildDrive.encoder_losses`), so the bridge first meets
encoder tokens that already say where things are; with ``phase1_freeze_encoders`` the encoders then stay as the
warm-up left them (no gradient, eval mode), so the bridge learns to read tokens that do not move under it; with
``phase1_restart_schedule`` the learning-rate schedule starts again when the warm-up ends (:func:`lr_factor`), so the
parts that wait for it start at the full rate.
Phase 2: everything frozen but the router; camera or LiDAR dropped with p = 1/3 each (data side);
``L_route = CE(p_i, y)`` with y the availability label ([LiDAR-only, camera-only, both] = 0, 1, 2), or with
``route_target="loss"`` the expert whose tokens give the frozen LLM the lowest loss on the query's task's answer
(:mod:`wild_drive.training.route_targets`, not in the paper).
"""

from __future__ import annotations

import random
from typing import Any

import lightning as L
import numpy as np
import torch
from torch.nn import functional as F

from wild_drive.batch import Batch
from wild_drive.training.model import ENCODER_WARMUP_NEEDS, WildDrive
from wild_drive.training.schedule import lr_factor

# losses only batches with their targets have: logged unsynced, since a reduction that one rank alone enters would hang
# under DDP (every other metric is the ranks' mean, sync_dist)
PER_BATCH_LOSSES = ("freespace", "obstacle")


def availability_targets(batch: Batch) -> torch.Tensor:
    """(B,) long: 0 LiDAR-only, 1 camera-only, 2 both (the router's [l, c, lc] order)."""
    from wild_drive.models.bridges.moroformer import route_targets

    targets = route_targets(batch.lidar_present, batch.camera_present)
    if bool((targets < 0).any()):
        raise ValueError("a sample with neither camera nor LiDAR has no routing target")
    return targets


def route_loss(route_logits: torch.Tensor, targets: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Mean CE over every routed query of every sample, and the routing accuracy; ``targets`` per sample ``(B,)`` or
    per routed query ``(B, Q)``."""
    b, q, e = route_logits.shape  # (B, Q, 3)
    expanded = targets[:, None].expand(b, q) if targets.dim() == 1 else targets  # (B, Q)
    loss = F.cross_entropy(route_logits.reshape(b * q, e), expanded.reshape(-1))
    accuracy = (route_logits.argmax(-1) == expanded).float().mean()
    return loss, accuracy


class WildDriveModule(L.LightningModule):
    def __init__(
        self,
        *,
        components: dict[str, Any],
        phase: int = 1,
        loss_weights: dict[str, float] | None = None,
        optimizer: dict[str, Any] | None = None,
        max_new_tokens: int = 96,
        phase1_train_routing: str = "all",
        phase1_stacked_epochs: int = 0,
        phase1_encoder_epochs: int = 0,
        phase1_freeze_encoders: bool = False,
        phase1_restart_schedule: bool = False,
        phase1_encoders_given: bool = False,
        route_target: str = "availability",
    ) -> None:
        super().__init__()
        if phase not in (1, 2):
            raise ValueError(f"phase must be 1 or 2, got {phase}")
        self.save_hyperparameters()  # registry names + resolved arguments travel with every checkpoint
        self.model = WildDrive(**components)
        if phase == 2 and not self.model.routed:
            raise ValueError("phase 2 trains the MoRo-Former router; this bridge has none (run phase 1 only)")
        self.phase = phase
        from wild_drive.training.route_targets import ROUTE_TARGETS

        if route_target not in ROUTE_TARGETS:
            raise ValueError(f"route_target must be one of {ROUTE_TARGETS}, got {route_target!r}")
        self.route_target = route_target  # phase 2's L_route target (wild_drive.training.route_targets)
        defaults = {
            "text": 1.0,
            "waypoint": 1.0,
            "slots": 1.0,
            "scene_slots": 1.0,
            "freespace": 1.0,
            "obstacle": 1.0,
            "route_balance": 0.01,
        }  # FusionXDrive's weight of the load-balancing loss (gumbel routing only)
        self.loss_weights = {**defaults, **(loss_weights or {})}
        self.optimizer_cfg = {
            "lr": 3e-4,
            "weight_decay": 0.01,
            "warmup_steps": 20,
            "lr_scale": None,
            **(optimizer or {}),
        }
        self.max_new_tokens = max_new_tokens
        # Phase 1 trains and evaluates with every expert stacked ("all", the paper; "sampled" layouts are a variant);
        # phase 2 and inference route hard. Routing trained end to end in phase 1 ("gumbel") evaluates hard-routed.
        stacked_eval = phase == 1 and phase1_train_routing != "gumbel"
        self.routing = {
            "train": phase1_train_routing if phase == 1 else "hard",
            "eval": "all" if stacked_eval else "hard",
        }
        # the first epochs of phase 1 may train stacked ("all") before the sampled layouts start
        self.phase1_stacked_epochs = int(phase1_stacked_epochs) if phase == 1 else 0
        # and before them an encoder warm-up: only the heads on the encoder tokens train the encoders
        self.phase1_encoder_epochs = int(phase1_encoder_epochs) if phase == 1 else 0
        if self.phase1_encoder_epochs < 0:
            raise ValueError(f"phase1_encoder_epochs must be >= 0, got {phase1_encoder_epochs}")
        if self.phase1_encoder_epochs and not self.model.has_encoder_heads:
            raise ValueError(ENCODER_WARMUP_NEEDS)
        # and after it the encoders may stay fixed: the rest of phase 1 trains on the warmed-up encoder tokens
        self.phase1_freeze_encoders = bool(phase1_freeze_encoders) and phase == 1
        # encoders that an encoder stage trained (``encoders_from``): no warm-up here, fixed from the first step
        self.phase1_encoders_given = bool(phase1_encoders_given) and phase == 1
        if self.phase1_encoders_given and (self.phase1_encoder_epochs or not self.phase1_freeze_encoders):
            raise ValueError(
                "phase1_encoders_given: the encoders come trained from an encoder stage, so phase 1 keeps "
                "them fixed (phase1_freeze_encoders) and has no warm-up of its own (phase1_encoder_epochs=0)"
            )
        if self.phase1_freeze_encoders and not (self.phase1_encoder_epochs or self.phase1_encoders_given):
            raise ValueError(
                "phase1_freeze_encoders keeps the encoders as the warm-up left them: it needs "
                "phase1_encoder_epochs >= 1 or encoders from an encoder stage (fixed random encoders would "
                "carry nothing)"
            )
        # and the learning-rate schedule may start again when it ends, so what first trains then starts at the full rate
        self.phase1_restart_schedule = bool(phase1_restart_schedule) and phase == 1
        if self.phase1_restart_schedule and not self.phase1_encoder_epochs:
            raise ValueError(
                "phase1_restart_schedule starts the schedule again after the encoder warm-up: it needs "
                "phase1_encoder_epochs >= 1"
            )
        self.model.set_routing(self.routing["eval"])
        self._set_trainable()
        self.parameter_groups()  # a bad optimizer.lr_scale fails here, not at the first step
        self.test_records: list[dict[str, Any]] = []
        self.bridge_tokens = "own"  # "shuffled": the test step's LLM reads another sample's bridge tokens (eval option)
        self.decoder = None  # the test step's caption decoder (eval's decoding=); None: greedy generate

    # ---------------------------------------------------------------- parameters
    def pretrained_frozen(self) -> list[torch.nn.Module]:
        """The frozen pretrained camera encoder (DINOv3), if the model has one: never trained, always in eval mode."""
        camera = self.model.camera_encoder
        return [camera] if getattr(camera, "frozen", False) else []

    def encoders(self) -> list[torch.nn.Module]:
        """The encoders phase 1 trains whole (the frozen pretrained camera encoder is not one of them)."""
        m, frozen = self.model, self.pretrained_frozen()
        return [e for e in (m.lidar_encoder, m.camera_encoder) if e is not None and e not in frozen]

    def encoder_groups(self) -> dict[str, list[torch.nn.Parameter]]:
        """What phase 1 trains of each encoder: all of the LiDAR encoder, of the camera encoder what it names
        (all of it, or for the frozen pretrained DINOv3 its projection to ``model_dim``)."""
        m = self.model
        groups = {}
        if m.lidar_encoder is not None:
            groups["lidar_encoder"] = list(m.lidar_encoder.parameters())
        camera = m.camera_encoder.trainable_parameters() if m.camera_encoder is not None else []
        if camera:
            groups["camera_encoder"] = camera
        return groups

    def trainable_modules(self) -> dict[str, list[torch.nn.Parameter]]:
        m = self.model
        if self.phase == 2:
            return {"router": list(m.bridge.router_parameters())}
        groups: dict[str, list[torch.nn.Parameter]] = {"planner": list(m.planner.parameters()), **self.encoder_groups()}
        if m.bridge is not None:
            groups["bridge"] = list(m.bridge.parameters())
        if m.llm is not None:
            groups["llm"] = list(m.llm.trainable_parameters())
        if m.slot_head is not None:
            groups["slot_head"] = list(m.slot_head.parameters())
        if m.scene_slot_head is not None:
            groups["scene_slot_head"] = list(m.scene_slot_head.parameters())
        if m.freespace_head is not None:
            groups["freespace_head"] = list(m.freespace_head.parameters())
        if m.obstacle_head is not None:
            groups["obstacle_head"] = list(m.obstacle_head.parameters())
        return groups

    def _set_trainable(self) -> None:
        groups = self.trainable_modules()  # before freezing: the LLM reports what it marked trainable
        self.model.requires_grad_(False)
        for params in groups.values():
            for p in params:
                p.requires_grad_(True)

    def frozen_modules(self) -> list[torch.nn.Module]:
        """Modules kept in eval mode while training (no dropout, no BatchNorm statistics updates)."""
        if self.phase == 2:  # only the router trains, and deterministically: everything in eval mode
            return [self.model]
        return self.pretrained_frozen() + (self.encoders() if self.encoders_fixed() else [])

    def train(self, mode: bool = True):
        super().train(mode)
        for module in self.frozen_modules():
            module.eval()
        return self

    def on_train_epoch_start(self) -> None:
        # with phase1_freeze_encoders the encoders' gradient follows the epoch (also on resume); frozen_modules()
        # gives their mode. Nothing else changes what trains (phase 2 keeps its router alone).
        if not self.phase1_freeze_encoders:
            return
        for params in self.encoder_groups().values():  # a frozen pretrained camera: its projection, never the ViT
            for p in params:
                p.requires_grad_(not self.encoders_fixed())

    def on_train_batch_start(self, batch: Batch, batch_idx: int) -> None:
        # Lightning may restore per-module modes itself (after validation, on resume): re-assert ours.
        for module in self.frozen_modules():
            module.eval()

    def parameter_groups(self) -> list[dict[str, Any]]:
        """The optimiser's parameter groups: one group at ``optimizer.lr`` when ``optimizer.lr_scale`` is empty (the
        default), else one group per :meth:`trainable_modules` entry at ``lr * lr_scale.get(name, 1)`` (not in the
        paper; e.g. ``{llm: 3.0}`` for an LLM that learns to read the bridge tokens faster than the rest moves)."""
        cfg = self.optimizer_cfg
        trainable = [p for p in self.parameters() if p.requires_grad]
        scales = dict(cfg.get("lr_scale") or {})
        if not scales:
            return [{"params": trainable, "lr": cfg["lr"]}]
        bad = {k: v for k, v in scales.items() if isinstance(v, bool) or not isinstance(v, (int, float)) or not v > 0}
        if bad:
            raise ValueError(f"optimizer.lr_scale factors must be positive numbers, got {bad}")
        groups = self.trainable_modules()
        unknown = sorted(set(scales) - set(groups))
        if unknown:
            raise ValueError(
                f"optimizer.lr_scale names {unknown}, which phase {self.phase} does not train "
                f"(its parameter groups: {sorted(groups)})"
            )
        placed: set[int] = set()
        out = []
        for name, params in groups.items():
            own = [p for p in params if p.requires_grad and id(p) not in placed]
            placed.update(id(p) for p in own)
            if own:
                out.append({"params": own, "lr": cfg["lr"] * scales.get(name, 1.0), "name": name})
        rest = [p for p in trainable if id(p) not in placed]
        if rest:  # trainable but in no named group: the base rate
            out.append({"params": rest, "lr": cfg["lr"], "name": "other"})
        return out

    def configure_optimizers(self):
        groups = self.parameter_groups()
        params = [p for group in groups for p in group["params"]]
        cfg = self.optimizer_cfg
        # fused AdamW: one kernel over all parameters (the tiny model's 152k-row embedding dominates the update;
        # docs/experiments.md); not under mixed precision
        # with gradient clipping, which Lightning refuses for an optimiser that unscales inside its step
        fused = all(p.is_floating_point() and p.device.type in ("cpu", "cuda") for p in params) and not (
            "mixed" in str(self.trainer.precision) and (self.trainer.gradient_clip_val or 0) > 0
        )
        optimiser = torch.optim.AdamW(groups, lr=cfg["lr"], weight_decay=cfg["weight_decay"], fused=fused)
        total = max(int(self.trainer.estimated_stepping_batches), 1)
        restart_at = 0
        if self.phase1_restart_schedule:  # the encoder warm-up's epochs are the first segment
            restart_at = total // max(int(self.trainer.max_epochs or 1), 1) * self.phase1_encoder_epochs

        def schedule(step: int) -> float:
            return lr_factor(step, total, int(cfg["warmup_steps"]), restart_at)

        scheduler = torch.optim.lr_scheduler.LambdaLR(optimiser, schedule)
        return {"optimizer": optimiser, "lr_scheduler": {"scheduler": scheduler, "interval": "step"}}

    # ---------------------------------------------------------------- steps
    def train_routing(self) -> str:
        """The bridge's routing in this epoch's training steps (the stacked epochs count after the warm-up)."""
        stacked = self.current_epoch < self.phase1_encoder_epochs + self.phase1_stacked_epochs
        return "all" if stacked else self.routing["train"]

    def encoder_warmup(self) -> bool:
        """Whether this epoch's training steps are the encoder warm-up (``phase1_encoder_epochs``)."""
        return self.current_epoch < self.phase1_encoder_epochs

    def encoders_fixed(self) -> bool:
        """Whether this epoch trains on encoders kept as the warm-up left them (``phase1_freeze_encoders``)."""
        return self.phase1_freeze_encoders and not self.encoder_warmup()

    def _losses(self, batch: Batch, stage: str) -> torch.Tensor:
        size = batch.size
        self.model.set_routing(self.train_routing() if stage == "train" else self.routing["eval"])
        if self.phase == 2:
            if self.route_target == "loss":
                from wild_drive.training.route_targets import loss_route_targets, per_query_targets

                bridge = self.model.bridge
                routed = bridge.route_and_decode(self.model.encode(batch))  # once, for the logits and the targets
                targets = loss_route_targets(self.model, batch, routed)  # (B, T_r)
                loss, accuracy = route_loss(
                    routed.route_logits, per_query_targets(bridge.route_task, bridge.routed_tasks, targets)
                )
            else:
                loss, accuracy = route_loss(self.model.route(batch).route_logits, availability_targets(batch))
            self.log(f"{stage}/route_acc", accuracy, batch_size=size, prog_bar=True, sync_dist=True)
        else:
            warmup = stage == "train" and self.encoder_warmup()
            losses = self.model.encoder_losses(batch) if warmup else self.model(batch).losses
            loss = sum(self.loss_weights[k] * v for k, v in losses.items())
            for key, value in losses.items():
                self.log(f"{stage}/loss_{key}", value, batch_size=size, sync_dist=key not in PER_BATCH_LOSSES)
        self.log(f"{stage}/loss", loss, batch_size=size, prog_bar=True, sync_dist=True)  # the ranks' mean
        return loss

    def training_step(self, batch: Batch, batch_idx: int) -> torch.Tensor:
        return self._losses(batch, "train")

    def validation_step(self, batch: Batch, batch_idx: int) -> torch.Tensor:
        return self._losses(batch, "val")  # callbacks read it (on_validation_batch_end)

    def test_step(self, batch: Batch, batch_idx: int) -> None:
        from wild_drive.training.records import prediction_records

        self.model.set_routing(self.routing["eval"])
        texts, pred, bridged = self.model.predict(
            batch, max_new_tokens=self.max_new_tokens, bridge_tokens=self.bridge_tokens, decoder=self.decoder
        )
        self.test_records.extend(prediction_records(batch, texts, pred, bridged))

    def on_test_epoch_start(self) -> None:
        self.test_records = []

    def on_test_epoch_end(self) -> None:
        from wild_drive.training.gather import gather_records

        # under DDP every rank ends with all ranks' records, once each, in the one-process order
        self.test_records = gather_records(self.test_records, len(self.trainer.test_dataloaders.dataset))

    # ---------------------------------------------------------------- exact resume
    def on_save_checkpoint(self, checkpoint: dict[str, Any]) -> None:
        # plain tensors / lists / ints only, so Lightning's weights-only loading accepts them
        name, keys, position, has_gauss, cached = np.random.get_state()
        checkpoint["rng_states"] = {
            "torch": torch.get_rng_state(),
            "numpy": [name, torch.from_numpy(keys.astype(np.int64)), int(position), int(has_gauss), float(cached)],
            "python": random.getstate(),
        }

    def on_load_checkpoint(self, checkpoint: dict[str, Any]) -> None:
        states = checkpoint.get("rng_states")
        if states:
            torch.set_rng_state(states["torch"])
            name, keys, position, has_gauss, cached = states["numpy"]
            np.random.set_state((name, np.asarray(keys).astype(np.uint32), position, has_gauss, cached))
            random.setstate(tuple(states["python"]) if isinstance(states["python"], list) else states["python"])
