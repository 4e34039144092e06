"""``oracle``: the synthetic world's ground-truth ``labels/<ts>.json`` (``frame.labels()``)."""

from __future__ import annotations

from typing import Any

from wild_drive.data.annotators.base import AnnotationFailure, Annotator, check_labels
from wild_drive.registry import register


@register("annotator", "oracle")
class OracleAnnotator(Annotator):
    def annotate(self, frame: Any) -> dict[str, str]:
        labels = frame.labels()
        if labels is None:
            raise AnnotationFailure(
                f"{frame}: no labels/ file (oracle needs a synthetic world)", reason="oracle: no labels file"
            )
        path = frame.paths.get("labels", frame)
        return check_labels(labels, str(path))
