"""World configuration: ``conf/synth.yaml``'s ``world`` block merged with ``conf/preset/<name>.yaml``
and keyword overrides (the same tree the Hydra app composes)."""

from __future__ import annotations

from pathlib import Path
from typing import Any


def preset_names() -> list[str]:
    from wild_drive.config import config_dir

    return sorted(p.stem for p in (Path(config_dir()) / "preset").glob("*.yaml"))


def base_config():
    """``conf/synth.yaml`` without a preset (the defaults of every ``world`` option), less its Hydra keys."""
    from omegaconf import OmegaConf

    from wild_drive.config import config_dir

    base = OmegaConf.load(Path(config_dir()) / "synth.yaml")
    return OmegaConf.masked_copy(base, [k for k in base if k not in ("defaults", "hydra", "out_dir", "seed")])


def load_config(preset: str = "tiny", **overrides: Any):
    """The resolved world config (an OmegaConf node): ``world`` keys, ``splits``, ``workers``."""
    from omegaconf import OmegaConf

    from wild_drive.config import config_dir

    path = Path(config_dir()) / "preset" / f"{preset}.yaml"
    if not path.is_file():
        raise ValueError(f"unknown synth preset {preset!r} (known: {preset_names()})")
    cfg = OmegaConf.merge(base_config(), OmegaConf.load(path))
    OmegaConf.set_struct(cfg, True)
    for key, value in overrides.items():
        target = "world." + key if key in cfg.world else key
        if OmegaConf.select(cfg, target, default="__missing__") == "__missing__":
            raise ValueError(
                f"unknown world option {key!r} (world options: {sorted(cfg.world)}; top level: {sorted(k for k in cfg if k != 'world')})"
            )
        OmegaConf.update(cfg, target, value, merge=True)
    return cfg
