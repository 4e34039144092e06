"""Structured decoding of the caption: the template forced, each slot value greedy within its vocabulary.

The answer is fixed text around ten closed-vocabulary slots (:mod:`~wild_drive.models.llm.caption_grammar`), so a
forward pass is needed only at a *decision* (a token with two or more allowed options): the forced tokens before it go
in together. The decision takes the argmax over the allowed tokens only (their rows of the LM head), which is
greedy decoding whenever greedy's own choice is allowed; the planning token follows the closing ``<|im_end|>``, as in
training. The prompt text before the bridge tokens is the same for every sample (the system prompt and the
instruction; with ``llm.prompt_layout=text_first`` the questions too): its KV cache is computed once per model and
copied into each batch, so a batch's first pass feeds only the bridge tokens and the prompt after them. Rows of a
batch advance together; a row with fewer tokens to feed pads with tokens masked out of attention (positions count
attended tokens only, as in ``splice.py``), so padding changes nothing. The result always parses.

``drafts`` (one slot-value dict or None per row) turns on speculative verification
(:mod:`~wild_drive.models.llm.speculative`): the whole drafted answer goes into the first forward pass, each of its
decisions is checked against the model's choice there, and what follows the first mismatch leaves attention; decoding
goes on from the model's choice, and once that slot's value is complete the draft's values of the slots after it are
fed again with the next pass and checked alike. The output is the same as without drafts.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import torch

from wild_drive.models.llm.caption_grammar import DONE, CaptionGrammar, State


@dataclass
class Decoded:
    texts: list[str]
    plan_state: torch.Tensor  # (B, hidden) at <|plan|>
    labels: list[dict[str, str]]  # slot values per row
    forward_passes: int  # decoder calls for the batch (prefix cache excluded)
    accepted_slots: list[int] = field(default_factory=list)  # per row: draft slots accepted (drafts only)


@dataclass
class _Rows:
    """What the batch has fed so far: the cache, the attention mask over it, each row's automaton state."""

    cache: Any
    mask: torch.Tensor  # (B, L) bool over every cached column
    slots: torch.Tensor  # (B, L) bool, masked bridge tokens that keep a position (bridge_positions="slots")
    states: list[State]
    pending: list[list[int]]  # tokens each row feeds next (the last chosen token and the forced run after it)
    values: list[dict[str, str]]
    plan_state: torch.Tensor  # (B, hidden), filled as rows finish
    done: list[bool]
    drafts: list[dict[str, str] | None]
    # per row, the drafted decisions inside its pending tokens: (index in pending, state decided at, drafted token)
    checks: list[list[tuple[int, State, int]]]
    accepted: list[int]  # per row, slots taken whole from its draft


def head_rows(llm: Any, token_ids: torch.Tensor) -> torch.Tensor:
    """``(K, hidden)`` float rows of the LM head for ``token_ids`` (Qwen2.5 ids; dequantised if the head is int8)."""
    head = llm.causal_lm.get_output_embeddings()
    weight = head.weight() if callable(getattr(head, "weight", None)) else head.weight
    weight = weight.dequantize() if weight.is_quantized else weight
    return weight[llm.vocab_rows(token_ids.to(weight.device))].float()


class StructuredDecoder:
    """``decoder(llm, prefix_embeds, prefix_mask, batch=None)`` -> (texts, plan_state); ``decode`` gives the
    :class:`Decoded` with slot values and counts. ``llm``: a :class:`~wild_drive.models.llm.qwen.QwenBackbone`."""

    name = "structured"

    def __init__(self, spec: Any = None) -> None:
        self.spec = spec
        self._grammar: tuple[int, CaptionGrammar] | None = None
        self._head: tuple[tuple, tuple[dict[int, int], torch.Tensor]] | None = None
        self.last: Decoded | None = None

    def __call__(self, llm: Any, prefix_embeds: torch.Tensor, prefix_mask: torch.Tensor, batch: Any = None):
        self.last = self.decode(llm, prefix_embeds, prefix_mask)
        return self.last.texts, self.last.plan_state

    # ------------------------------------------------------------------ pieces computed once
    def grammar(self, llm: Any) -> CaptionGrammar:
        if self._grammar is None or self._grammar[0] != id(llm.tokenizer):
            self._grammar = (id(llm.tokenizer), CaptionGrammar(llm.tokenizer, llm.end_token_id, self.spec))
        return self._grammar[1]

    def prefix_cache(
        self, llm: Any, device: torch.device, dtype: torch.dtype
    ) -> list[tuple[torch.Tensor, torch.Tensor]]:
        """Per layer (keys, values) ``(1, kv_heads, P, head_dim)`` of the prompt before the bridge tokens: the
        model's own (:meth:`~wild_drive.models.llm.qwen.QwenBackbone.text_prefix_cache`), computed once per model."""
        return llm.text_prefix_cache(device, dtype)

    # ------------------------------------------------------------------ decoding
    @torch.no_grad()
    def decode(
        self,
        llm: Any,
        prefix_embeds: torch.Tensor,
        prefix_mask: torch.Tensor,
        drafts: list[dict[str, str] | None] | None = None,
    ) -> Decoded:
        from transformers import DynamicCache

        from wild_drive.build.qa import render_caption

        llm._prefix_parts(prefix_embeds, prefix_mask)  # shape checks
        grammar = self.grammar(llm)
        batch, device = prefix_embeds.shape[0], prefix_embeds.device
        drafts = list(drafts) if drafts is not None else [None] * batch
        if len(drafts) != batch:
            raise ValueError(f"structured decoding: {len(drafts)} drafts for a batch of {batch}")
        embed_dtype = llm.embed(torch.full((1, 1), llm.pad_token_id, device=device)).dtype
        cache = DynamicCache()
        for index, (keys, values) in enumerate(self.prefix_cache(llm, device, embed_dtype)):
            cache.update(
                keys.expand(batch, -1, -1, -1).contiguous(), values.expand(batch, -1, -1, -1).contiguous(), index
            )
        start_tokens, start_state = grammar.start()
        rows = _Rows(
            cache=cache,
            mask=torch.ones(batch, len(llm.prompt_before), dtype=torch.bool, device=device),
            slots=torch.zeros(batch, len(llm.prompt_before), dtype=torch.bool, device=device),
            states=[start_state] * batch,
            pending=[list(start_tokens) for _ in range(batch)],
            values=[{} for _ in range(batch)],
            plan_state=prefix_embeds.new_zeros(batch, llm.hidden_size).float(),
            done=[False] * batch,
            drafts=drafts,
            checks=[[] for _ in range(batch)],
            accepted=[0] * batch,
        )
        for b in range(batch):
            self._extend_draft(llm, grammar, rows, b)
        # first pass: bridge tokens, the prompt after them, then each row's forced start (and its whole draft)
        after = torch.tensor(llm.prompt_after, device=device)[None].expand(batch, -1)  # (B, A)
        lead = torch.cat((prefix_embeds.to(embed_dtype), llm.embed(after)), dim=1)  # (B, N + A, hidden)
        lead_mask = torch.cat((prefix_mask.bool(), torch.ones_like(after, dtype=torch.bool)), dim=1)
        lead_slots = torch.zeros_like(lead_mask)
        if getattr(llm, "bridge_positions", "attended") == "slots":
            lead_slots[:, : prefix_mask.shape[1]] = ~prefix_mask.bool()
        hidden, columns = self._feed(
            llm, rows, lead, lead_mask, lead_slots
        )  # (B, W, hidden), (B,) first pending column
        self._decide(llm, grammar, rows, hidden, columns)
        passes = 1
        while not all(rows.done):
            hidden, columns = self._feed(llm, rows)
            self._decide(llm, grammar, rows, hidden, columns)
            passes += 1
        texts = [render_caption(values, grammar.spec) for values in rows.values]
        return Decoded(
            texts,
            rows.plan_state.to(prefix_embeds.dtype),
            rows.values,
            passes,
            rows.accepted if any(d is not None for d in drafts) else [],
        )

    def _feed(
        self,
        llm: Any,
        rows: _Rows,
        lead: torch.Tensor | None = None,
        lead_mask: torch.Tensor | None = None,
        lead_slots: torch.Tensor | None = None,
    ):
        """One decoder call on every row's pending tokens (after ``lead`` embeddings, first pass only); returns the
        ``(B, W, hidden)`` hidden states of the pending tokens and ``(B,)`` their first column in the cache mask."""
        batch, device = rows.mask.shape[0], rows.mask.device
        width = max(len(p) for p in rows.pending)
        ids = torch.full((batch, width), llm.pad_token_id, dtype=torch.long)
        real = torch.zeros(batch, width, dtype=torch.bool)
        for b, tokens in enumerate(rows.pending):  # token lists: the one loop is at the tokenizer level
            ids[b, : len(tokens)] = torch.tensor(tokens, dtype=torch.long)
            real[b, : len(tokens)] = True
        ids, real = ids.to(device), real.to(device)
        embeds = llm.embed(ids)  # (B, W, hidden)
        lead_width, slots = 0, torch.zeros_like(real)
        if lead is not None:
            embeds, real, lead_width = (
                torch.cat((lead, embeds), dim=1),
                torch.cat((lead_mask, real), dim=1),
                lead.shape[1],
            )
            slots = torch.cat((lead_slots, slots), dim=1)
        start = rows.mask.shape[1]
        rows.mask = torch.cat((rows.mask, real), dim=1)
        rows.slots = torch.cat((rows.slots, slots), dim=1)
        counted = rows.mask | rows.slots  # attended tokens, and masked bridge tokens that keep their slot
        positions = (counted.long().cumsum(-1) - 1).clamp(min=0)[:, start:]  # (B, W') tokens counted before
        out = llm._decode(embeds, rows.mask, positions, rows.cache)
        rows.pending = [[] for _ in range(batch)]
        columns = torch.full((batch,), start + lead_width, dtype=torch.long)
        return out.last_hidden_state[:, lead_width:], columns

    def head_table(self, llm: Any, device: torch.device) -> tuple[dict[int, int], torch.Tensor]:
        """The LM head's rows of every token a decision can choose, ``(U, hidden)`` float, and token -> row; taken
        once per model (a quantised head is dequantised once, not at every decision)."""
        grammar = self.grammar(llm)
        head = llm.causal_lm.get_output_embeddings()
        key = (id(llm), id(head), device)
        if self._head is None or self._head[0] != key:
            tokens = sorted(
                {t for trie in grammar.tries for kids in trie.children.values() for t in kids}
                | {lit[0] for lit in grammar.literals[1:]}
            )
            rows = head_rows(llm, torch.tensor(tokens)).to(device)
            self._head = (key, ({t: i for i, t in enumerate(tokens)}, rows))
        return self._head[1]

    def _choose(self, llm: Any, hidden: torch.Tensor, options: list[tuple[int, ...]]) -> list[int]:
        """Per row the allowed token with the highest logit: ``hidden`` (K, hidden), ``options`` K tuples of ids."""
        index, table = self.head_table(llm, hidden.device)
        width = max(len(o) for o in options)
        ids = torch.tensor([list(o) + [o[0]] * (width - len(o)) for o in options])  # (K, C)
        rows = torch.tensor([[index[t] for t in row] for row in ids.tolist()], device=hidden.device)  # (K, C)
        logits = torch.einsum("kh,kch->kc", hidden.float(), table[rows])
        allowed = (
            torch.arange(width, device=hidden.device)[None]
            < torch.tensor([len(o) for o in options], device=hidden.device)[:, None]
        )
        picks = logits.masked_fill(~allowed, float("-inf")).argmax(-1).tolist()
        return [options[k][p] for k, p in enumerate(picks)]

    def _decide(
        self, llm: Any, grammar: CaptionGrammar, rows: _Rows, hidden: torch.Tensor, columns: torch.Tensor
    ) -> None:
        """After a pass: check each row's drafted decisions (all rows' in one head product), then rows that fed
        ``<|plan|>`` keep its state and the others choose at their decision."""
        start = int(columns[0])  # every row's pending began at the same column
        fed = rows.mask[:, start:].sum(-1).tolist()  # real tokens each row fed
        checks = [(b, index, state, token) for b in range(len(rows.states)) for index, state, token in rows.checks[b]]
        picks = (
            self._choose(
                llm,
                torch.stack([hidden[b, i - 1] for b, i, _, _ in checks]),
                [grammar.options(state) for _, _, state, _ in checks],
            )
            if checks
            else []
        )
        verified: dict[int, list[tuple[int, State, int, int]]] = {}
        for (b, index, state, token), pick in zip(checks, picks):
            verified.setdefault(b, []).append((index, state, token, pick))
        deciding = []
        for b in range(len(rows.states)):
            if rows.done[b] or fed[b] == 0:
                continue
            if b in verified and not self._verify(llm, grammar, rows, b, verified[b], start):
                continue  # a drafted decision was the model's choice no more: decoding goes on from there
            last = fed[b] - 1
            if rows.states[b].slot == DONE:  # that pass fed the closing tokens and <|plan|>
                rows.plan_state[b] = hidden[b, last].float()
                rows.done[b] = True
            else:
                deciding.append((b, last))
        if deciding:
            picks = self._choose(
                llm,
                torch.stack([hidden[b, last] for b, last in deciding]),
                [grammar.options(rows.states[b]) for b, _ in deciding],
            )
            for (b, _), token in zip(deciding, picks):
                self._take(llm, grammar, rows, b, token)

    def _verify(self, llm: Any, grammar: CaptionGrammar, rows: _Rows, b: int, checked: list, start: int) -> bool:
        """Walk row ``b``'s drafted decisions with the model's picks; True when all held (its state is then past the
        draft). At the first that did not, the draft from there leaves attention and decoding goes on from the
        model's pick (a new draft of the slots after it follows, :meth:`_extend_draft`); False."""
        rows.checks[b] = []
        for index, state, token, pick in checked:
            if pick != token:
                rows.mask[b, start + index :] = False
                rows.states[b] = state
                self._take(llm, grammar, rows, b, pick)
                return False
            _, rows.states[b], completed = grammar.advance(state, token)
            rows.values[b].update(completed)
            rows.accepted[b] += len(completed)
        return True

    def _take(self, llm: Any, grammar: CaptionGrammar, rows: _Rows, b: int, token: int) -> None:
        forced, rows.states[b], completed = grammar.advance(rows.states[b], token)
        rows.values[b].update(completed)
        rows.pending[b] = [token] + forced
        if rows.states[b].slot == DONE:
            rows.pending[b].append(llm.plan_token_id)
        else:
            self._extend_draft(llm, grammar, rows, b)

    def _extend_draft(self, llm: Any, grammar: CaptionGrammar, rows: _Rows, b: int) -> None:
        """A row with a draft, at the start of a slot: its pending tokens go on with the draft's values of this and
        every later slot (and ``<|plan|>``), each drafted decision to be checked after the pass."""
        state, draft = rows.states[b], rows.drafts[b]
        if draft is None or state.slot == DONE or state.prefix:
            return
        tokens, decisions = grammar.walk(draft, state)
        offset = len(rows.pending[b])
        rows.checks[b] = [(offset + i, s, tokens[i]) for i, s in decisions]
        rows.pending[b] = rows.pending[b] + tokens + [llm.plan_token_id]
