"""Annotator contract: a frame -> canonical OR-C2P labels (paper section IV-A).

``annotator(frame)`` returns ``{slot: value}`` for every slot of ``SCENE_SLOTS`` (``SLOTS`` less
``action``: the action comes from the trajectory, see ``wild_drive.build.actions``), each value in
its closed vocabulary. A frame that cannot be annotated raises :class:`AnnotationFailure`, whose
``reason`` is a short stable string the builder counts (``"scene_text: no obstacle"``).
An annotator may add ``"action"`` (what its source suggests); the builder keeps it apart.
``unmapped`` counts, per slot, the frames where the source said something that could not be mapped.
"""

from __future__ import annotations

from collections import Counter
from typing import Any, Mapping

from wild_drive.batch import SLOTS

SCENE_SLOTS = tuple(s for s in SLOTS if s != "action")


class AnnotationFailure(ValueError):
    """A frame the annotator cannot label; ``reason`` is the counted category, the message the detail."""

    def __init__(self, message: str, *, reason: str) -> None:
        super().__init__(message)
        self.reason = reason


class Annotator:
    """Base class of the ``annotator`` kind."""

    def __init__(self) -> None:
        self.unmapped: Counter[str] = Counter()

    def __call__(self, frame: Any) -> dict[str, str]:
        return self.annotate(frame)

    def annotate(self, frame: Any) -> dict[str, str]:
        raise NotImplementedError

    def stats(self) -> dict[str, Any]:
        return {"unmapped": dict(self.unmapped)}


def check_labels(labels: Mapping[str, Any], source: str, slots: tuple[str, ...] = SCENE_SLOTS) -> dict[str, str]:
    """The ``slots`` of ``labels``, each checked against its vocabulary (error names the field and source)."""
    from wild_drive.vocab import vocabularies

    vocab = vocabularies()
    out = {}
    for slot in slots:
        if slot not in labels:
            raise AnnotationFailure(f"{source}: no {slot!r} label", reason=f"missing {slot}")
        value = labels[slot]
        if value not in vocab[slot]:
            raise AnnotationFailure(
                f"{source}: {slot} = {value!r} is not in its vocabulary {vocab[slot]}", reason=f"bad {slot}"
            )
        out[slot] = value
    return out
