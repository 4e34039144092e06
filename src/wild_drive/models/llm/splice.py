"""Pure token layout and splicing: where the bridge tokens, the answer and the planning token sit.

Each sample is ``before + [N prefix slots] + after (+ answer) (+ plan)``; samples differ in length
(prompts or answers of different lengths), so rows are padded on the left or the right. Positions
are counted over attended tokens only (``cumsum(mask) - 1``), so padding changes nothing for the real
tokens: left and right padding give the same hidden states. A masked-out bridge token is not attended; it
takes no position either (``bridge_positions="attended"``) or keeps its slot's (``"slots"``), so that the
prompt after the bridge sits where it sat with every bridge token present (a hard-routed MoRo-Former masks the
branches its queries left).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import torch

IGNORE_INDEX = -100
BRIDGE_POSITIONS = ("attended", "slots")  # what a masked bridge token counts in the positions: nothing, or its slot


@dataclass
class SpliceLayout:
    input_ids: torch.Tensor  # (B, L) long; pad id at padding and prefix slots
    attention_mask: torch.Tensor  # (B, L) bool; prefix slots follow prefix_mask
    position_ids: torch.Tensor  # (B, L) long; index among attended tokens
    labels: torch.Tensor  # (B, L) long; answer ids at answer positions, IGNORE_INDEX elsewhere
    prefix_positions: torch.Tensor  # (B, N) long; column of bridge token n in row b
    plan_index: torch.Tensor | None  # (B,) long; column of the planning token, None without one
    last_index: torch.Tensor  # (B,) long; column of each row's last real token


def position_ids_from_mask(mask: torch.Tensor) -> torch.Tensor:
    """(B, L) bool -> (B, L) long positions counting only attended tokens (0 before the first)."""
    return (mask.long().cumsum(dim=-1) - 1).clamp(min=0)


def build_layout(
    *,
    before: Sequence[Sequence[int]],
    after: Sequence[Sequence[int]],
    prefix_mask: torch.Tensor,
    answers: Sequence[Sequence[int]] | None = None,
    plan_id: int | None = None,
    pad_id: int,
    padding_side: str = "right",
    bridge_positions: str = "attended",
) -> SpliceLayout:
    """Lay out ``before + prefix(N) + after + answer + [plan_id]`` per row, padded to the longest row.

    ``prefix_mask`` (B, N) bool marks the bridge tokens that exist; the labels hold the answer ids
    (Hugging Face convention: aligned with ``input_ids``, the shift happens in the loss).
    """
    if padding_side not in ("left", "right"):
        raise ValueError(f"padding_side must be 'left' or 'right', got {padding_side!r}")
    batch, num_prefix = prefix_mask.shape
    if len(before) != batch or len(after) != batch or (answers is not None and len(answers) != batch):
        raise ValueError(
            f"build_layout: {len(before)} before / {len(after)} after / "
            f"{'-' if answers is None else len(answers)} answers for a prefix_mask of batch {batch}"
        )
    answers = answers if answers is not None else [[] for _ in range(batch)]
    plan = [plan_id] if plan_id is not None else []
    rows, answer_spans = [], []
    for b in range(batch):  # token lists of different lengths: the one loop is at the tokenizer level
        head = list(before[b]) + [pad_id] * num_prefix + list(after[b])
        rows.append(head + list(answers[b]) + plan)
        answer_spans.append((len(head), len(head) + len(answers[b])))
    lengths = torch.tensor([len(r) for r in rows], dtype=torch.long)  # (B,)
    width = int(lengths.max())
    offset = width - lengths if padding_side == "left" else torch.zeros_like(lengths)  # (B,)

    columns = torch.arange(width)  # (L,)
    start = offset[:, None]
    real = (columns >= start) & (columns < start + lengths[:, None])  # (B, L)
    flat = torch.tensor([t for r in rows for t in r], dtype=torch.long)
    input_ids = torch.full((batch, width), pad_id, dtype=torch.long)
    input_ids[real] = flat  # row-major fill keeps each row's order

    before_len = torch.tensor([len(x) for x in before], dtype=torch.long)
    prefix_positions = offset[:, None] + before_len[:, None] + torch.arange(num_prefix)[None]  # (B, N)
    attention_mask = real.clone()
    rows_index = torch.arange(batch)[:, None].expand(batch, num_prefix)
    attention_mask[rows_index, prefix_positions] = prefix_mask.to(torch.bool).cpu()

    span = torch.tensor(answer_spans, dtype=torch.long) + offset[:, None]  # (B, 2)
    in_answer = (columns >= span[:, :1]) & (columns < span[:, 1:])  # (B, L)
    labels = torch.where(in_answer, input_ids, torch.full_like(input_ids, IGNORE_INDEX))
    last_index = offset + lengths - 1
    return SpliceLayout(
        input_ids=input_ids,
        attention_mask=attention_mask,
        position_ids=position_ids_from_mask(real if bridge_positions == "slots" else attention_mask),
        labels=labels,
        prefix_positions=prefix_positions,
        plan_index=last_index.clone() if plan_id is not None else None,
        last_index=last_index,
    )


def splice(token_embeds: torch.Tensor, prefix_embeds: torch.Tensor, prefix_positions: torch.Tensor) -> torch.Tensor:
    """Place the bridge tokens into the token embeddings (out of place, differentiable in both).

    token_embeds (B, L, H), prefix_embeds (B, N, H), prefix_positions (B, N) -> (B, L, H).
    """
    if prefix_embeds.shape[:2] != prefix_positions.shape or prefix_embeds.shape[-1] != token_embeds.shape[-1]:
        raise ValueError(
            f"splice: prefix_embeds {tuple(prefix_embeds.shape)} does not fit positions "
            f"{tuple(prefix_positions.shape)} / token_embeds {tuple(token_embeds.shape)}"
        )
    batch, num_prefix = prefix_positions.shape
    rows = torch.arange(batch, device=token_embeds.device)[:, None].expand(batch, num_prefix)
    return token_embeds.index_put(
        (rows, prefix_positions.to(token_embeds.device)), prefix_embeds.to(token_embeds.dtype)
    )


def label_positions(labels: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Where next-token targets exist: (rows, source columns, target ids), source = target column - 1.

    labels (B, L) -> three (K,) tensors; the hidden state at (row, column) predicts the target.
    """
    targets = labels[:, 1:]  # (B, L-1)
    rows, cols = (targets != IGNORE_INDEX).nonzero(as_tuple=True)
    return rows, cols, targets[rows, cols]
