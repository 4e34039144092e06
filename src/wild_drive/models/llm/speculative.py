"""Temporal speculative decoding: the previous frame's answer drafts this frame's.

Consecutive frames of a sequence mostly share their slot values, so the previous frame's answer of the same sequence
is fed whole with the prompt (one forward pass) and verified decision by decision; decoding goes on from the first
slot the model decides otherwise, and the draft's later slots are offered again after it
(:meth:`StructuredDecoder.decode` with ``drafts``). The output is that of structured decoding; only the number of
forward passes changes.

The draft of a frame is the answer of the frame before it in time, so the frames of one sequence are decoded one after
another (the rows of a batch that belong to different sequences still go together). A frame with no earlier frame of
its sequence seen (the first, or one out of time order) is decoded without a draft.
"""

from __future__ import annotations

from typing import Any

import torch

from wild_drive.models.llm.structured import Decoded, StructuredDecoder


class TemporalSpeculativeDecoder(StructuredDecoder):
    """``decoder(llm, prefix_embeds, prefix_mask, batch)``: ``batch.sequence`` / ``batch.timestamp`` order the rows.
    ``accepted`` / ``drafted``: slots accepted from drafts and slots drafted so far (the acceptance rate's terms)."""

    name = "speculative"

    def __init__(self, spec: Any = None) -> None:
        super().__init__(spec)
        self.previous: dict[str, tuple[int, dict[str, str]]] = {}  # sequence -> (timestamp, answer)
        self.accepted = self.drafted = self.frames = self.passes = self.calls = 0

    def reset(self) -> None:
        self.previous.clear()
        self.accepted = self.drafted = self.frames = self.passes = self.calls = 0

    def __call__(self, llm: Any, prefix_embeds: torch.Tensor, prefix_mask: torch.Tensor, batch: Any = None):
        if batch is None:
            raise ValueError("temporal speculative decoding needs the batch's sequence and timestamp of each row")
        sequences, stamps = list(batch.sequence), [int(t) for t in batch.timestamp]
        texts: list[str | None] = [None] * len(sequences)
        states: list[torch.Tensor | None] = [None] * len(sequences)
        remaining = list(range(len(sequences)))
        while remaining:  # each round: at most one row per sequence, the earliest left of it
            seen, rows = set(), []
            for i in sorted(remaining, key=lambda i: stamps[i]):
                if sequences[i] not in seen:
                    seen.add(sequences[i])
                    rows.append(i)
            drafts = [self._draft(sequences[i], stamps[i]) for i in rows]
            out = self.decode(llm, prefix_embeds[rows], prefix_mask[rows], drafts=drafts)
            self._count(out, drafts)
            for k, i in enumerate(rows):
                texts[i], states[i] = out.texts[k], out.plan_state[k]
                self.previous[sequences[i]] = (stamps[i], out.labels[k])
            remaining = [i for i in remaining if i not in set(rows)]
        return texts, torch.stack(states)

    def _draft(self, sequence: str, stamp: int) -> dict[str, str] | None:
        earlier = self.previous.get(sequence)
        return earlier[1] if earlier is not None and earlier[0] < stamp else None

    def _count(self, out: Decoded, drafts: list) -> None:
        self.frames += len(drafts)
        self.passes += out.forward_passes
        self.calls += 1
        for k, draft in enumerate(drafts):
            if draft is not None:
                self.drafted += len(draft)
                self.accepted += out.accepted_slots[k]

    def acceptance(self) -> dict[str, float]:
        """Slots taken whole from the drafts over slots drafted; frames; decoder forward passes per decoding call
        (structured decoding without drafts: one per decision, and one for the planning token)."""
        return {
            "acceptance_rate": self.accepted / self.drafted if self.drafted else float("nan"),
            "drafted_slots": self.drafted,
            "frames": self.frames,
            "passes_per_call": self.passes / self.calls if self.calls else float("nan"),
        }
