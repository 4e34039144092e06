"""Parameter counts per component (the model's direct children: encoders, bridge, LLM, planner, heads)."""

from __future__ import annotations

from collections.abc import Iterable

import torch


def parameter_counts(model: torch.nn.Module, trainable: Iterable[torch.nn.Parameter]) -> dict[str, dict[str, int]]:
    """``{component: {"total": n, "trainable": m}, ..., "all": {...}}``; ``trainable`` the parameters that training
    updates. A parameter shared by two components (tied weights) counts once, in the first that holds it."""
    chosen = {id(p) for p in trainable}
    seen: set[int] = set()
    counts: dict[str, dict[str, int]] = {}
    for name, child in model.named_children():
        total = train = 0
        for p in child.parameters():
            if id(p) in seen:
                continue
            seen.add(id(p))
            total += p.numel()
            train += p.numel() if id(p) in chosen else 0
        counts[name] = {"total": total, "trainable": train}
    counts["all"] = {key: sum(c[key] for c in counts.values()) for key in ("total", "trainable")}
    return counts
