"""``auto``: the oracle labels where a frame has them (synthetic worlds), else its scene text."""

from __future__ import annotations

from typing import Any

from wild_drive.data.annotators.base import Annotator
from wild_drive.data.annotators.oracle import OracleAnnotator
from wild_drive.data.annotators.scene_text import SceneTextAnnotator
from wild_drive.registry import register


@register("annotator", "auto")
class AutoAnnotator(Annotator):
    def __init__(self, *, on_unmapped: str = "skip") -> None:
        super().__init__()
        self.oracle = OracleAnnotator()
        self.scene_text = SceneTextAnnotator(on_unmapped=on_unmapped)
        self.unmapped = self.scene_text.unmapped

    def annotate(self, frame: Any) -> dict[str, str]:
        if "labels" in frame.paths:
            return self.oracle(frame)
        return self.scene_text(frame)
