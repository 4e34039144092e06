"""Seconds (or any cumulative reading, such as FLOPs) per stage of one ``WildDrive.predict`` call, read from forward
hooks (the model's code is unchanged).

Stages: ``camera_encoder``, ``lidar_encoder``, ``bridge``, ``llm_prefill``
(the LLM decoder's first call after the bridge: the prompt, the bridge tokens and, for structured decoding, the
forced text up to the first decision), ``llm_decode`` (the rest of the LLM stage, up to the planning state),
``planner``, and ``total``. On CUDA each boundary synchronises, so the figures are the GPU's.
"""

from __future__ import annotations

import time
from collections.abc import Callable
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
    with stage_meter(model, lambda: _now(device)) as seconds:
        yield seconds


@contextmanager
def stage_meter(model: Any, clock: Callable[[], float]):
    """``with stage_meter(model, clock) as amounts: model.predict(batch)``: ``amounts`` then maps each stage to the
    growth of ``clock()`` (a cumulative reading: seconds, FLOPs counted so far) while that stage ran."""
    amounts: dict[str, float] = {stage: 0.0 for stage in STAGES}
    marks: dict[str, float] = {}
    handles = []

    def around(module: Any, stage: str) -> None:
        def before(*_: Any) -> None:
            marks[stage] = clock()

        def after(*_: Any) -> None:
            now = clock()
            amounts[stage] += now - marks.pop(stage)
            marks["last_" + stage] = now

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
            marks["llm"] = clock()

        def llm_after(*_: Any) -> None:
            llm_calls.append(clock() - marks.pop("llm"))

        handles.append(decoder.register_forward_pre_hook(llm_before))
        handles.append(decoder.register_forward_hook(llm_after))
        if model.planner is not None:  # the LLM stage ends where the planner starts
            handles.append(
                model.planner.register_forward_pre_hook(lambda *_: marks.__setitem__("planner_start", clock()))
            )
    start = clock()
    try:
        yield amounts
    finally:
        end = clock()
        for handle in handles:
            handle.remove()
        if llm_calls and "last_bridge" in marks and "planner_start" in marks:
            llm_stage = marks["planner_start"] - marks["last_bridge"]
            amounts["llm_prefill"] = llm_calls[0]
            amounts["llm_decode"] = max(llm_stage - llm_calls[0], 0.0)
        amounts["total"] = end - start
