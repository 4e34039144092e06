"""``evaluate(cfg)``: a checkpoint on a split (optionally under a named corruption) -> metrics JSON (and per-frame
predictions as JSON lines)."""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf

log = logging.getLogger(__name__)


def load_module(ckpt: str):
    """Rebuild the model from the registry names and arguments stored in the checkpoint."""
    from wild_drive.training.module import WildDriveModule

    path = Path(ckpt)
    if not path.is_file():
        raise FileNotFoundError(f"checkpoint {path} does not exist")
    return WildDriveModule.load_from_checkpoint(str(path), map_location="cpu", weights_only=False)


def evaluate(cfg: DictConfig) -> dict[str, Any]:
    from hydra.utils import instantiate

    from wild_drive.plugins import discover
    from wild_drive.training.datamodule import ORC2PDataModule
    from wild_drive.training.report import format_table, summarize

    from wild_drive.training.run import quiet_duplicate_logging

    quiet_duplicate_logging()
    discover(cfg.paths.get("plugins_dir"))
    bridge_tokens = str(cfg.get("bridge_tokens", "own"))
    from wild_drive.training.model import BRIDGE_TOKENS

    if bridge_tokens not in BRIDGE_TOKENS:
        raise ValueError(f"bridge_tokens={bridge_tokens!r}: one of {list(BRIDGE_TOKENS)}")
    module = load_module(cfg.ckpt)
    module.bridge_tokens = bridge_tokens
    from wild_drive.inference.decoding import build_decoder, quantize_llm

    module.decoder = build_decoder(str(cfg.get("decoding", "greedy")))
    quantize_llm(module.model.llm, str(cfg.get("quantize", "none")))
    corruption = {"name": cfg.corruption, "severity": int(cfg.severity)} if cfg.get("corruption") else None
    data = OmegaConf.to_container(cfg.data, resolve=True)
    datamodule = ORC2PDataModule(**data, seed=int(cfg.seed), corruption=corruption, test_split=cfg.split)
    trainer = instantiate(cfg.trainer, logger=False, callbacks=[], enable_checkpointing=False)
    trainer.test(module, datamodule=datamodule)
    report = summarize(module.test_records, train_manifest=datamodule.manifest("training"), horizons=module.model.planner.horizons)
    report.update({"checkpoint": str(cfg.ckpt), "split": cfg.split, "corruption": corruption, "bridge_tokens": bridge_tokens,
                   "decoding": str(cfg.get("decoding", "greedy")), "quantize": str(cfg.get("quantize", "none"))})
    if hasattr(module.decoder, "acceptance"):  # speculative decoding: how much of the drafts the model kept
        report["speculative"] = module.decoder.acceptance()
    output = Path(cfg.output_file)
    output.parent.mkdir(parents=True, exist_ok=True)
    output.write_text(json.dumps(report, indent=2))
    print(format_table(report))
    log.info("metrics written to %s", output)
    if cfg.get("predictions_file"):  # one JSON line per frame (records.prediction_records)
        from wild_drive.build.manifest import write_jsonl

        predictions = Path(cfg.predictions_file)
        predictions.parent.mkdir(parents=True, exist_ok=True)
        log.info("%d per-frame predictions written to %s", write_jsonl(predictions, module.test_records), predictions)
    return report
