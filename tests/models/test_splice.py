"""Token layout and splicing: where bridge tokens, answers and the planning token land."""

from __future__ import annotations

import pytest
import torch

from wild_drive.models.llm.splice import IGNORE_INDEX, build_layout, label_positions, position_ids_from_mask, splice

PAD, PLAN = 0, 99
# Three samples with prompts and answers of different lengths (ids chosen to be recognisable).
BEFORE = [[11, 12], [21, 22, 23, 24], [31]]
AFTER = [[13], [25, 26], [32, 33, 34]]
ANSWERS = [[14, 15, 16], [27], [35, 36]]
PREFIX_MASK = torch.tensor([[True, True, True], [True, False, True], [False, False, False]])


def expected_row(b: int, with_answer: bool = True) -> tuple[list[int], list[bool], list[int]]:
    """Ids, attention and labels of sample b alone, built by hand (no padding)."""
    n = PREFIX_MASK.shape[1]
    ids = BEFORE[b] + [PAD] * n + AFTER[b] + (ANSWERS[b] + [PLAN] if with_answer else [])
    attend = [True] * len(BEFORE[b]) + PREFIX_MASK[b].tolist() + [True] * (len(ids) - len(BEFORE[b]) - n)
    labels = [IGNORE_INDEX] * (len(BEFORE[b]) + n + len(AFTER[b]))
    labels += (ANSWERS[b] + [IGNORE_INDEX]) if with_answer else []
    return ids, attend, labels


@pytest.mark.parametrize("side", ["left", "right"])
def test_layout_places_every_part(side):
    layout = build_layout(
        before=BEFORE,
        after=AFTER,
        prefix_mask=PREFIX_MASK,
        answers=ANSWERS,
        plan_id=PLAN,
        pad_id=PAD,
        padding_side=side,
    )
    width = max(len(expected_row(b)[0]) for b in range(3))
    assert layout.input_ids.shape == (3, width)
    for b in range(3):
        ids, attend, labels = expected_row(b)
        pad = width - len(ids)
        cols = slice(pad, width) if side == "left" else slice(0, len(ids))
        assert layout.input_ids[b, cols].tolist() == ids
        assert layout.attention_mask[b, cols].tolist() == attend
        assert layout.labels[b, cols].tolist() == labels
        # Padding: not attended, no label.
        outside = torch.ones(width, dtype=torch.bool)
        outside[cols] = False
        assert not layout.attention_mask[b, outside].any()
        assert (layout.labels[b, outside] == IGNORE_INDEX).all()
        start = pad if side == "left" else 0
        assert layout.prefix_positions[b].tolist() == [start + len(BEFORE[b]) + n for n in range(3)]
        assert int(layout.plan_index[b]) == start + len(ids) - 1
        assert layout.input_ids[b, layout.plan_index[b]] == PLAN
        # Positions count attended tokens only: the same numbers whatever the padding.
        real = [i for i, a in enumerate(attend) if a]
        assert layout.position_ids[b, cols][real].tolist() == list(range(len(real)))


def test_layout_without_answers_ends_at_the_prompt():
    layout = build_layout(before=BEFORE, after=AFTER, prefix_mask=PREFIX_MASK, pad_id=PAD, padding_side="left")
    assert layout.plan_index is None
    assert (layout.labels == IGNORE_INDEX).all()
    width = layout.input_ids.shape[1]
    assert (layout.last_index == width - 1).all()
    assert [layout.input_ids[b, -1].item() for b in range(3)] == [a[-1] for a in AFTER]


def test_splice_puts_bridge_tokens_at_their_slots_and_keeps_the_rest():
    layout = build_layout(
        before=BEFORE,
        after=AFTER,
        prefix_mask=PREFIX_MASK,
        answers=ANSWERS,
        plan_id=PLAN,
        pad_id=PAD,
        padding_side="left",
    )
    hidden = 4
    tokens = torch.randn(*layout.input_ids.shape, hidden, requires_grad=True)
    prefix = torch.randn(3, 3, hidden, requires_grad=True)
    out = splice(tokens, prefix, layout.prefix_positions)
    slot = torch.zeros(layout.input_ids.shape, dtype=torch.bool)
    for b in range(3):
        for n in range(3):
            assert torch.equal(out[b, layout.prefix_positions[b, n]], prefix[b, n])
            slot[b, layout.prefix_positions[b, n]] = True
    assert torch.equal(out[~slot], tokens[~slot])
    out.sum().backward()  # differentiable in both inputs; the overwritten token slots get no gradient
    assert torch.equal(prefix.grad, torch.ones_like(prefix))
    assert (tokens.grad[slot] == 0).all() and (tokens.grad[~slot] == 1).all()


def test_label_positions_shift_by_one():
    labels = torch.tensor([[IGNORE_INDEX, IGNORE_INDEX, 7, 8], [IGNORE_INDEX, 5, IGNORE_INDEX, IGNORE_INDEX]])
    rows, cols, targets = label_positions(labels)
    assert rows.tolist() == [0, 0, 1] and cols.tolist() == [1, 2, 0] and targets.tolist() == [7, 8, 5]


def test_position_ids_skip_masked_tokens():
    mask = torch.tensor([[False, False, True, True, False, True]])
    assert position_ids_from_mask(mask).tolist() == [[0, 0, 0, 1, 1, 2]]


def test_layout_rejects_bad_arguments():
    with pytest.raises(ValueError, match="padding_side"):
        build_layout(before=BEFORE, after=AFTER, prefix_mask=PREFIX_MASK, pad_id=PAD, padding_side="middle")
    with pytest.raises(ValueError, match="batch 3"):
        build_layout(before=BEFORE[:2], after=AFTER, prefix_mask=PREFIX_MASK, pad_id=PAD)
    with pytest.raises(ValueError, match="does not fit"):
        splice(torch.zeros(3, 10, 4), torch.zeros(3, 2, 4), torch.zeros(3, 3, dtype=torch.long))


def test_masked_bridge_tokens_keep_their_slots_positions_with_bridge_positions_slots():
    """With ``slots`` the prompt after the bridge sits where it sits with every bridge token present; with
    ``attended`` it moves up by the number masked."""
    full, partial = torch.ones(1, 4, dtype=torch.bool), torch.tensor([[True, False, True, False]])
    kwargs = dict(before=[[1, 2]], after=[[3, 4, 5]], pad_id=0)
    reference = build_layout(prefix_mask=full, **kwargs)
    slots = build_layout(prefix_mask=partial, bridge_positions="slots", **kwargs)
    attended = build_layout(prefix_mask=partial, **kwargs)
    after = slice(2 + 4, 2 + 4 + 3)
    assert slots.position_ids[0, after].tolist() == reference.position_ids[0, after].tolist() == [6, 7, 8]
    assert attended.position_ids[0, after].tolist() == [4, 5, 6]
    assert torch.equal(slots.attention_mask, attended.attention_mask)  # still not attended
