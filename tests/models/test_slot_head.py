"""The auxiliary slot head: label indexing, masking, and that it learns what the tokens carry."""

from __future__ import annotations

import pytest
import torch

from wild_drive import registry
from wild_drive.batch import SLOTS
from wild_drive.models.heads.base import slot_targets
from wild_drive.plugins import discover

VOCAB = {slot: ("a", "b", "c") for slot in SLOTS}


@pytest.fixture(autouse=True)
def _builtins():
    discover(None)


def _labels(indices):
    return [{slot: VOCAB[slot][k] for slot in SLOTS} for k in indices]


def test_targets_follow_the_vocabulary_order():
    targets = slot_targets(_labels([2, 0]), VOCAB)
    assert targets.shape == (2, len(SLOTS))
    assert targets[:, 0].tolist() == [2, 0]


def test_a_value_outside_the_vocabulary_names_the_slot():
    labels = _labels([0])
    labels[0]["terrain"] = "lava"
    with pytest.raises(ValueError, match="'terrain' has value 'lava'"):
        slot_targets(labels, VOCAB)


def test_default_vocabulary_is_the_benchmarks():
    from wild_drive.build.qa import default_spec

    head = registry.build("slot_head", {"name": "attention_pool"}, in_dim=8)
    assert head.vocab["weather"] == tuple(default_spec().vocab["weather"])
    assert [z.shape[-1] for z in head(torch.randn(2, 5, 8), torch.ones(2, 5, dtype=torch.bool))] == [
        len(head.vocab[slot]) for slot in SLOTS
    ]


def test_masked_tokens_do_not_change_the_logits():
    torch.manual_seed(0)
    head = registry.build("slot_head", {"name": "attention_pool", "vocab": VOCAB}, in_dim=16)
    tokens, mask = torch.randn(3, 6, 16), torch.tensor([[True] * 4 + [False] * 2] * 3)
    other = tokens.clone()
    other[:, 4:] = 100.0 * torch.randn(3, 2, 16)
    for a, b in zip(head(tokens, mask), head(other, mask)):
        assert torch.allclose(a, b, atol=1e-5)
    empty = head(tokens, torch.zeros_like(mask))  # no valid token: finite logits (the bias), no NaN
    assert all(torch.isfinite(z).all() for z in empty)


def test_learns_the_slot_a_token_encodes():
    """Token 0 holds a one-hot of the class among noise tokens: 100 steps reach (near) perfect accuracy."""
    torch.manual_seed(0)
    head = registry.build("slot_head", {"name": "attention_pool", "vocab": VOCAB}, in_dim=16)
    optimiser = torch.optim.Adam(head.parameters(), lr=1e-2)

    def batch(n=64):
        classes = torch.randint(3, (n,))
        tokens = 0.3 * torch.randn(n, 5, 16)
        tokens[torch.arange(n), 0, classes] += 3.0
        return tokens, torch.ones(n, 5, dtype=torch.bool), _labels(classes.tolist())

    first = None
    for _ in range(100):
        tokens, mask, labels = batch()
        loss = head.loss(tokens, mask, labels)
        first = loss.item() if first is None else first
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
    tokens, mask, labels = batch(200)
    predicted = head.predict(tokens, mask)
    accuracy = sum(p["weather"] == t["weather"] for p, t in zip(predicted, labels)) / len(labels)
    assert loss.item() < 0.2 * first
    assert accuracy > 0.95


def test_task_aligned_slots_read_only_their_own_tasks_tokens():
    """With token_task, changing the terrain task's tokens moves terrain / difficulty only; without it, every slot."""
    from wild_drive.batch import TASKS

    torch.manual_seed(0)
    aligned = registry.build("slot_head", {"name": "attention_pool", "vocab": VOCAB, "task_aligned": True}, in_dim=16)
    token_task = torch.arange(len(TASKS)).repeat_interleave(2)  # (10,) two tokens per task
    tokens, mask = torch.randn(2, 10, 16), torch.ones(2, 10, dtype=torch.bool)
    other = tokens.clone()
    terrain = token_task == TASKS.index("terrain")
    other[:, terrain] = torch.randn(2, int(terrain.sum()), 16)
    moved = {
        slot: not torch.allclose(a, b)
        for slot, a, b in zip(SLOTS, aligned(tokens, mask, token_task), aligned(other, mask, token_task))
    }
    assert {slot for slot, m in moved.items() if m} == {"terrain", "difficulty"}
    # the same head without token_task (a bridge that is not task-grouped) pools every token
    assert all(not torch.allclose(a, b) for a, b in zip(aligned(tokens, mask), aligned(other, mask)))
    # a sample whose own-task tokens are all masked stays finite
    none_valid = mask.clone()
    none_valid[:, terrain] = False
    assert all(torch.isfinite(z).all() for z in aligned(tokens, none_valid, token_task))


def _train_where(positions: bool) -> float:
    """One identical 'object' token on a 4 x 4 grid, the class is its column third (left / middle / right):
    only a head that knows where each token lies can tell; returns held-out accuracy (all slots) after 300 steps."""
    torch.manual_seed(0)
    head = registry.build("slot_head", {"name": "attention_pool", "vocab": VOCAB, "positions": positions}, in_dim=16)
    optimiser = torch.optim.Adam(head.parameters(), lr=1e-2)
    cols = torch.arange(16) % 4
    unit = torch.stack((torch.arange(16) // 4, cols), dim=1).float().add(0.5).div(4.0)  # (16, 2) in [0, 1]
    places = torch.cat((unit, torch.zeros(16, 1)), dim=1)  # (16, 3) one modality
    third = torch.tensor([0, 1, 1, 2])  # column -> class

    def batch(n=64):
        where = torch.randint(16, (n,))
        tokens = torch.randn(n, 16, 16)
        tokens[torch.arange(n), where, 0] += 5.0
        return tokens, torch.ones(n, 16, dtype=torch.bool), _labels(third[cols[where]].tolist())

    for _ in range(300):
        tokens, mask, labels = batch()
        loss = head.loss(tokens, mask, labels, positions=places if positions else None)
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
    tokens, mask, labels = batch(300)
    predicted = head.predict(tokens, mask, positions=places if positions else None)
    return sum(p[slot] == t[slot] for p, t in zip(predicted, labels) for slot in SLOTS) / (len(labels) * len(SLOTS))


def test_positions_let_the_head_say_where():
    assert _train_where(positions=True) > 0.7  # measured 0.80
    assert _train_where(positions=False) < 0.6  # the pooled average of identical tokens has no side
    head = registry.build("slot_head", {"name": "attention_pool", "vocab": VOCAB, "positions": True}, in_dim=16)
    with pytest.raises(ValueError, match="without token positions"):
        head(torch.randn(1, 4, 16), torch.ones(1, 4, dtype=torch.bool))
