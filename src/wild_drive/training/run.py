"""``train(cfg)``: build datamodule, model, callbacks, loggers and trainer per phase, fit, test, return metrics.

In the manner of lightning-hydra-template, extended to phases: phase ``p`` runs in
``<output_dir>/phase<p>/`` and starts from the previous phase's best checkpoint (or ``init_from``).
``ckpt_path=last`` resumes an interrupted run in the same output directory: finished phases
(``done.json``) are skipped and the interrupted one continues from its ``last.ckpt``; ``ckpt_path=auto`` does the
same and starts the run where the folder holds none (one command for a first run and its resumes). The folder's fingerprint
(:mod:`wild_drive.training.run_folder`) must be this run's.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf

from wild_drive.atomic import write_json, write_jsonl

log = logging.getLogger(__name__)

RESUME = ("last", "auto")  # ckpt_path values that resume this folder's run (auto: or start it where there is none)
COMPONENTS = (
    "camera_encoder",
    "lidar_encoder",
    "bridge",
    "llm",
    "planner",
    "slot_head",
    "scene_slot_head",
    "freespace_head",
    "obstacle_head",
)


def component_config(cfg: DictConfig) -> dict[str, Any]:
    """Registry names + resolved arguments of every component (what checkpoints store)."""
    components = {
        k: OmegaConf.to_container(cfg[k], resolve=True) if cfg.get(k) is not None else None for k in COMPONENTS
    }
    components["model_dim"] = int(cfg.model_dim)
    return components


def _instantiate_all(group: DictConfig | None, **overrides: Any) -> list[Any]:
    from hydra.utils import instantiate

    if not group:
        return []
    return [instantiate(item, **overrides.get(name, {})) for name, item in group.items() if item is not None]


def _resume_checkpoint(ckpt_path: str | None, phase_dir: Path) -> str | None:
    if ckpt_path in (None, ""):
        return None
    if ckpt_path in RESUME:
        last = phase_dir / "checkpoints" / "last.ckpt"
        return str(last) if last.is_file() else None
    return str(ckpt_path)


def load_weights(module, path: str) -> None:
    """Load a previous phase's model weights (strict: the components must be the same)."""
    from wild_drive.training.checkpoint import CheckpointError, load_checkpoint

    state = load_checkpoint(path, what="init_from")["state_dict"]
    try:
        module.load_state_dict(state, strict=True)
    except RuntimeError as exc:
        raise CheckpointError(
            f"init_from {path}: its weights are not this model's ({str(exc).splitlines()[0]})"
        ) from None
    log.info("initialised from %s", path)


def build_phase(cfg: DictConfig, phase: int):
    """The phase's ``(WildDriveModule, ORC2PDataModule)`` from the composed config, before any fitting."""
    from wild_drive.training.datamodule import ORC2PDataModule
    from wild_drive.training.module import WildDriveModule

    settings = cfg.phase.settings[f"phase{phase}"]  # named keys, so `phase.settings.phase1.max_epochs=N` overrides
    given = phase == 1 and bool(cfg.get("encoders_from"))  # the encoder warm-up was an encoder stage of its own
    warmup = 0 if given else int(cfg.phase.get("phase1_encoder_epochs", 0))
    # phase 2 drops the camera or the LiDAR (p = 1/3 each); phase 1 too with phase1_modality_drop, so the caption path
    # has seen single-modality input, but never the encoder stage (its heads learn from both sensors)
    drop = phase == 2 or (
        phase == 1 and bool(cfg.phase.get("phase1_modality_drop", False)) and not is_encoder_stage(cfg, phase)
    )
    datamodule = ORC2PDataModule(
        **OmegaConf.to_container(cfg.data, resolve=True),
        seed=int(cfg.seed),
        modality_drop=drop,
        freespace=phase == 1 and cfg.get("freespace_head") is not None,
        obstacle_location=phase == 1 and cfg.get("obstacle_head") is not None,
    )
    module = WildDriveModule(
        components=component_config(cfg),
        phase=phase,
        loss_weights=OmegaConf.to_container(settings.loss_weights, resolve=True),
        optimizer=OmegaConf.to_container(settings.optimizer, resolve=True),
        max_new_tokens=int(cfg.get("max_new_tokens", 96)),
        phase1_train_routing=str(cfg.phase.get("phase1_train_routing", "all")),
        phase1_stacked_epochs=int(cfg.phase.get("phase1_stacked_epochs", 0)),
        phase1_encoder_epochs=warmup,
        phase1_freeze_encoders=given or bool(cfg.phase.get("phase1_freeze_encoders", False)),
        phase1_restart_schedule=not given and bool(cfg.phase.get("phase1_restart_schedule", False)),
        phase1_encoders_given=given,
        route_target=str(cfg.phase.get("route_target", "availability")),
    )
    if given:
        load_encoder_stage(module, str(cfg.encoders_from))
    return module, datamodule


def is_encoder_stage(cfg: DictConfig, phase: int) -> bool:
    """Whether the phase trains only the encoders (``phase=encoders``: every epoch of phase 1 is the warm-up)."""
    warmup = int(cfg.phase.get("phase1_encoder_epochs", 0))
    return phase == 1 and not cfg.get("encoders_from") and warmup > 0 and warmup >= phase_epochs(cfg, phase)


def phase_epochs(cfg: DictConfig, phase: int) -> int:
    """The phase's epochs: ``phase.settings.phaseP.max_epochs``, less the encoder warm-up's when phase 1 starts from an
    encoder stage (``encoders_from``), so a row trains its bridge, LLM and planner for the same steps either way."""
    epochs = int(cfg.phase.settings[f"phase{phase}"].max_epochs)
    if phase == 1 and cfg.get("encoders_from"):
        epochs -= int(cfg.phase.get("phase1_encoder_epochs", 0))
        if epochs < 1:
            raise ValueError(
                f"phase 1 from encoders_from has {epochs} epochs left after the "
                f"{cfg.phase.phase1_encoder_epochs} of the encoder warm-up (phase.settings.phase1.max_epochs)"
            )
    return epochs


ENCODER_SIDE = ("camera_encoder", "lidar_encoder", "scene_slot_head", "freespace_head", "obstacle_head")


def load_encoder_stage(module, path: str) -> None:
    """Load the encoders and the heads on their tokens (``ENCODER_SIDE``) from an encoder stage's checkpoint: the same
    components (registry names and arguments), or none where this experiment leaves one out (a camera-only row from a
    camera + LiDAR stage), else a clear error naming the first that differs; the rest of the model keeps its own initial
    weights."""
    from wild_drive.training.checkpoint import load_checkpoint

    file = Path(path)
    if not file.is_file():
        raise FileNotFoundError(
            f"encoders_from: {file} does not exist (an encoder stage writes "
            "RUN/phase1/checkpoints/last.ckpt: python -m wild_drive.train +experiment=... phase=encoders)"
        )
    checkpoint = load_checkpoint(file, what="encoders_from")
    theirs = checkpoint.get("hyper_parameters", {}).get("components", {})
    ours = module.hparams["components"]
    kinds = [kind for kind in ENCODER_SIDE if ours.get(kind) is not None]  # what this experiment has of the stage's
    for kind in (*kinds, "model_dim"):
        if theirs.get(kind) != ours.get(kind):
            raise ValueError(
                f"encoders_from: {file} has {kind} {theirs.get(kind)!r}, this experiment "
                f"{ours.get(kind)!r}: an encoder stage serves the rows with its own encoders and heads"
            )
    prefixes = tuple(f"model.{kind}." for kind in kinds)
    state = {k: v for k, v in checkpoint["state_dict"].items() if k.startswith(prefixes)}
    missing, _ = module.load_state_dict(state, strict=False)  # the rest of the model is not the stage's
    missing = [k for k in missing if k.startswith(prefixes)]
    if missing:
        raise ValueError(f"encoders_from: {file} lacks {len(missing)} encoder weights, e.g. {missing[0]}")
    log.info("encoders and their heads (%d tensors) from %s", len(state), file)


def run_phase(cfg: DictConfig, phase: int, phase_dir: Path, init_from: str | None) -> tuple[dict[str, Any], str]:
    """Fit one phase, test its best checkpoint; returns (metrics, best checkpoint path)."""
    from hydra.utils import instantiate

    from wild_drive.training.report import model_label, model_parameters, summarize

    module, datamodule = build_phase(cfg, phase)
    resume = _resume_checkpoint(cfg.ckpt_path, phase_dir)
    if init_from and resume is None:
        load_weights(module, init_from)
    from wild_drive.training.checkpoint import RunRecord

    callbacks = _instantiate_all(cfg.get("callbacks"), model_checkpoint={"dirpath": str(phase_dir / "checkpoints")})
    callbacks.append(RunRecord(OmegaConf.to_container(cfg.data, resolve=True)))  # eval reads the data options back
    from wild_drive.training.encoder_cache import encoder_cache

    cache = encoder_cache(cfg, module, datamodule)  # frozen encoders' tokens read, not computed (data.encoder_cache)
    if cache is not None:
        callbacks.append(cache)
    loggers = _instantiate_all(
        cfg.get("logger"),
        wandb={"save_dir": str(phase_dir), "name": f"{cfg.task_name}-phase{phase}"},
        csv={"save_dir": str(phase_dir)},
        tensorboard={"save_dir": str(phase_dir)},
    )
    epochs = phase_epochs(cfg, phase)
    trainer = instantiate(
        cfg.trainer, callbacks=callbacks, logger=loggers or False, default_root_dir=str(phase_dir), max_epochs=epochs
    )
    # our own checkpoints: hyper-parameters and RNG states as plain data, so weights-only loading reads them
    trainer.fit(module, datamodule=datamodule, ckpt_path=resume, weights_only=True)
    best = _best_checkpoint(trainer, phase_dir)
    metrics: dict[str, Any] = {
        f"phase{phase}/{k}": float(v) for k, v in trainer.callback_metrics.items() if v.numel() == 1
    }
    if cfg.get("test") and not trainer.fast_dev_run and not is_encoder_stage(cfg, phase):  # a stage has no captions
        trainer.test(module, datamodule=datamodule, ckpt_path=best, weights_only=True)  # under DDP: sharded, gathered
        report = summarize(
            module.test_records, train_manifest=datamodule.manifest("training"), horizons=module.model.planner.horizons
        )
        report.update(model=model_label(module.hparams["components"]), params=model_parameters(module))
        if trainer.is_global_zero:
            write_jsonl(phase_dir / "test_records.jsonl", module.test_records)
            write_json(phase_dir / "test_metrics.json", report)
        metrics.update({f"phase{phase}/test/{k}": v for k, v in _flatten(report).items()})
    return metrics, best


def _best_checkpoint(trainer, phase_dir: Path) -> str:
    from lightning.pytorch.callbacks import ModelCheckpoint

    for callback in trainer.callbacks:
        if isinstance(callback, ModelCheckpoint) and callback.best_model_path:
            return callback.best_model_path
    last = phase_dir / "checkpoints" / "last.ckpt"
    if not last.is_file():
        trainer.save_checkpoint(last)
    return str(last)


def _flatten(report: dict, prefix: str = "") -> dict[str, float]:
    flat = {}
    for key, value in report.items():
        if isinstance(value, dict):
            flat.update(_flatten(value, f"{prefix}{key}/"))
        elif isinstance(value, int | float):
            flat[f"{prefix}{key}"] = float(value)
    return flat


def quiet_duplicate_logging() -> None:
    """Lightning adds its own console handler; under Hydra the root logger already prints (and
    writes the job's log file), so drop Lightning's handler and let its records propagate."""
    for name in ("lightning.pytorch", "lightning.fabric", "lightning"):
        logger = logging.getLogger(name)
        for handler in list(logger.handlers):
            if isinstance(handler, logging.StreamHandler) and not isinstance(handler, logging.FileHandler):
                logger.removeHandler(handler)
        logger.propagate = True


def finished_phase(phase_dir: Path) -> dict[str, Any] | None:
    """What a finished phase left in ``phase_dir/done.json`` (``best``: its best checkpoint, ``metrics``), else None."""
    done = Path(phase_dir) / "done.json"
    return json.loads(done.read_text()) if done.is_file() else None


def mark_finished(phase_dir: Path, best: str, metrics: dict[str, Any]) -> None:
    write_json(Path(phase_dir) / "done.json", {"best": best, "metrics": metrics})  # after every file of the phase


def has_router(cfg: DictConfig) -> bool:
    """Whether the experiment's bridge has a modality router (MoRo-Former), read from its registry class: only then does
    phase 2 (the router alone) apply."""
    from wild_drive import registry

    bridge = cfg.get("bridge")
    if cfg.get("llm") is None or bridge is None or bridge.get("name") is None:
        return False
    return hasattr(registry.get("bridge", str(bridge.name)), "router_parameters")


def phases_to_run(cfg: DictConfig) -> list[int]:
    """``phase.phases`` less phase 2 for a bridge without a router (Q-Former, MLP): a multirun over bridges runs each
    bridge's own phases."""
    phases = [int(p) for p in cfg.phase.phases]
    if 2 in phases and not has_router(cfg):
        log.info("phase 2 trains the router; bridge %s has none: phase 1 only", cfg.get("bridge", {}).get("name"))
        phases.remove(2)
    return phases


def train(cfg: DictConfig) -> dict[str, Any]:
    import lightning as L

    from wild_drive.plugins import discover

    quiet_duplicate_logging()
    discover(cfg.paths.get("plugins_dir"))
    L.seed_everything(int(cfg.seed), workers=True)
    out_dir = Path(cfg.paths.output_dir)
    from wild_drive.training.run_folder import claim_run_folder

    claim_run_folder(cfg, out_dir)  # another config's folder, a resume of nothing, a restart over a run: refused
    metrics: dict[str, Any] = {}
    init_from = cfg.get("init_from")
    for phase in phases_to_run(cfg):
        phase_dir = out_dir / f"phase{phase}"
        finished = finished_phase(phase_dir) if cfg.ckpt_path in RESUME else None
        if finished is not None:
            log.info("phase %s already finished in %s: skipped", phase, phase_dir)
            metrics.update(finished["metrics"])
            init_from = finished["best"]
            continue
        L.seed_everything(int(cfg.seed) + int(phase), workers=True)
        phase_metrics, best = run_phase(cfg, int(phase), phase_dir, init_from)
        mark_finished(phase_dir, best, phase_metrics)
        metrics.update(phase_metrics)
        init_from = best
    write_json(out_dir / "metrics.json", metrics)
    return metrics


def train_job(cfg: DictConfig) -> dict[str, Any]:
    """``train`` for the Hydra app: a failure is written to ``<output_dir>/failed.json`` and re-raised.

    In a multirun, Hydra's launcher runs every job and reports the failed ones at the end, so one
    failing configuration does not stop the others.
    """
    import traceback

    from wild_drive.training.run_folder import RunFolderError

    try:
        return train(cfg)
    except RunFolderError:
        raise  # not this run's folder: nothing is written there
    except Exception as error:
        out_dir = Path(cfg.paths.output_dir)
        out_dir.mkdir(parents=True, exist_ok=True)
        write_json(
            out_dir / "failed.json", {"error": f"{type(error).__name__}: {error}", "traceback": traceback.format_exc()}
        )
        log.error("job failed: %s: %s (details in %s)", type(error).__name__, error, out_dir / "failed.json")
        raise
