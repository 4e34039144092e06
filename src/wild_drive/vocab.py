"""The OR-C2P closed vocabularies, read from ``conf/benchmark/orc2p.yaml`` (the single source)."""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path


@lru_cache(maxsize=1)
def vocabularies() -> dict[str, tuple[str, ...]]:
    """Slot name -> allowed values, in the order of ``wild_drive.batch.SLOTS``."""
    from omegaconf import OmegaConf

    from wild_drive.config import config_dir

    spec = OmegaConf.load(Path(config_dir()) / "benchmark" / "orc2p.yaml")
    return {slot: tuple(values) for slot, values in spec.vocab.items()}
