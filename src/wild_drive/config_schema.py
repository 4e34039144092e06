"""Typed schemas of config groups (Hydra structured configs): a value of the wrong type fails at composition, with
the key and the value, instead of deep inside a run (``data.batch_size=abc``).

``conf/data/orc2p.yaml`` extends ``orc2p_schema`` (its defaults list); :func:`register` stores the schemas in Hydra's
ConfigStore and runs from ``wild_drive.config.config_dir``, which every entry point and test calls to compose.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, List, Optional  # typing generics: OmegaConf 2.3 reads them

from omegaconf import MISSING


@dataclass
class DataConfig:
    """``ORC2PDataModule``'s options (``wild_drive.training.datamodule``)."""

    manifest_dir: str = MISSING
    batch_size: int = 8
    num_workers: int = 0
    image_size: Optional[List[int]] = None
    max_points: Optional[int] = None
    augmentations: List[Any] = field(default_factory=list)
    cache_frames: bool = False
    encoder_cache: Optional[str] = None


_registered = False


def register() -> None:
    global _registered
    if _registered:
        return
    from hydra.core.config_store import ConfigStore

    ConfigStore.instance().store(group="data", name="orc2p_schema", node=DataConfig)
    _registered = True
