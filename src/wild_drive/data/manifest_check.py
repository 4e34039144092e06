"""What an OR-C2P manifest record must hold (``wild_drive.build.manifest`` writes it), checked as it is read.

Each fault is a :class:`ManifestError` naming ``<file>:<line>``, the field and what is wrong with it: a missing
field, a value of the wrong type or length (four waypoints, one per ``HORIZONS_S``), an action outside ``ACTIONS``,
a label outside its slot's vocabulary (``conf/benchmark/orc2p.yaml``).
"""

from __future__ import annotations

from functools import lru_cache
from typing import Any

from wild_drive.batch import ACTIONS, HORIZONS_S, SLOTS


class ManifestError(ValueError):
    """A manifest record that is not what the builder writes."""


@lru_cache(maxsize=1)
def _vocab() -> dict[str, tuple[str, ...]]:
    from wild_drive.vocab import vocabularies

    return vocabularies()


def _number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _pairs(value: Any, n: int) -> bool:
    return (
        isinstance(value, list)
        and len(value) == n
        and all(isinstance(p, list) and len(p) == 2 and all(_number(x) for x in p) for p in value)
    )


def check_record(record: Any, where: str) -> dict:
    """``record`` if it is a well-formed manifest record, else a :class:`ManifestError` at ``where`` (file:line)."""
    if not isinstance(record, dict):
        raise ManifestError(f"{where}: a record is a JSON object, got {type(record).__name__}")
    n = len(HORIZONS_S)
    checks = {
        "split": (lambda v: isinstance(v, str), "a string"),
        "sequence": (lambda v: isinstance(v, str) and v != "", "a sequence name"),
        "timestamp": (lambda v: isinstance(v, int) and not isinstance(v, bool), "an integer (ms)"),
        "caption": (lambda v: isinstance(v, str), "a string"),
        "waypoints": (lambda v: _pairs(v, n), f"{n} [x, y] pairs (one per horizon {list(HORIZONS_S)} s)"),
        "waypoint_mask": (
            lambda v: isinstance(v, list) and len(v) == n and all(isinstance(m, bool) for m in v),
            f"{n} booleans",
        ),
        "velocity": (lambda v: isinstance(v, list) and len(v) == 2 and all(_number(x) for x in v), "[vx, vy]"),
        "action": (lambda v: v in ACTIONS, f"one of {list(ACTIONS)}"),
        "labels": (lambda v: isinstance(v, dict), "an object of slot -> value"),
        "tags": (lambda v: isinstance(v, dict) and {"weather", "illumination"} <= set(v), "{weather, illumination}"),
    }
    for field, (ok, expected) in checks.items():
        if field not in record:
            raise ManifestError(f"{where}: field {field!r} is missing")
        if not ok(record[field]):
            value = repr(record[field])
            raise ManifestError(f"{where}: field {field!r} is {value[:80]}, expected {expected}")
    vocab = _vocab()
    for slot in SLOTS:
        value = record["labels"].get(slot)
        if value is None:
            raise ManifestError(f"{where}: field 'labels.{slot}' is missing")
        if value not in vocab[slot]:
            raise ManifestError(
                f"{where}: field 'labels.{slot}' is {value!r}, not in its vocabulary {list(vocab[slot])}"
            )
    return record
