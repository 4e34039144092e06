"""Per-sequence parts: what one sequence's pass produced, written atomically as soon as it is done.

``<out_dir>/parts/<split>/<sequence>.jsonl``, one JSON object a line:

1. the header: ``fingerprint`` (:func:`part_fingerprint`), ``samples`` (how many record lines follow), frames, pose
   source, ATE, skipped frames by reason and their examples, the annotator's counts over this sequence, odometry time;
2. the dense targets of every posed frame: ``futures`` (M, F, 2) / ``future_mask`` (the action vocabulary is fitted on
   them) and ``waypoints`` (M, T, 2) / ``waypoint_mask`` (the trajectory set), or nulls when no frame was posed;
3. one line per good keyframe: ``{"row": <its row in the dense targets>, "record": <manifest.partial_record>}``.

JSON floats round-trip exactly, so a benchmark assembled from parts equals one assembled from memory. A part is
trusted only whole (as many record lines as its header says) and of the same fingerprint; anything else is redone.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np

FOLDER = "parts"
TARGETS = ("futures", "future_mask", "waypoints", "waypoint_mask")


def part_path(out_dir: Path, split: str, sequence: str) -> Path:
    return Path(out_dir) / FOLDER / split / f"{sequence}.jsonl"


def part_fingerprint(options: Mapping[str, Any], sequence_dir: Path) -> str:
    """16 hex digits over the options that shape one sequence's pass, the code revision and the sequence's files."""
    from wild_drive.fingerprint import code_revision, input_digest

    spec = {"options": dict(options), "code": code_revision(), "sequence": input_digest(sequence_dir)}
    return hashlib.sha256(json.dumps(spec, sort_keys=True, default=str).encode()).hexdigest()[:16]


def _dump(obj: Any) -> str:
    return json.dumps(obj, separators=(",", ":")) + "\n"


def write_part(path: Path, header: Mapping[str, Any], result: Any, records: list[dict]) -> None:
    """``header`` + ``result``'s dense targets + ``records`` (one per ``result.samples``) to ``path``, atomically."""
    from wild_drive.atomic import atomic_open

    targets = {name: None if getattr(result, name) is None else getattr(result, name).tolist() for name in TARGETS}
    with atomic_open(path, "w") as fh:
        fh.write(_dump({**header, "samples": len(records)}))
        fh.write(_dump(targets))
        for sample, record in zip(result.samples, records):
            fh.write(_dump({"row": int(sample["row"]), "record": record}))


def read_header(path: Path, fingerprint: str) -> dict | None:
    """The header of a whole part of ``fingerprint`` at ``path``; None when it is absent, of another fingerprint,
    unreadable or cut short (it is then built again)."""
    try:
        with path.open(encoding="utf-8") as fh:
            header = json.loads(fh.readline())
            lines = 1 + sum(1 for line in fh if line.endswith("\n"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return None
    if not isinstance(header, dict) or header.get("fingerprint") != fingerprint:
        return None
    return header if lines == 2 + header.get("samples", -1) else None


def read_targets(path: Path) -> dict[str, np.ndarray | None]:
    """Line 2: the dense targets as arrays (float64 futures / waypoints, bool masks)."""
    with path.open(encoding="utf-8") as fh:
        fh.readline()
        raw = json.loads(fh.readline())
    return {
        name: None if raw[name] is None else np.asarray(raw[name], dtype=bool if name.endswith("mask") else float)
        for name in TARGETS
    }


def read_records(path: Path) -> Iterator[tuple[int, dict]]:
    """``(row, partial record)`` of each good keyframe, in the sequence's order."""
    with path.open(encoding="utf-8") as fh:
        fh.readline(), fh.readline()
        for line in fh:
            item = json.loads(line)
            yield item["row"], item["record"]
