"""Caption metrics: per-slot accuracy, macro-F1 and confusion of parsed answers, BLEU-n, BERTScore, parse rate, and the
majority-class baseline."""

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


def slot_confusion(
    predicted: Sequence[dict[str, str] | None], truth: Sequence[dict[str, str]]
) -> dict[str, dict[str, dict[str, int]]]:
    """Per slot, ``{true value: {predicted value: count}}`` over the samples (counts of every cell that occurs).

    A prediction that could not be parsed (``None``) or lacks a slot is counted as :data:`UNREAD`. The diagonal
    divided by the sample count is :func:`slot_accuracy`; the rows say which values an answer falls back on."""
    _check_paired(predicted, truth)
    table: dict[str, dict[str, Counter]] = {slot: {} for slot in SLOTS}
    for p, t in zip(predicted, truth):
        for slot in SLOTS:
            answer = (p or {}).get(slot) or UNREAD
            table[slot].setdefault(t[slot], Counter())[answer] += 1
    return {
        slot: {value: dict(row.most_common()) for value, row in sorted(rows.items())} for slot, rows in table.items()
    }


def majority_labels(train_labels: Iterable[dict[str, str]]) -> dict[str, str]:
    """The most frequent value of each slot over the training labels (ties: first seen)."""
    counters = {slot: Counter() for slot in SLOTS}
    for labels in train_labels:
        for slot in SLOTS:
            counters[slot][labels[slot]] += 1
    return {slot: counter.most_common(1)[0][0] for slot, counter in counters.items()}


def bleu(hypotheses: Sequence[str], references: Sequence[str], orders: Iterable[int] = (1, 2, 4)) -> dict[str, float]:
    """Corpus BLEU-n (0-100) for each n in ``orders``: ``{"bleu1": ..., "bleu4": ...}``.

    torchmetrics' SacreBLEU: ``13a`` tokenisation, case kept, one reference per hypothesis, no smoothing (corpus
    n-gram counts, as sacrebleu's ``smooth_method="none"``; a corpus without a single n-gram match scores 0)."""
    from torchmetrics.functional.text import sacre_bleu_score

    _check_paired(hypotheses, references)
    refs = [[r] for r in references]
    return {
        f"bleu{n}": 100.0 * float(sacre_bleu_score(list(hypotheses), refs, n_gram=n, smooth=False, tokenize="13a"))
        for n in orders
    }


def slot_macro_f1(predicted: Sequence[dict[str, str] | None], truth: Sequence[dict[str, str]]) -> dict[str, float]:
    """Per slot the F1 of each value that occurs in the truth, averaged over those values (macro), plus ``mean``.

    A missing or unparsed answer is a miss of the true value (it lowers recall, adds no class of its own); an answer
    with a value the truth never has lowers precision only. F1 of a value without hits is 0."""
    _check_paired(predicted, truth)
    if not truth:
        raise ValueError("slot_macro_f1 of an empty set")
    scores = {}
    for slot in SLOTS:
        answers = [(p or {}).get(slot) for p in predicted]
        true = [t[slot] for t in truth]
        f1s = []
        for value in sorted(set(true)):
            hits = sum(1 for a, t in zip(answers, true) if a == t == value)
            said = sum(1 for a in answers if a == value)
            real = sum(1 for t in true if t == value)
            f1s.append(2 * hits / (said + real))  # 2PR / (P + R) with P = hits / said, R = hits / real
        scores[slot] = sum(f1s) / len(f1s)
    scores["mean"] = sum(scores[s] for s in SLOTS) / len(SLOTS)
    return scores


def parse_rate(captions: Sequence[str]) -> dict[str, float]:
    """``parsed``: the fraction of captions that fit the five answer templates in order (``parse_caption`` strict);
    ``every_slot``: of those from which every slot can be read, in whatever order or company."""
    from wild_drive.build.qa import QAError, parse_caption

    if not captions:
        raise ValueError("parse_rate of an empty set")

    def strict(text: str) -> bool:
        try:
            parse_caption(text, strict=True)
        except QAError:
            return False
        return True

    loose = [parse_caption(text, strict=False) for text in captions]
    return {
        "parsed": sum(map(strict, captions)) / len(captions),
        "every_slot": sum(all(v is not None for v in labels.values()) for labels in loose) / len(captions),
    }
