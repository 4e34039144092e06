"""Structured and speculative decoding of the caption (``models/llm/structured.py``, ``caption_grammar.py``)."""

from __future__ import annotations

import random

import pytest
import torch

from wild_drive.batch import SLOTS
from wild_drive.build.qa import QAError, parse_caption, render_caption
from wild_drive.models.llm.caption_grammar import DONE, CaptionGrammar
from wild_drive.models.llm.structured import StructuredDecoder
from wild_drive.vocab import vocabularies


def random_labels(rng: random.Random) -> dict[str, str]:
    return {slot: rng.choice(values) for slot, values in vocabularies().items()}


@pytest.fixture(scope="module")
def tiny_llm(tiny_qwen):
    """A random tiny LLM whose layers have large weights, so its answers depend on the bridge tokens (at the
    default initialisation every prefix gives the same answer)."""
    torch.manual_seed(0)
    return tiny_qwen(sharp=True).eval()


def test_grammar_tokens_are_the_tokenised_caption_and_every_path_parses(tiny_llm):
    grammar = CaptionGrammar(tiny_llm.tokenizer, tiny_llm.end_token_id)
    rng = random.Random(0)
    for _ in range(20):
        labels = random_labels(rng)
        expected = tiny_llm.tokenizer.encode(render_caption(labels), add_special_tokens=False) + [tiny_llm.end_token_id]
        assert grammar.tokens(labels) == expected
    for _ in range(20):  # any choice at every decision ends in a caption that parses to the values chosen
        tokens, state = grammar.start()
        values: dict[str, str] = {}
        while state.slot != DONE:
            token = rng.choice(grammar.options(state))
            more, state, completed = grammar.advance(state, token)
            values.update(completed)
            tokens += [token] + more
        text = tiny_llm.tokenizer.decode(tokens, skip_special_tokens=True)
        assert parse_caption(text) == values and sorted(values) == sorted(SLOTS)


def reference_decode(llm, prefix, mask):
    """One sample at a time, no cache: the whole sequence through the decoder at every step, the full-vocabulary
    logits masked to the grammar's options."""
    grammar = CaptionGrammar(llm.tokenizer, llm.end_token_id)
    texts, states = [], []
    for b in range(prefix.shape[0]):
        answer, state = grammar.start()
        while state.slot != DONE:
            hidden, layout, _ = llm._teacher_forced(prefix[b : b + 1], mask[b : b + 1], [answer], plan=False)
            logits = llm.causal_lm.lm_head(hidden[0, layout.last_index[0]])  # (V,)
            options = torch.tensor(grammar.options(state))
            token = int(options[logits[options].argmax()])
            more, state, _ = grammar.advance(state, token)
            answer = answer + [token] + more
        texts.append(llm.tokenizer.decode(answer, skip_special_tokens=True))
        hidden, layout, _ = llm._teacher_forced(prefix[b : b + 1], mask[b : b + 1], [answer], plan=True)
        states.append(hidden[0, layout.plan_index[0]])
    return texts, torch.stack(states)


@pytest.mark.parametrize("positions", ["attended", "slots"])
def test_structured_decoding_matches_an_uncached_constrained_reference(tiny_llm, one_thread, positions, monkeypatch):
    monkeypatch.setattr(tiny_llm, "bridge_positions", positions)  # masked bridge tokens: no position, or their slot's
    torch.manual_seed(1)
    prefix = torch.randn(4, 5, tiny_llm.hidden_size)
    mask = torch.tensor([[1, 1, 1, 1, 1], [1, 0, 1, 1, 0], [0, 0, 1, 1, 1], [1, 1, 1, 1, 1]], dtype=torch.bool)
    expected_texts, expected_states = reference_decode(tiny_llm, prefix, mask)
    decoder = StructuredDecoder()
    texts, plan_state = decoder(tiny_llm, prefix, mask)
    assert texts == expected_texts
    assert len(set(texts)) > 1  # the rows' answers differ: the batch's rows advance on their own
    torch.testing.assert_close(plan_state, expected_states, atol=1e-4, rtol=1e-4)
    assert [parse_caption(t) for t in texts] == decoder.last.labels
    again, _ = decoder(tiny_llm, prefix, mask)  # the reused prefix cache gives the same answers
    assert again == texts


def test_speculative_drafts_change_nothing_but_the_passes(tiny_llm, one_thread):
    torch.manual_seed(2)
    prefix = torch.randn(3, 4, tiny_llm.hidden_size)
    mask = torch.ones(3, 4, dtype=torch.bool)
    decoder = StructuredDecoder()
    plain = decoder.decode(tiny_llm, prefix, mask)
    rng = random.Random(3)
    own = plain.labels[0]
    near = {**plain.labels[1], SLOTS[4]: next(v for v in vocabularies()[SLOTS[4]] if v != plain.labels[1][SLOTS[4]])}
    drafted = decoder.decode(tiny_llm, prefix, mask, drafts=[own, near, random_labels(rng)])
    assert drafted.texts == plain.texts
    torch.testing.assert_close(drafted.plan_state, plain.plan_state, atol=1e-4, rtol=1e-4)
    assert drafted.accepted_slots[:2] == [len(SLOTS), len(SLOTS) - 1]  # the own answer whole; the near one but a slot
    whole = decoder.decode(tiny_llm, prefix[:1], mask[:1], drafts=[own])
    assert whole.forward_passes == 1 and whole.texts == plain.texts[:1]
    # one wrong slot: the draft's pass, then the model's value with a new draft of the slots after it (and at most
    # one more pass where that value has a second decision of its own)
    redrafted = decoder.decode(tiny_llm, prefix[1:2], mask[1:2], drafts=[near])
    alone = decoder.decode(tiny_llm, prefix[1:2], mask[1:2])
    assert redrafted.texts == plain.texts[1:2] and redrafted.forward_passes <= 3 < alone.forward_passes


def is_caption(text: str) -> bool:
    """Whether ``text`` is a caption of the template exactly as rendered (what the LLM was trained to write)."""
    try:
        return render_caption(parse_caption(text)) == text
    except QAError:
        return False


STEPS = 110
ANSWERS = [
    render_caption(labels)
    for labels in (
        {
            "weather": "foggy",
            "illumination": "darkness",
            "availability": "partially_blocked",
            "free_space": "front_left",
            "terrain": "gravel",
            "difficulty": "hard",
            "obstacle": "tree",
            "obstacle_direction": "front_right",
            "obstacle_distance": "near",
            "action": "stop",
        },
        {
            "weather": "sunny",
            "illumination": "daylight",
            "availability": "clear",
            "free_space": "front",
            "terrain": "dirt",
            "difficulty": "easy",
            "obstacle": "none",
            "obstacle_direction": "none",
            "obstacle_distance": "none",
            "action": "go_straight",
        },
        {
            "weather": "rainy",
            "illumination": "twilight",
            "availability": "blocked",
            "free_space": "left",
            "terrain": "mud",
            "difficulty": "moderate",
            "obstacle": "rock",
            "obstacle_direction": "front",
            "obstacle_distance": "mid",
            "action": "turn_left",
        },
    )
]


@pytest.mark.slow  # ~30 s: the tiny LLM's layers learn three answers, one per bridge prefix
def test_structured_decoding_equals_greedy_generate_where_greedy_is_valid(tiny_qwen, one_thread):
    torch.manual_seed(0)
    llm = tiny_qwen()
    prefix = torch.randn(3, 3, llm.hidden_size)
    mask = torch.ones(3, 3, dtype=torch.bool)
    llm.causal_lm.get_input_embeddings().weight.requires_grad_(False)  # the 151,936-row table: most of a step's cost
    optimiser = torch.optim.AdamW([p for p in llm.parameters() if p.requires_grad], lr=1e-2)
    for _ in range(STEPS):
        loss = llm(prefix, mask, ANSWERS).loss
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
    llm.eval()
    # the trained prefixes, mixtures of them and fresh ones
    mixed = torch.cat((prefix, 0.5 * (prefix + prefix.roll(1, 0)), torch.randn(3, 3, llm.hidden_size)))
    mixed_mask = torch.ones(9, 3, dtype=torch.bool)
    greedy, greedy_state = llm.generate(mixed, mixed_mask, max_new_tokens=64)
    structured, structured_state = StructuredDecoder()(llm, mixed, mixed_mask)
    valid = [i for i, text in enumerate(greedy) if is_caption(text)]
    assert len(valid) >= 3 and len({greedy[i] for i in valid}) >= 2  # trained enough to write captions, and not one
    for i in valid:
        assert structured[i] == greedy[i]
        torch.testing.assert_close(structured_state[i], greedy_state[i], atol=1e-4, rtol=1e-4)
    assert all(is_caption(text) for text in structured)  # every structured answer is a caption, valid greedy or not
