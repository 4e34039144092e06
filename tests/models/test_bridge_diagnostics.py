"""``query_collapse``: 1 for queries that vary together, near 0 for independent ones, per task."""

from __future__ import annotations

import pytest
import torch

from wild_drive.models.bridges.diagnostics import query_collapse


def test_collapsed_and_independent_tasks():
    torch.manual_seed(0)
    shared = torch.randn(64, 1, 16)  # task 0: three queries = one sample-dependent vector + constant offsets
    collapsed = shared + torch.randn(1, 3, 16) * 5.0
    independent = torch.randn(64, 3, 16)  # task 1
    outputs = torch.cat((collapsed, independent), dim=1)  # (B, 6, C)
    scores = query_collapse(outputs, torch.tensor([0, 0, 0, 1, 1, 1]))
    assert scores[0] == pytest.approx(1.0, abs=1e-5)
    assert abs(float(scores[1])) < 0.1


def test_single_query_task_is_nan_and_one_sample_is_refused():
    outputs = torch.randn(4, 3, 8)
    scores = query_collapse(outputs, torch.tensor([0, 0, 1]))
    assert torch.isfinite(scores[0]) and torch.isnan(scores[1])
    with pytest.raises(ValueError, match="at least two samples"):
        query_collapse(outputs[:1], torch.tensor([0, 0, 1]))
