"""End to end on the CPU: the tiny backbone memorises fixed (prefix, answer) pairs and generates them."""

from __future__ import annotations

import pytest
import torch

from wild_drive.models.llm.qwen_models import Qwen2Tiny

ANSWERS = [
    "Weather: sunny, illumination: daylight. Suggestion: go straight.",
    "Weather: foggy, illumination: darkness. Suggestion: stop.",
    "Terrain: mud, difficulty: hard. Suggestion: turn left.",
    "Obstacle: tree, direction: front right, distance: near.",
]


@pytest.mark.slow  # ~40 s on 2 cores: 150 optimiser steps over a 151,936-row tied embedding
def test_tiny_llm_memorises_answers_and_generates_them(pytestconfig):
    torch.manual_seed(0)
    llm = Qwen2Tiny(
        cache_dir=str(pytestconfig.cache.mkdir("wild_drive_qwen_tokenizer")), hidden_size=128, num_layers=4,
        num_heads=4, num_kv_heads=2, intermediate_size=512, seed=0,
    )
    prefix = torch.randn(4, 3, llm.hidden_size)  # a distinct scene per answer
    mask = torch.ones(4, 3, dtype=torch.bool)
    optimiser = torch.optim.AdamW(llm.trainable_parameters(), lr=3e-3, fused=True)
    losses = []
    for _ in range(150):
        loss = llm(prefix, mask, ANSWERS).loss
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
        losses.append(float(loss))
    assert losses[-1] < 0.05 * losses[0]
    llm.eval()
    texts, plan_state = llm.generate(prefix, mask, max_new_tokens=32)
    assert texts == ANSWERS
    # Generation's planning state equals teacher forcing's on the same answers.
    with torch.no_grad():
        forced = llm(prefix, mask, texts).plan_state
    torch.testing.assert_close(plan_state, forced, atol=1e-4, rtol=1e-4)
