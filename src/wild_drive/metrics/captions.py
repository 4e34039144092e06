"""Caption metrics: per-slot accuracy and confusion of parsed answers, BLEU-n, and the majority-class baseline."""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable, Sequence

from wild_drive.batch import SLOTS


def _check_paired(predicted: Sequence, truth: Sequence) -> None:
    if len(predicted) != len(truth):
        raise ValueError(f"{len(predicted)} predictions for {len(truth)} references")


def slot_accuracy(predicted: Sequence[dict[str, str] | None], truth: Sequence[dict[str, str]]) -> dict[str, float]:
    """Fraction of samples whose predicted slot value equals the truth, per slot, plus ``mean``.

    A prediction that could not be parsed (``None``) or lacks a slot counts as wrong for it.
    """
    _check_paired(predicted, truth)
    if not truth:
        raise ValueError("slot_accuracy of an empty set")
    scores = {}
    for slot in SLOTS:
        hits = sum(1 for p, t in zip(predicted, truth) if p is not None and p.get(slot) == t[slot])
        scores[slot] = hits / len(truth)
    scores["mean"] = sum(scores[s] for s in SLOTS) / len(SLOTS)
    return scores


UNREAD = "<unread>"  # the confusion's predicted value where a caption gives none for the slot


def slot_confusion(predicted: Sequence[dict[str, str] | None], truth: Sequence[dict[str, str]]) -> dict[str, dict[str, dict[str, int]]]:
    """Per slot, ``{true value: {predicted value: count}}`` over the samples (counts of every cell that occurs).

    A prediction that could not be parsed (``None``) or lacks a slot is counted as :data:`UNREAD`. The diagonal
    divided by the sample count is :func:`slot_accuracy`; the rows say which values an answer falls back on."""
    _check_paired(predicted, truth)
    table: dict[str, dict[str, Counter]] = {slot: {} for slot in SLOTS}
    for p, t in zip(predicted, truth):
        for slot in SLOTS:
            answer = (p or {}).get(slot) or UNREAD
            table[slot].setdefault(t[slot], Counter())[answer] += 1
    return {slot: {value: dict(row.most_common()) for value, row in sorted(rows.items())} for slot, rows in table.items()}


def majority_labels(train_labels: Iterable[dict[str, str]]) -> dict[str, str]:
    """The most frequent value of each slot over the training labels (ties: first seen)."""
    counters = {slot: Counter() for slot in SLOTS}
    for labels in train_labels:
        for slot in SLOTS:
            counters[slot][labels[slot]] += 1
    return {slot: counter.most_common(1)[0][0] for slot, counter in counters.items()}


def bleu(hypotheses: Sequence[str], references: Sequence[str], orders: Iterable[int] = (1, 2, 4)) -> dict[str, float]:
    """Corpus BLEU-n (sacrebleu, 0-100) for each n in ``orders``: ``{"bleu1": ..., "bleu4": ...}``."""
    from sacrebleu.metrics import BLEU

    return {
        f"bleu{n}": float(BLEU(max_ngram_order=n, effective_order=True).corpus_score(list(hypotheses), [list(references)]).score)
        for n in orders
    }
