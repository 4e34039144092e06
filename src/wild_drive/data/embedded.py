"""The embedded default needs no preparation: its synthetic OR-C2P is built where it is missing.

As torchvision's ``download=True``: an experiment that names a synthetic world preset (``build_if_missing: mini``)
and reads the default data path (``<paths.root_dir>/data/orc2p``) gets the world and its benchmark built there by
:func:`wild_drive.demo.build_synthetic` when the training manifest is missing, with a line saying so and where. Any
other manifest folder (real ORAD-3D, ``WILD_DRIVE_DATA``, ``paths.data_dir=...``) is never written: the missing
manifest stays the reader's error naming the file.
"""

from __future__ import annotations

from pathlib import Path

from omegaconf import DictConfig

WORLD_SEED = 0  # the embedded default's world, as `make demo` builds it


def default_manifest_dir(cfg: DictConfig) -> Path:
    """Where the default paths put the benchmark: ``<paths.root_dir>/data/orc2p``."""
    return Path(str(cfg.paths.root_dir)) / "data" / "orc2p"


def should_build(cfg: DictConfig) -> bool:
    """True when ``cfg.build_if_missing`` names a preset, the manifest folder is the default one and its training
    manifest is missing."""
    if not cfg.get("build_if_missing"):
        return False
    manifest_dir = Path(str(cfg.data.manifest_dir))
    if (manifest_dir / "training.jsonl").is_file():
        return False
    return manifest_dir.resolve() == default_manifest_dir(cfg).resolve()


def prepare_embedded_data(cfg: DictConfig) -> Path | None:
    """Build the synthetic benchmark of ``cfg.build_if_missing`` where :func:`should_build` says so; returns its
    manifest folder, or None where nothing was built."""
    if not should_build(cfg):
        return None
    from wild_drive.demo import build_synthetic

    manifest_dir = Path(str(cfg.data.manifest_dir))
    preset, data = str(cfg.build_if_missing), manifest_dir.parent.resolve()  # absolute: the manifests name the world
    print(
        f"[wild-drive] {manifest_dir / 'training.jsonl'} does not exist: building the synthetic benchmark "
        f"(world preset {preset!r}, seed {WORLD_SEED}) in {data}; real data: set paths.data_dir",
        flush=True,
    )
    return build_synthetic(data, preset, WORLD_SEED)
