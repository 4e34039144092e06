"""``scene_text``: ORAD-3D's VLM scene description -> canonical labels (keyword / synonym parser).

The text has four numbered fields, "1.Weather: ... 2.Passable Area: ... 3.Obstacles Affecting
Vehicle Movement: ... 4.Recommended Driving Decision: ...". Each slot is read from its field
(``FIELD_OF``), and, for the slots the four fields do not name (terrain and difficulty usually sit in
the passable-area field), from the fields listed after it, then the whole text. Field headers are
recognised by keyword, so numbering or wording variants still split; a text with no recognisable
field is read as a whole. The words of each slot are in ``keywords.TABLES``.

A slot that no field mentions is counted in ``unmapped`` and, by default, fails the frame
(``on_unmapped="skip"``; the builder counts it as ``scene_text: no <slot>``); with
``on_unmapped="default"`` it takes ``DEFAULTS[slot]`` instead. When the obstacle is "none" its
direction and distance are "none" too; when an obstacle is named without a direction or distance
that is counted as unmapped like any other slot.
"""

from __future__ import annotations

import re
from typing import Any

from wild_drive.data.annotators.base import SCENE_SLOTS, AnnotationFailure, Annotator, check_labels
from wild_drive.data.annotators.keywords import pick
from wild_drive.registry import register

FIELDS = ("weather", "passable", "obstacles", "decision")
_HEADER = re.compile(r"(?:^|\s)(\d)\s*[.)、:]\s*([A-Za-z][A-Za-z /&\-]{2,60}?)\s*[:：]", re.MULTILINE)
_FIELD_WORDS = {
    "weather": ("weather", "light", "illumination", "environment"),
    "passable": ("passable", "drivable", "driveable", "road", "area", "terrain"),
    "obstacles": ("obstacle", "hazard", "object"),
    "decision": ("decision", "driving", "recommend", "suggest", "action"),
}
# Where each slot is looked for, in order ("text" = the whole description).
FIELD_OF = {
    "weather": ("weather", "text"),
    "illumination": ("weather", "text"),
    "availability": ("passable",),
    "free_space": ("passable",),
    "terrain": ("passable", "obstacles", "text"),
    "difficulty": ("passable", "decision", "text"),
    "obstacle": ("obstacles",),
    "obstacle_direction": ("obstacles",),
    "obstacle_distance": ("obstacles",),
    "action": ("decision",),
}
DEFAULTS = {
    "weather": "sunny",
    "illumination": "daylight",
    "availability": "clear",
    "free_space": "front",
    "terrain": "dirt",
    "difficulty": "moderate",
    "obstacle": "unknown",
    "obstacle_direction": "front",
    "obstacle_distance": "mid",
}


def split_fields(text: str) -> dict[str, str]:
    """Field name -> its text, for the recognised numbered fields, plus "text" (everything)."""
    headers = list(_HEADER.finditer(text))
    fields: dict[str, str] = {"text": text}
    for i, header in enumerate(headers):
        end = headers[i + 1].start() if i + 1 < len(headers) else len(text)
        title = header.group(2).lower()
        name = next((f for f in FIELDS if any(w in title for w in _FIELD_WORDS[f])), None)
        if name is not None and name not in fields:
            fields[name] = text[header.end() : end].strip()
    return fields


def parse_scene_text(text: str) -> dict[str, str | None]:
    """Slot -> value (None where the text says nothing mappable) for SCENE_SLOTS and ``action``."""
    fields = split_fields(text)
    if len(fields) == 1:  # no numbered field recognised: read the whole text for everything
        fields = {name: text for name in FIELDS} | {"text": text}
    labels: dict[str, str | None] = {}
    for slot, sources in FIELD_OF.items():
        labels[slot] = next((v for v in (pick(slot, fields[s]) for s in sources if s in fields) if v), None)
    if labels["obstacle"] == "none":
        labels["obstacle_direction"] = labels["obstacle_distance"] = "none"
    return labels


@register("annotator", "scene_text")
class SceneTextAnnotator(Annotator):
    def __init__(self, *, on_unmapped: str = "skip") -> None:
        super().__init__()
        if on_unmapped not in ("skip", "default"):
            raise ValueError(f"scene_text annotator: on_unmapped must be 'skip' or 'default', got {on_unmapped!r}")
        self.on_unmapped = on_unmapped

    def annotate(self, frame: Any) -> dict[str, str]:
        text = frame.scene_text()
        if text is None:
            raise AnnotationFailure(f"{frame}: no scene_data/ text", reason="scene_text: no scene text")
        return self.from_text(text, source=str(frame.paths.get("scene", frame)))

    def from_text(self, text: str, source: str = "scene text") -> dict[str, str]:
        parsed = parse_scene_text(text)
        missing = [slot for slot in SCENE_SLOTS if parsed[slot] is None]
        self.unmapped.update(missing)
        if missing and self.on_unmapped == "skip":
            raise AnnotationFailure(
                f"{source}: cannot map {missing} from {text[:200]!r}", reason=f"scene_text: no {missing[0]}"
            )
        labels = {slot: parsed[slot] or DEFAULTS[slot] for slot in SCENE_SLOTS}
        out = check_labels(labels, source)
        if parsed["action"] is not None:
            out["action"] = parsed["action"]
        return out
