"""OR-C2P records and files: ``<out_dir>/<split>.jsonl`` (one JSON record per sample) and ``metadata.json``.

Record fields: ``split``, ``sequence``, ``timestamp`` (13-digit ms), ``frame_index``, ``time_s``
(since the sequence's first posed frame); ``paths`` (the frame's files, relative to the root stored
in ``metadata.json["root"]``); ``calib`` (cam_K 3x3, cam_RT 4x4 vehicle -> camera, lidar_R, lidar_T);
``labels`` (every slot of SLOTS, canonical values), ``answers`` (task -> answer text), ``caption``
(the answers in TASKS order); ``action``, ``action_source`` ("kmeans": nearest K-means centre,
"rule": geometric rule on the longest available horizon, "none": no future at all);
``annotator_action`` (what the annotator's source suggested, or null); ``tags`` (weather,
illumination); ``waypoints`` ([x, y] metres per HORIZONS_S, ego frame X right / Y forward; 0
where masked), ``waypoint_mask``, ``velocity`` ([vx, vy] m/s, ego frame, last second); ``pose``
(4x4, vehicle -> the sequence's first-frame vehicle frame).
"""

from __future__ import annotations

from collections import Counter
from pathlib import Path
from typing import Any, Iterable

import numpy as np

from wild_drive.batch import SLOTS, TASKS

BUILDER_VERSION = "1.0.0"


def _round(array: Any, digits: int = 4) -> list:
    return np.round(np.asarray(array, dtype=float), digits).tolist()


def relative(path: Path, root: Path) -> str:
    try:
        return str(Path(path).resolve().relative_to(root.resolve()))
    except ValueError:
        return str(Path(path).resolve())


def make_record(split: str, sequence: str, sample: dict, action: str, action_source: str, root: Path) -> dict:
    return finish_record(partial_record(split, sequence, sample, root), action, action_source)


def partial_record(split: str, sequence: str, sample: dict, root: Path) -> dict:
    """A record less what the action decides (``labels.action``, ``answers``, ``caption``, ``action``,
    ``action_source``, ``tags``): what one sequence's pass knows before the action vocabulary is fitted."""
    calib = sample["calib"]
    return {
        "split": split,
        "sequence": sequence,
        "timestamp": int(sample["timestamp"]),
        "frame_index": int(sample["frame_index"]),
        "time_s": round(float(sample["time_s"]), 3),
        "paths": {kind: relative(p, root) for kind, p in sorted(sample["frame"].paths.items())},
        "calib": {
            "cam_K": _round(calib.cam_K, 6),
            "cam_RT": _round(calib.cam_RT, 6),
            "lidar_R": _round(calib.lidar_R, 6),
            "lidar_T": _round(calib.lidar_T, 6),
        },
        "labels": {slot: sample["labels"][slot] for slot in SLOTS if slot != "action"},
        "annotator_action": sample["labels"].get("action"),
        "waypoints": _round(sample["waypoints"]),
        "waypoint_mask": [bool(m) for m in sample["waypoint_mask"]],
        "velocity": _round(sample["velocity"]),
        "pose": _round(sample["pose"], 5),
    }


def finish_record(partial: dict, action: str, action_source: str) -> dict:
    """The record of :func:`partial_record` with its action (fields in the manifest's order)."""
    from wild_drive.build import qa

    labels = partial["labels"] | {"action": action}
    labels = {slot: labels[slot] for slot in SLOTS}
    answers = {task: qa.render_answer(task, labels) for task in TASKS}
    head = ("split", "sequence", "timestamp", "frame_index", "time_s", "paths", "calib")
    return {
        **{key: partial[key] for key in head},
        "labels": labels,
        "answers": answers,
        "caption": qa.default_spec().separator.join(answers[t] for t in TASKS),
        "action": action,
        "action_source": action_source,
        "annotator_action": partial["annotator_action"],
        "tags": {"weather": labels["weather"], "illumination": labels["illumination"]},
        **{key: partial[key] for key in ("waypoints", "waypoint_mask", "velocity", "pose")},
    }


def write_jsonl(path: Path, records: Iterable[dict]) -> int:
    """One JSON record per line, written atomically (:mod:`wild_drive.atomic`); returns the count."""
    from wild_drive.atomic import write_jsonl as atomic_jsonl

    return atomic_jsonl(path, records)


def label_distribution(records: list[dict]) -> dict[str, dict[str, int]]:
    """Slot -> value -> count over ``records`` (every vocabulary value listed, zeros included)."""
    from wild_drive.vocab import vocabularies

    vocab = vocabularies()
    out = {}
    for slot in SLOTS:
        counts = Counter(r["labels"][slot] for r in records)
        out[slot] = {value: int(counts.get(value, 0)) for value in vocab[slot]}
    return out


def action_sources(records: list[dict]) -> dict[str, int]:
    return dict(Counter(r["action_source"] for r in records))
