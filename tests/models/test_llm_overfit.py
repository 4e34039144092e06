"""End to end on the CPU: the tiny backbone memorises a fixed (prefix, answer) pair and generates it."""

from __future__ import annotations

import pytest
import torch

STEPS = 80
ANSWERS = ["Weather: foggy, illumination: darkness. Obstacle: tree, direction: front right. Suggestion: stop."]


@pytest.mark.slow  # tens of seconds on 2 busy cores: every step updates a 151,936-row tied embedding
def test_tiny_llm_memorises_an_answer_and_generates_it(tiny_qwen):
    torch.manual_seed(0)
    llm = tiny_qwen()
    prefix = torch.randn(1, 3, llm.hidden_size)
    mask = torch.ones(1, 3, dtype=torch.bool)
    optimiser = torch.optim.AdamW(llm.trainable_parameters(), lr=5e-3, fused=True)
    losses = []
    for _ in range(STEPS):
        loss = llm(prefix, mask, ANSWERS).loss
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
        losses.append(float(loss.detach()))
    assert losses[-1] < 0.05 * losses[0]
    llm.eval()
    texts, plan_state = llm.generate(prefix, mask, max_new_tokens=40)
    assert texts == ANSWERS
    # Generation's planning state equals teacher forcing's on the same answer.
    with torch.no_grad():
        forced = llm(prefix, mask, texts).plan_state
    torch.testing.assert_close(plan_state, forced, atol=1e-4, rtol=1e-4)
