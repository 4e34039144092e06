"""Seconds per stage of one ``WildDrive.predict`` call, read from forward hooks (the model's code is unchanged).

Stages: ``camera_encoder``, ``lidar_encoder``, ``bridge``, ``llm_prefill``
(the LLM decoder's first call after the bridge: the prompt, the bridge tokens and, for structured decoding, the
forced text up to the first decision), ``llm_decode`` (the rest of the LLM stage, up to the planning state),
``planner``, and ``total``. On CUDA each boundary synchronises, so the figures are the GPU's.
"""

from __future__ import annotations

import time
from contextlib import contextmanager
from typing import Any

import torch

STAGES = ("camera_encoder", "lidar_encoder", "bridge", "llm_prefill", "llm_decode", "planner")


def _now(device: torch.device) -> float:
    if device.type == "cuda":
        torch.cuda.synchronize(device)
    return time.perf_counter()


@contextmanager
def stage_timer(model: Any):
    """``with stage_timer(model) as seconds: model.predict(batch)``; ``seconds`` then maps each stage to seconds."""
    device = next(model.parameters()).device
    seconds: dict[str, float] = {stage: 0.0 for stage in STAGES}
    marks: dict[str, float] = {}
    handles = []

    def around(module: Any, stage: str) -> None:
        def before(*_: Any) -> None:
            marks[stage] = _now(device)

        def after(*_: Any) -> None:
            seconds[stage] += _now(device) - marks.pop(stage)
            marks["last_" + stage] = time.perf_counter()

        handles.append(module.register_forward_pre_hook(before))
        handles.append(module.register_forward_hook(after))

    for stage in ("camera_encoder", "lidar_encoder", "bridge", "planner"):
        module = getattr(model, stage, None)
        if module is not None:
            around(module, stage)
    llm_calls: list[float] = []
    if getattr(model, "llm", None) is not None:
        decoder = model.llm.causal_lm.model

        def llm_before(*_: Any) -> None:
            marks["llm"] = _now(device)

        def llm_after(*_: Any) -> None:
            llm_calls.append(_now(device) - marks.pop("llm"))

        handles.append(decoder.register_forward_pre_hook(llm_before))
        handles.append(decoder.register_forward_hook(llm_after))
        if model.planner is not None:  # the LLM stage ends where the planner starts
            handles.append(model.planner.register_forward_pre_hook(lambda *_: marks.__setitem__("planner_start",
                                                                                                _now(device))))
    start = _now(device)
    try:
        yield seconds
    finally:
        end = _now(device)
        for handle in handles:
            handle.remove()
        if llm_calls and "last_bridge" in marks and "planner_start" in marks:
            llm_stage = marks["planner_start"] - marks["last_bridge"]
            seconds["llm_prefill"] = llm_calls[0]
            seconds["llm_decode"] = max(llm_stage - llm_calls[0], 0.0)
        seconds["total"] = end - start
