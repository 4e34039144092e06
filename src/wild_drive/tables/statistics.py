"""The OR-C2P statistics table (the paper's data table) from the builder's ``metadata.json``: per split its sequences,
frames, frames with an obstacle, and how many weathers, illuminations and terrains occur in it."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from wild_drive.tables.collect import Cell, Line
from wild_drive.tables.spec import Column, Row, Table

COLUMNS = ("sequences", "frames", "obstacle frames", "weathers", "illuminations", "terrains")


def split_statistics(metadata: dict[str, Any], source: str = "metadata.json") -> dict[str, dict[str, int]]:
    """Split -> the :data:`COLUMNS` counts, from ``counts`` and ``label_distribution``."""
    for key in ("counts", "label_distribution"):
        if not isinstance(metadata.get(key), dict):
            raise ValueError(f"{source}: no {key!r} block (written by python -m wild_drive.build)")
    stats = {}
    for split, counts in metadata["counts"].items():
        labels = metadata["label_distribution"].get(split)
        if labels is None:
            raise ValueError(f"{source}: label_distribution has no split {split!r}")

        def present(slot: str) -> int:
            return sum(1 for n in labels[slot].values() if n > 0)

        stats[split] = {
            "sequences": int(counts["sequences"]),
            "frames": int(counts["samples"]),
            "obstacle frames": int(counts["samples"]) - int(labels["obstacle"].get("none", 0)),
            "weathers": present("weather"),
            "illuminations": present("illumination"),
            "terrains": present("terrain"),
        }
    return stats


def statistics_table(metadata_path: Path) -> tuple[Table, list[Line]]:
    path = Path(metadata_path)
    try:
        metadata = json.loads(path.read_text())
    except (OSError, ValueError) as error:
        raise ValueError(f"{path}: cannot read the builder's metadata ({error})") from error
    stats = split_statistics(metadata, str(path))
    total = {c: sum(s[c] for s in stats.values()) for c in ("sequences", "frames", "obstacle frames")}
    for c, slot in (("weathers", "weather"), ("illuminations", "illumination"), ("terrains", "terrain")):
        total[c] = len(
            {v for split in metadata["label_distribution"].values() for v, n in split[slot].items() if n > 0}
        )
    stats["all"] = total
    world = Path(str(metadata.get("root", path.parent))).name  # the world's folder name: no machine's path in a table
    table = Table(
        "orc2p_statistics",
        f"OR-C2P statistics ({world})",
        rows=tuple(Row(split, "-", "-") for split in stats),
        columns=tuple(Column(c, c, 1, 0) for c in COLUMNS),
        plot="frames",
    )
    lines = [Line(row, {c: Cell(float(stats[row.label][c]), None, 1) for c in COLUMNS}, [], {}) for row in table.rows]
    return table, lines
