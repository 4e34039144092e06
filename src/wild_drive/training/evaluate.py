"""``evaluate(cfg)``: a checkpoint on a split (optionally under a named corruption) -> metrics JSON (and per-frame
predictions as JSON lines)."""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf

from wild_drive.atomic import write_json

log = logging.getLogger(__name__)


def load_module(ckpt: str):
    """Rebuild the model from the registry names and arguments stored in the checkpoint (weights only; a file that is
    not a wild-drive checkpoint is a ``CheckpointError`` naming it)."""
    from wild_drive.training.checkpoint import module_from_checkpoint

    return module_from_checkpoint(ckpt)[0]


def eval_options(cfg: DictConfig) -> dict[str, Any]:
    """The evaluation's own options, checked before any checkpoint loads: ``split``, ``bridge_tokens``, the
    corruption (a registered name, severity 1-5) or None, ``decoding`` and ``quantize``."""
    from wild_drive.data.corruptions.base import SEVERITIES
    from wild_drive.training.model import BRIDGE_TOKENS

    bridge_tokens = str(cfg.get("bridge_tokens", "own"))
    if bridge_tokens not in BRIDGE_TOKENS:
        raise ValueError(f"bridge_tokens={bridge_tokens!r}: one of {list(BRIDGE_TOKENS)}")
    corruption = None
    if cfg.get("corruption"):
        from wild_drive import registry

        try:
            severity = int(str(cfg.severity))
        except ValueError:
            raise ValueError(f"severity={cfg.severity!r} is not an integer (one of {list(SEVERITIES)})") from None
        if severity not in SEVERITIES:
            raise ValueError(f"severity={severity} is out of range (one of {list(SEVERITIES)})")
        registry.get("corruption", str(cfg.corruption))  # an unknown name lists the known ones
        corruption = {"name": str(cfg.corruption), "severity": severity}
    from wild_drive.inference.decoding import DECODINGS, QUANTIZATIONS

    decoding, quantize = str(cfg.get("decoding", "greedy")), str(cfg.get("quantize", "none"))
    if decoding not in DECODINGS:
        raise ValueError(f"decoding={decoding!r}: one of {list(DECODINGS)}")
    if quantize not in QUANTIZATIONS:
        raise ValueError(f"quantize={quantize!r}: one of {list(QUANTIZATIONS)}")
    return {
        "split": str(cfg.split),
        "bridge_tokens": bridge_tokens,
        "corruption": corruption,
        "decoding": decoding,
        "quantize": quantize,
    }


def checkpoint_data(cfg: DictConfig, checkpoint: dict[str, Any]) -> dict[str, Any]:
    """The datamodule's options: eval's ``data`` with the model-facing options the checkpoint was trained with
    (``image_size``, ``max_points``); an eval override that contradicts the checkpoint is an error."""
    from wild_drive.training.checkpoint import data_options

    data = OmegaConf.to_container(cfg.data, resolve=True)
    for key, trained in data_options(checkpoint).items():
        if data.get(key) is not None and data[key] != trained:
            raise ValueError(
                f"data.{key}={data[key]!r} but the checkpoint {cfg.ckpt} was trained with {trained!r}; "
                "drop the override (eval reproduces the training's data options)"
            )
        data[key] = trained
    return data


def eval_fingerprint(cfg: DictConfig, options: dict[str, Any], data: dict[str, Any]) -> dict[str, Any]:
    """What an evaluation's metrics come from (:mod:`wild_drive.fingerprint`): its options, seed and data options, the
    code revision, the checkpoint's SHA-256 and the benchmark's fingerprint."""
    from wild_drive import fingerprint

    shaping = {k: v for k, v in data.items() if k not in ("manifest_dir", "num_workers", "cache_frames")}
    return fingerprint.make(
        "eval",
        {**options, "seed": int(cfg.seed), "data": shaping},
        {"checkpoint": fingerprint.input_digest(cfg.ckpt), "manifests": fingerprint.input_digest(data["manifest_dir"])},
    )


def evaluate(cfg: DictConfig) -> dict[str, Any]:
    from hydra.utils import instantiate

    from wild_drive.plugins import discover
    from wild_drive.training.datamodule import ORC2PDataModule
    from wild_drive.training.report import format_table, model_label, model_parameters, summarize
    from wild_drive.training.run import quiet_duplicate_logging

    quiet_duplicate_logging()
    discover(cfg.paths.get("plugins_dir"))
    options = eval_options(cfg)  # before the checkpoint loads: a bad option fails in a second
    bridge_tokens, corruption = options["bridge_tokens"], options["corruption"]
    from wild_drive.training.checkpoint import module_from_checkpoint

    module, checkpoint = module_from_checkpoint(cfg.ckpt)
    module.bridge_tokens = bridge_tokens
    from wild_drive.inference.decoding import build_decoder, quantize_llm

    module.decoder = build_decoder(options["decoding"])
    quantize_llm(module.model.llm, options["quantize"])
    data = checkpoint_data(cfg, checkpoint)
    made_by = eval_fingerprint(cfg, options, data)
    datamodule = ORC2PDataModule(**data, seed=int(cfg.seed), corruption=corruption, test_split=cfg.split)
    trainer = instantiate(cfg.trainer, logger=False, callbacks=[], enable_checkpointing=False)
    trainer.test(module, datamodule=datamodule)  # under DDP each rank runs a shard; all hold every record after it
    if not trainer.is_global_zero:  # one report, written once
        return {}
    scorer = cfg.get("bertscore")
    report = summarize(
        module.test_records,
        train_manifest=datamodule.manifest("training"),
        horizons=module.model.planner.horizons,
        bertscore=OmegaConf.to_container(scorer, resolve=True) if scorer is not None else None,
    )
    report.update(
        {
            "checkpoint": str(cfg.ckpt),
            "split": cfg.split,
            "corruption": corruption,
            "bridge_tokens": bridge_tokens,
            "model": model_label(module.hparams["components"]),
            "params": model_parameters(module),
            "fingerprint": made_by,
            "decoding": options["decoding"],
            "quantize": options["quantize"],
        }
    )
    if hasattr(module.decoder, "acceptance"):  # speculative decoding: how much of the drafts the model kept
        report["speculative"] = module.decoder.acceptance()
    if cfg.get("predictions_file"):  # one JSON line per frame (records.prediction_records), before the metrics
        from wild_drive.build.manifest import write_jsonl

        predictions = Path(cfg.predictions_file)
        log.info("%d per-frame predictions written to %s", write_jsonl(predictions, module.test_records), predictions)
    output = Path(cfg.output_file)
    write_json(output, report)  # last: the metrics mark a finished evaluation
    print(format_table(report))
    log.info("metrics written to %s", output)
    return report
