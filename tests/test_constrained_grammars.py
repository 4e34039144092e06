"""The caption grammar written for xgrammar and llguidance, and the claim that llguidance's token-level grammar
decodes the trie's answers (``benchmarks/bench_constrained_decoding.py``).
The libraries are an optional extra (``pip install -e .[grammars]``): without them these tests skip."""

from __future__ import annotations

import json
import random
import sys
from pathlib import Path

import pytest
import torch

from wild_drive.build.qa import parse_caption, render_caption
from wild_drive.models.llm.caption_grammar import CaptionGrammar
from wild_drive.vocab import vocabularies

pytest.importorskip("llguidance")
pytest.importorskip("xgrammar")

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"


@pytest.fixture(scope="module")
def libraries(pytestconfig):
    """``(tokenizer, end id, CaptionGrammar, {name: LibraryMask})`` over Qwen2.5's tokenizer."""
    from wild_drive.models.llm.qwen_tokenizer import build_qwen2_5_tokenizer

    sys.path.insert(0, str(BENCHMARKS))
    try:
        from bench_constrained_decoding import library_masks
    finally:
        sys.path.remove(str(BENCHMARKS))
    tokenizer = build_qwen2_5_tokenizer(pytestconfig.cache.mkdir("wild_drive_qwen_tokenizer"))
    end = int(tokenizer.convert_tokens_to_ids("<|im_end|>"))
    grammar = CaptionGrammar(tokenizer, end)
    masks = library_masks(grammar, tokenizer, end, vocab_size=151936)
    return tokenizer, end, grammar, {mask.name: mask for mask in masks}


def accepts(mask, tokens: list[int]) -> bool:
    """Whether a fresh matcher takes every token, is finished after the last and not before (a decoder stops there)."""
    matcher = mask.matcher()
    return all(not matcher.finished() and matcher.consume(t) for t in tokens) and matcher.finished()


def rendered_captions(tiny_orc2p: Path) -> list[str]:
    """The captions of a few real synthetic records, and one caption per slot value (the others at a record's)."""
    records = [json.loads(line) for line in (tiny_orc2p / "orc2p" / "training.jsonl").read_text().splitlines()[:6]]
    captions = [record["caption"] for record in records]
    assert captions == [render_caption(record["labels"]) for record in records]  # the renderer wrote them
    base = records[0]["labels"]
    captions += [render_caption({**base, slot: v}) for slot, values in vocabularies().items() for v in values]
    return captions


def test_every_library_grammar_accepts_the_renderers_captions(libraries, tiny_orc2p):
    tokenizer, end, grammar, masks = libraries
    for caption in rendered_captions(tiny_orc2p):
        tokens = tokenizer.encode(caption, add_special_tokens=False) + [end]
        for name, mask in masks.items():
            assert accepts(mask, tokens), (name, caption)


GOOD = render_caption({slot: values[0] for slot, values in vocabularies().items()})  # "Weather: sunny, ..."


@pytest.mark.parametrize(
    "old, new",
    [
        ("sunny", "windy"),  # a value outside the vocabulary
        (": sunny", ":  sunny"),  # a doubled space
        ("bright light", "bright_light"),  # an underscore the renderer writes as a space
        ("Weather:", "weather:"),  # a literal's case
        (", illumination: bright light", ""),  # a slot left out
        ("Suggestion: go straight.", "Suggestion: go straight"),  # the closing full stop
    ],
)
def test_every_library_grammar_rejects_malformed_captions(libraries, old, new):
    tokenizer, end, _, masks = libraries
    broken = GOOD.replace(old, new, 1)
    assert broken != GOOD
    tokens = tokenizer.encode(broken, add_special_tokens=False) + [end]
    for name, mask in masks.items():
        assert not accepts(mask, tokens), (name, broken)


def test_every_library_grammar_wants_the_end_of_turn_token_once(libraries):
    tokenizer, end, _, masks = libraries
    tokens = tokenizer.encode(GOOD, add_special_tokens=False)
    for name, mask in masks.items():
        assert accepts(mask, tokens + [end]), name
        assert not accepts(mask, tokens), name  # not finished without it
        assert not accepts(mask, tokens + [end, end]), name  # nothing after it


def test_only_the_token_level_grammar_holds_the_training_tokenisation(libraries):
    """A caption's text split into other tokens: the text grammars accept it, the token-level one (the trie's
    language) does not, which is why only it decodes the trie's answers token for token."""
    tokenizer, end, grammar, masks = libraries
    caption = render_caption({slot: random.Random(0).choice(values) for slot, values in vocabularies().items()})
    cut = len("Weather: ") + 1  # inside the first value
    pieces = tokenizer.encode(caption[:cut], add_special_tokens=False)
    pieces += tokenizer.encode(caption[cut:], add_special_tokens=False) + [end]
    canonical = tokenizer.encode(caption, add_special_tokens=False) + [end]
    assert pieces != canonical and tokenizer.decode(pieces) == tokenizer.decode(canonical)
    assert grammar.tokens(parse_caption(caption)) == canonical  # the trie's sequence is the tokenised caption
    assert accepts(masks["xgrammar-text"], pieces) and accepts(masks["llguidance-text"], pieces)
    assert not accepts(masks["llguidance-tokens"], pieces) and accepts(masks["llguidance-tokens"], canonical)


def test_token_level_library_mask_decodes_the_tries_answers(libraries, tiny_qwen, one_thread, monkeypatch):
    """The benchmark's two decoders on a random tiny LLM whose answers depend on the prefix: the same tokens."""

    monkeypatch.syspath_prepend(str(BENCHMARKS))
    from bench_constrained_decoding import TimedTrieDecoder, masked_decode, trie_decode

    torch.manual_seed(0)
    llm = tiny_qwen(sharp=True).eval()
    _, _, _, masks = libraries
    trie, answers = TimedTrieDecoder(), set()
    with torch.no_grad():
        for seed in range(3):
            prefix = torch.randn(1, 5, llm.hidden_size, generator=torch.Generator().manual_seed(seed))
            mask = torch.ones(1, 5, dtype=torch.bool)
            expected = trie_decode(trie, llm, prefix, mask).tokens
            for jump_forward, rows_only in ((False, False), (True, True)):
                got = masked_decode(
                    trie, masks["llguidance-tokens"], llm, prefix, mask, jump_forward=jump_forward, rows_only=rows_only
                )
                assert got.tokens == expected
            answers.add(tuple(expected))
    assert len(answers) > 1  # the prefixes give different answers: the equality is not one answer thrice
