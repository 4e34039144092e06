"""Caption metrics against reference implementations: BLEU (sacrebleu), slot macro-F1 (scikit-learn), BERTScore
(greedy cosine matching of the local model's layer-6 token embeddings, written out here), and the parse rate on
hand-made captions."""

from __future__ import annotations

import pytest

from wild_drive.batch import SLOTS
from wild_drive.metrics.captions import bleu, parse_rate, slot_macro_f1

HYPOTHESES = [
    "Weather: sunny, illumination: daylight. Terrain: dirt, difficulty: easy.",
    "Obstacle: rock, direction: front, distance: mid. Suggestion: go straight.",
    "the track ahead is clear",
]
REFERENCES = [
    "Weather: rainy, illumination: daylight. Terrain: mud, difficulty: easy.",
    "Obstacle: rock, direction: front left, distance: mid. Suggestion: turn left.",
    "the track is clear ahead of the vehicle",
]


def test_corpus_bleu_is_sacrebleus_without_smoothing():
    from sacrebleu.metrics import BLEU

    ours = bleu(HYPOTHESES, REFERENCES, orders=(1, 2, 4))
    for n in (1, 2, 4):
        theirs = (
            BLEU(max_ngram_order=n, smooth_method="none", tokenize="13a").corpus_score(HYPOTHESES, [REFERENCES]).score
        )
        assert ours[f"bleu{n}"] == pytest.approx(theirs, abs=1e-3)
    assert ours["bleu1"] > ours["bleu2"] > ours["bleu4"] > 0.0
    # corpus-level: the n-gram counts are pooled, not the sentences' scores averaged
    singles = [bleu([h], [r], orders=(4,))["bleu4"] for h, r in zip(HYPOTHESES, REFERENCES)]
    assert ours["bleu4"] != pytest.approx(sum(singles) / len(singles), abs=1e-2)


def _labels(**changes: str) -> dict[str, str]:
    base = {slot: "none" for slot in SLOTS}
    return {**base, **changes}


def test_slot_macro_f1_is_sklearns_over_the_true_values():
    from sklearn.metrics import f1_score

    truth = [
        _labels(weather=w, terrain=t)
        for w, t in [
            ("sunny", "dirt"),
            ("sunny", "mud"),
            ("rainy", "mud"),
            ("foggy", "sand"),
            ("rainy", "dirt"),
            ("sunny", "rock"),
        ]
    ]
    predicted = [
        _labels(weather="sunny", terrain="dirt"),
        _labels(weather="rainy", terrain="dirt"),
        None,
        _labels(weather="snowy", terrain="sand"),
        {**_labels(weather="rainy"), "terrain": None},
        _labels(weather="sunny", terrain="rock"),
    ]
    ours = slot_macro_f1(predicted, truth)
    for slot in ("weather", "terrain"):
        true = [t[slot] for t in truth]
        said = [(p or {}).get(slot) or "<unread>" for p in predicted]
        theirs = f1_score(true, said, labels=sorted(set(true)), average="macro", zero_division=0)
        assert ours[slot] == pytest.approx(theirs)
    assert 0.0 < ours["weather"] < 1.0
    assert ours["mean"] == pytest.approx(sum(ours[s] for s in SLOTS) / len(SLOTS))


def test_parse_rate_counts_captions_that_fit_the_templates():
    from wild_drive.build.qa import render_caption

    labels = {
        "weather": "sunny",
        "illumination": "daylight",
        "availability": "clear",
        "free_space": "front",
        "terrain": "dirt",
        "difficulty": "easy",
        "obstacle": "rock",
        "obstacle_direction": "front",
        "obstacle_distance": "mid",
        "action": "go_straight",
    }
    whole = render_caption(labels)
    chatty = "Here is the scene. " + whole  # every answer there, but not the caption alone
    rates = parse_rate([whole, whole[: len(whole) // 2], "no caption at all", whole])
    assert rates == {"parsed": 0.5, "every_slot": 0.5}
    assert parse_rate([chatty]) == {"parsed": 0.0, "every_slot": 1.0}
    assert parse_rate([whole])["every_slot"] == 1.0


def _greedy_match_scores(hypothesis: str, reference: str, path: str, layer: int) -> tuple[float, float, float]:
    """BERTScore as its paper defines it: each token's best cosine match on the other side, averaged ([CLS] and [SEP]
    left out), precision over the hypothesis' tokens, recall over the reference's."""
    import torch
    from transformers import AutoModel, AutoTokenizer

    tokenizer, model = AutoTokenizer.from_pretrained(path), AutoModel.from_pretrained(path).eval()

    def embed(text: str) -> torch.Tensor:
        ids = tokenizer(text, return_tensors="pt")
        with torch.no_grad():
            states = model(**ids, output_hidden_states=True).hidden_states[layer][0, 1:-1]  # (tokens, D)
        return torch.nn.functional.normalize(states, dim=-1)

    similarity = embed(hypothesis) @ embed(reference).T  # (hypothesis tokens, reference tokens)
    precision, recall = similarity.amax(dim=1).mean().item(), similarity.amax(dim=0).mean().item()
    return precision, recall, 2 * precision * recall / (precision + recall)


@pytest.mark.slow
def test_bertscore_is_greedy_cosine_matching_of_the_local_models_embeddings():
    from wild_drive.metrics.bertscore import bert_scores, mean_scores, model_path

    ours = bert_scores(HYPOTHESES, REFERENCES)  # the installed MiniLM, layer 6; pairs of unequal lengths
    for i, (h, r) in enumerate(zip(HYPOTHESES, REFERENCES)):
        precision, recall, f1 = _greedy_match_scores(h, r, model_path(None), 6)
        assert ours["precision"][i] == pytest.approx(precision, abs=1e-4)
        assert ours["recall"][i] == pytest.approx(recall, abs=1e-4)
        assert ours["f1"][i] == pytest.approx(f1, abs=1e-4)
    assert mean_scores(ours, [0, 2])["precision"] == pytest.approx((ours["precision"][0] + ours["precision"][2]) / 2)
    assert bert_scores(REFERENCES[:1], REFERENCES[:1])["precision"][0] == pytest.approx(1.0, abs=1e-4)
