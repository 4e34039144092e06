"""A trimmed vocabulary for a from-scratch LLM (``llm.vocab: trimmed``): embedding and LM head rows only for the ids
that the OR-C2P prompt, answers and special tokens can produce.

The tokenizer stays Qwen2.5's and every id outside the model is Qwen2.5's: the backbone maps ids to rows on the way in
(:meth:`TokenRows.rows`) and rows to ids on the way out (:meth:`TokenRows.ids`), so text in and out is unchanged. The
kept ids come from the spec and the caption grammar (every caption, and every task's answer alone, that the spec's
templates and vocabularies allow), not from a dataset's text; an id outside them is refused with the text it came
from. The rows are kept in Qwen2.5's id order, so the trimmed model's logits at row ``r`` are the full model's at
``ids[r]`` for the same weights (tested).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import torch
from torch import nn

from wild_drive.batch import TASKS

VOCABS = ("full", "trimmed")


class OutsideVocabularyError(ValueError):
    """Text whose tokens a trimmed-vocabulary model has no rows for; the message names the text and the tokens."""


def answer_token_ids(tokenizer: Any, end_token_id: int, spec: Any = None) -> set[int]:
    """Every id of a caption the Q&A ``spec`` allows (the caption grammar's literals and slot values, end-of-turn
    included), and of each task's answer encoded alone, with and without the separator before it (the per-task
    scores of ``text_log_likelihood``): each value at a time, the other slots at their first value."""
    from wild_drive.build.qa import default_spec, render_answer
    from wild_drive.models.llm.caption_grammar import CaptionGrammar

    spec = spec or default_spec()
    grammar = CaptionGrammar(tokenizer, end_token_id, spec)  # checks each value tokenises apart from its template
    ids = {t for literal in grammar.literals for t in literal}
    ids |= {t for trie in grammar.tries for path in trie.ends for t in path}
    base = {slot: values[0] for slot, values in spec.vocab.items()}
    for task in TASKS:
        for slot in spec.task_slots(task):
            for value in spec.vocab[slot]:
                answer = render_answer(task, {**base, slot: value}, spec)
                for text in (answer, spec.separator + answer):
                    ids.update(tokenizer.encode(text, add_special_tokens=False))
    return ids


def trimmed_token_ids(tokenizer: Any, *, end_token_id: int, prompt_ids: Sequence[int], spec: Any = None) -> list[int]:
    """The sorted Qwen2.5 ids a trimmed model keeps: the answers' (:func:`answer_token_ids`), the prompt's
    (``prompt_ids``: the chat prompt around the bridge tokens) and every added special token (``<|plan|>``, the
    chat and vision markers, the pad token)."""
    special = set(tokenizer.added_tokens_decoder) | set(tokenizer.all_special_ids)
    return sorted(answer_token_ids(tokenizer, end_token_id, spec) | set(prompt_ids) | special)


class TokenRows(nn.Module):
    """Qwen2.5 ids <-> rows of a trimmed embedding / LM head. ``ids`` (K,) are stored in the state dict, so a
    checkpoint records which id each row is; loading rows of another id set is refused by name."""

    def __init__(self, ids: Sequence[int], tokenizer: Any) -> None:
        super().__init__()
        self.tokenizer = tokenizer
        kept = torch.tensor(sorted(set(int(i) for i in ids)), dtype=torch.long)  # (K,)
        if kept.numel() == 0 or int(kept[0]) < 0:
            raise ValueError("a trimmed vocabulary needs at least one non-negative id")
        self.register_buffer("ids_kept", kept)
        row_of = torch.full((int(kept[-1]) + 1,), -1, dtype=torch.long)  # (max id + 1,) -1: no row
        row_of[kept] = torch.arange(kept.numel())
        self.register_buffer("row_of", row_of, persistent=False)
        self._register_load_state_dict_pre_hook(self._check_ids)

    def __len__(self) -> int:
        return int(self.ids_kept.numel())

    def missing(self, ids: Sequence[int]) -> list[int]:
        """The ids among ``ids`` that have no row."""
        size = self.row_of.numel()
        return sorted({int(i) for i in ids if not 0 <= int(i) < size or int(self.row_of[int(i)]) < 0})

    def check_text(self, text: str, ids: Sequence[int]) -> None:
        """Refuse ``text`` (encoded as ``ids``) if any of its tokens has no row."""
        missing = self.missing(ids)
        if missing:
            tokens = ", ".join(repr(self.tokenizer.decode([i])) for i in missing[:8])
            raise OutsideVocabularyError(
                f"llm.vocab=trimmed: the text {text!r} has tokens outside the trimmed vocabulary ({tokens}; ids "
                f"{missing[:8]}); it keeps only what the OR-C2P prompt and answers can produce (llm.vocab=full keeps "
                "every id)"
            )

    def rows(self, ids: torch.Tensor) -> torch.Tensor:
        """Qwen2.5 ids (any shape) -> rows (same shape); an id without a row is an :class:`OutsideVocabularyError`."""
        inside = (ids >= 0) & (ids < self.row_of.numel())
        rows = self.row_of[ids.clamp(0, self.row_of.numel() - 1)]
        if not bool((inside & (rows >= 0)).all()):
            outside = ids[~(inside & (rows >= 0))].tolist()
            self.check_text(self.tokenizer.decode([i for i in outside if i >= 0]), outside)
        return rows

    def ids(self, rows: torch.Tensor) -> torch.Tensor:
        """Rows (any shape) -> Qwen2.5 ids."""
        return self.ids_kept[rows]

    def _check_ids(self, state_dict, prefix, *_args) -> None:
        stored = state_dict.get(prefix + "ids_kept")
        if stored is not None and not torch.equal(stored.cpu(), self.ids_kept.cpu()):
            raise ValueError(
                f"llm.vocab=trimmed: the weights' trimmed vocabulary ({stored.numel()} ids) is not the one this "
                f"code derives from the OR-C2P spec and the prompt ({len(self)} ids): the spec, the prompt or the "
                "tokenizer changed since they were trained, so their rows would stand for other tokens"
            )


def trim_embeddings(model: Any, rows: TokenRows) -> None:
    """Keep only ``rows``' ids of ``model``'s tied input embedding / LM head (a ``Qwen2ForCausalLM``), in id order;
    its config's vocabulary size and special ids become rows, so its own ``generate`` works in rows."""
    old = model.get_input_embeddings()
    kept = rows.ids_kept.to(old.weight.device)
    embedding = nn.Embedding(len(rows), old.embedding_dim, dtype=old.weight.dtype, device=old.weight.device)
    with torch.no_grad():
        embedding.weight.copy_(old.weight[kept])  # (K, hidden)
    model.set_input_embeddings(embedding)
    head = nn.Linear(old.embedding_dim, len(rows), bias=False, dtype=old.weight.dtype, device=old.weight.device)
    head.weight = embedding.weight  # tied, as Qwen2.5's small models are
    model.set_output_embeddings(head)
    model.config.vocab_size = len(rows)
    for holder in (model.config, getattr(model, "generation_config", None)):
        for key in ("bos_token_id", "eos_token_id", "pad_token_id"):
            value = getattr(holder, key, None) if holder is not None else None
            if isinstance(value, int):
                setattr(holder, key, int(rows.rows(torch.tensor(value))))
            elif isinstance(value, list):
                setattr(holder, key, rows.rows(torch.tensor(value)).tolist())
