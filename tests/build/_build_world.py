"""Helpers: small copies of the tiny world (the session fixture is read-only)."""

from __future__ import annotations

import shutil
from pathlib import Path


def copy_world(src: Path, dst: Path, keep: dict[str, list[str] | None]) -> Path:
    """Copy the splits in ``keep`` (split -> sequence names, None = all) of ``src`` to ``dst``."""
    for split, names in keep.items():
        for seq in sorted((src / split).iterdir()):
            if names is None or seq.name in names:
                shutil.copytree(seq, dst / split / seq.name)
    return dst


def first_sequence(root: Path, split: str) -> str:
    return sorted(p.name for p in (root / split).iterdir())[0]
