"""Helpers shared by the benchmark tools and the diagnostics: the tiny recipe's config, a trained checkpoint and a
split to read, frozen encoder tokens, a MoRo-Former router fixed on the fusion expert."""

from __future__ import annotations

import argparse


def checkpoint_parser(doc: str, ckpt_help: str) -> argparse.ArgumentParser:
    """The arguments of the scripts that read a trained checkpoint on a split (the diagnostics)."""
    parser = argparse.ArgumentParser(description=doc.splitlines()[0])
    parser.add_argument("--ckpt", required=True, help=ckpt_help)
    parser.add_argument("--data-dir", required=True, help="folder holding orc2p/ (the builder's output)")
    parser.add_argument("--split", choices=("testing", "validation", "training"), default="testing")
    return parser


def tiny_config(data_dir: str, *overrides: str):
    """``conf/train.yaml`` with ``+experiment=wild_drive_tiny`` on ``data_dir`` (its data settings, heads)."""
    from hydra import compose, initialize_config_dir

    from wild_drive.config import config_dir

    with initialize_config_dir(config_dir=config_dir(), version_base="1.3"):
        return compose("train", overrides=["+experiment=wild_drive_tiny", f"paths.data_dir={data_dir}", *overrides])


def captioning_checkpoint(ckpt: str, data_dir: str, split: str):
    """``(module, data)``: a trained checkpoint with an LLM in its evaluation routing, in eval mode, and the
    ``split`` of ``data_dir`` as a set-up test datamodule (``wild_drive_tiny``'s data settings)."""
    from omegaconf import OmegaConf

    from wild_drive.plugins import discover
    from wild_drive.training.datamodule import ORC2PDataModule
    from wild_drive.training.evaluate import load_module

    discover(None)
    module = load_module(ckpt).eval()
    if module.model.llm is None:
        raise SystemExit(f"{ckpt}: the model has no LLM to read")
    module.model.set_routing(module.routing["eval"])
    data = ORC2PDataModule(**OmegaConf.to_container(tiny_config(data_dir).data, resolve=True), seed=0, test_split=split)
    data.setup("test")
    return module, data


def encode_split(model, cfg, split: str) -> list:
    """``[(SceneFeatures, labels)]`` per batch of ``split``, from the frozen encoders."""
    import torch
    from omegaconf import OmegaConf

    from wild_drive.training.datamodule import ORC2PDataModule

    data = ORC2PDataModule(**OmegaConf.to_container(cfg.data, resolve=True), seed=0, test_split=split)
    data.setup("test")
    with torch.no_grad():
        encoded = [(model.encode(batch), list(batch.labels)) for batch in data.test_dataloader()]
        return encoded


def always_fusion(bridge) -> None:
    """A router that picks the fusion expert for every routed query (a phase-2 router on clean input)."""
    import torch

    from wild_drive.models.bridges.moroformer import FUSION_EXPERT

    last = bridge.router_head[-1]
    with torch.no_grad():
        last.weight.zero_()
        last.bias.zero_()
        last.bias[FUSION_EXPERT] = 1.0
    bridge.routing = "hard"
