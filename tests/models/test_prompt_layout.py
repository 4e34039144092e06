"""``llm.prompt_layout``: ``paper`` keeps the bridge tokens between the instruction and the questions; ``text_first``
puts every text token before them, so the text prompt's KV cache is computed once and a frame's first pass feeds only
its bridge tokens and the assistant turn's header (``models/llm/prompt.py``, ``QwenBackbone.text_prefix_cache``)."""

from __future__ import annotations

import random
from types import SimpleNamespace

import pytest
import torch

from wild_drive.models.llm.caption_grammar import DONE, CaptionGrammar
from wild_drive.models.llm.qwen_models import Qwen2Tiny
from wild_drive.models.llm.speculative import TemporalSpeculativeDecoder
from wild_drive.models.llm.splice import build_layout
from wild_drive.models.llm.structured import StructuredDecoder
from wild_drive.models.retired import without_retired
from wild_drive.vocab import vocabularies

pytestmark = pytest.mark.usefixtures("one_thread")  # tests/conftest.py

SYSTEM, INSTRUCTION = "Answer.", "Scene:"
QUESTIONS = ("Which weather?", "Where to drive?")
NUMBERED = "1. Which weather?\n2. Where to drive?"
HEAD = f"<|im_start|>system\n{SYSTEM}<|im_end|>\n<|im_start|>user\n"
SCENE = "<|vision_start|><|image_pad|><|vision_end|>"
TAIL = "<|im_end|>\n<|im_start|>assistant\n"
# the chat prompt as Qwen2.5's template writes it, by hand: the bridge tokens replace <|image_pad|>
FULL_PROMPT = {
    "paper": f"{HEAD}{INSTRUCTION}\n{SCENE}\n{NUMBERED}{TAIL}",
    "text_first": f"{HEAD}{NUMBERED}\n{INSTRUCTION}\n{SCENE}{TAIL}",
}


@pytest.fixture(scope="module")
def tiny(tiny_qwen):
    """``tiny(layout)``: a random two-layer LLM with large weights (its answers depend on the bridge tokens), the
    same weights for every layout."""
    built: dict[tuple, Qwen2Tiny] = {}

    def build(layout: str | None, bridge_positions: str = "attended") -> Qwen2Tiny:
        key = (layout, bridge_positions)
        if key not in built:
            torch.manual_seed(0)
            options = {} if layout is None else {"prompt_layout": layout}
            built[key] = tiny_qwen(
                sharp=True,
                system_prompt=SYSTEM,
                instruction=INSTRUCTION,
                questions=QUESTIONS,
                bridge_positions=bridge_positions,
                **options,
            ).eval()
        return built[key]

    return build


@pytest.mark.parametrize("layout", ["paper", "text_first"])
def test_the_prompt_is_the_chat_template_of_its_layout(tiny, layout):
    llm = tiny(layout)
    before, _, after = FULL_PROMPT[layout].partition("<|image_pad|>")
    assert llm.tokenizer.decode(llm.prompt_before) == before
    assert llm.tokenizer.decode(llm.prompt_after) == after


def test_paper_is_the_default_layout(tiny):
    default, paper = tiny(None), tiny("paper")
    assert default.prompt_layout == "paper"
    assert (default.prompt_before, default.prompt_after) == (paper.prompt_before, paper.prompt_after)


def test_text_first_puts_every_text_token_before_the_bridge_tokens(tiny):
    llm = tiny("text_first")
    answer = llm.tokenizer.encode("weather: sunny", add_special_tokens=False)
    layout = build_layout(
        before=[llm.prompt_before],
        after=[llm.prompt_after],
        prefix_mask=torch.ones(1, 7, dtype=torch.bool),
        answers=[answer],
        plan_id=llm.plan_token_id,
        pad_id=llm.pad_token_id,
    )
    first, last = int(layout.prefix_positions[0, 0]), int(layout.prefix_positions[0, -1])
    ids = layout.input_ids[0].tolist()
    head = llm.tokenizer.decode(ids[:first])
    assert all(question in head for question in QUESTIONS) and INSTRUCTION in head and SYSTEM in head
    # after the bridge tokens: only the span's close, the assistant header, the answer and <|plan|>
    assert ids[last + 1 :] == llm.tokenizer.encode("<|vision_end|>" + TAIL, add_special_tokens=False) + answer + [
        llm.plan_token_id
    ]
    assert len(llm.prompt_after) == 6 < len(tiny("paper").prompt_after)


def test_an_unknown_layout_is_refused_naming_the_option(tiny, pytestconfig):
    with pytest.raises(ValueError, match=r"llm.prompt_layout must be one of \('paper', 'text_first'\)"):
        Qwen2Tiny(
            cache_dir=str(pytestconfig.cache.mkdir("wild_drive_qwen_tokenizer")),
            hidden_size=64,
            num_layers=1,
            num_heads=4,
            num_kv_heads=2,
            intermediate_size=64,
            prompt_layout="questions_last",
        )


def full_sequence(llm, layout: str, prefix: torch.Tensor, mask: torch.Tensor, answer: list[int], positions: str):
    """One sample's embeddings, attention mask and positions from the hand-written prompt text, without the model's
    layout code: (1, L, hidden), (1, L) bool, (1, L) long."""
    ids = llm.tokenizer.encode(FULL_PROMPT[layout], add_special_tokens=False)
    slot = ids.index(llm.tokenizer.convert_tokens_to_ids("<|image_pad|>"))
    table = llm.causal_lm.get_input_embeddings()
    text = lambda tokens: table(torch.tensor(tokens, dtype=torch.long))  # noqa: E731
    embeds = torch.cat((text(ids[:slot]), prefix, text(ids[slot + 1 :] + answer)))
    attended = torch.cat(
        (torch.ones(slot, dtype=torch.bool), mask, torch.ones(len(ids) - slot - 1 + len(answer)).bool())
    )
    counted = torch.ones_like(attended) if positions == "slots" else attended
    return embeds[None], attended[None], (counted.long().cumsum(0) - 1).clamp(min=0)[None]


def reference_decode(llm, layout, prefix, mask, positions):
    """Per sample, no cache: the whole sequence through the decoder at every decision, the full-vocabulary logits
    masked to the grammar's options; the planning state from the whole sequence with ``plan_embedding`` at its end."""
    grammar = CaptionGrammar(llm.tokenizer, llm.end_token_id)
    decoder = llm.causal_lm.model
    texts, states = [], []
    for b in range(prefix.shape[0]):
        answer, state = grammar.start()
        while state.slot != DONE:
            embeds, attended, position_ids = full_sequence(llm, layout, prefix[b], mask[b], answer, positions)
            hidden = decoder(inputs_embeds=embeds, attention_mask=attended, position_ids=position_ids)
            options = torch.tensor(grammar.options(state))
            logits = llm.causal_lm.lm_head(hidden.last_hidden_state[0, -1])  # (V,)
            token = int(options[logits[options].argmax()])
            more, state, _ = grammar.advance(state, token)
            answer = answer + [token] + more
        texts.append(llm.tokenizer.decode(answer, skip_special_tokens=True))
        embeds, attended, position_ids = full_sequence(llm, layout, prefix[b], mask[b], answer, positions)
        embeds = torch.cat((embeds, llm.plan_embedding[None, None]), dim=1)
        attended = torch.cat((attended, torch.ones(1, 1, dtype=torch.bool)), dim=1)
        position_ids = torch.cat((position_ids, position_ids[:, -1:] + 1), dim=1)
        hidden = decoder(inputs_embeds=embeds, attention_mask=attended, position_ids=position_ids)
        states.append(hidden.last_hidden_state[0, -1])
    return texts, torch.stack(states)


@pytest.mark.parametrize("positions", ["attended", "slots"])
def test_text_first_structured_decoding_equals_an_uncached_full_forward_reference(tiny, positions):
    llm = tiny("text_first", positions)
    torch.manual_seed(1)
    prefix = torch.randn(4, 5, llm.hidden_size)
    mask = torch.tensor([[1, 1, 1, 1, 1], [1, 0, 1, 1, 0], [0, 0, 1, 1, 1], [1, 1, 1, 1, 1]], dtype=torch.bool)
    expected_texts, expected_states = reference_decode(llm, "text_first", prefix, mask, positions)
    texts, plan_state = StructuredDecoder()(llm, prefix, mask)
    assert texts == expected_texts
    assert len(set(texts)) > 1  # the answers depend on the bridge tokens: the cache did not hide them
    torch.testing.assert_close(plan_state, expected_states, atol=1e-4, rtol=1e-4)


def test_paper_structured_decoding_still_equals_the_reference(tiny):
    llm = tiny("paper")
    torch.manual_seed(1)
    prefix, mask = torch.randn(2, 5, llm.hidden_size), torch.ones(2, 5, dtype=torch.bool)
    expected_texts, _ = reference_decode(llm, "paper", prefix, mask, "attended")
    assert StructuredDecoder()(llm, prefix, mask)[0] == expected_texts


def test_text_first_speculative_decoding_gives_the_structured_answers(tiny):
    llm = tiny("text_first")
    torch.manual_seed(2)
    prefix, mask = torch.randn(3, 4, llm.hidden_size), torch.ones(3, 4, dtype=torch.bool)
    plain = StructuredDecoder().decode(llm, prefix, mask)
    rng = random.Random(0)
    guess = {slot: rng.choice(values) for slot, values in vocabularies().items()}
    drafted = StructuredDecoder().decode(llm, prefix, mask, drafts=[plain.labels[0], guess, None])
    assert drafted.texts == plain.texts and drafted.accepted_slots[0] == len(plain.labels[0])
    # frames of one sequence: the second is drafted by the first's answer
    batch = SimpleNamespace(sequence=["a", "a", "b"], timestamp=[0, 1, 0])
    texts, states = TemporalSpeculativeDecoder()(llm, prefix, mask, batch)
    assert texts == plain.texts
    torch.testing.assert_close(states, plain.plan_state, atol=1e-4, rtol=1e-4)


def test_greedy_generate_with_text_first_equals_an_uncached_greedy_decode(tiny):
    llm = tiny("text_first")
    torch.manual_seed(3)
    prefix, mask = torch.randn(1, 4, llm.hidden_size), torch.ones(1, 4, dtype=torch.bool)
    tokens: list[int] = []
    for _ in range(6):
        embeds, attended, position_ids = full_sequence(llm, "text_first", prefix[0], mask[0], tokens, "attended")
        hidden = llm.causal_lm.model(inputs_embeds=embeds, attention_mask=attended, position_ids=position_ids)
        tokens.append(int(llm.causal_lm.lm_head(hidden.last_hidden_state[0, -1]).argmax()))
        if tokens[-1] == llm.end_token_id:
            break
    texts, _ = llm.generate(prefix, mask, max_new_tokens=len(tokens))
    expected = tokens[: tokens.index(llm.end_token_id)] if llm.end_token_id in tokens else tokens
    assert texts == [llm.tokenizer.decode(expected, skip_special_tokens=True)]


def test_the_text_prefix_is_computed_once_per_model_and_a_frame_feeds_its_bridge_tokens(tiny, monkeypatch):
    widths: list[int] = []
    for layout in ("paper", "text_first"):
        llm = tiny(layout)
        llm._text_prefix = None
        calls: list[tuple[int, int]] = []  # (rows, tokens) of each decoder call
        decode = llm._decode
        monkeypatch.setattr(
            llm, "_decode", lambda embeds, *a, **k: calls.append(embeds.shape[:2]) or decode(embeds, *a, **k)
        )
        prefix, mask = torch.randn(2, 5, llm.hidden_size), torch.ones(2, 5, dtype=torch.bool)
        StructuredDecoder().decode(llm, prefix, mask)
        assert [c for c in calls if c[0] == 1] == [(1, len(llm.prompt_before))]  # the text prefix, once
        calls.clear()
        StructuredDecoder().decode(llm, prefix, mask)  # a new decoder, the same model: the prefix is not fed again
        start = len(CaptionGrammar(llm.tokenizer, llm.end_token_id).start()[0])
        assert all(c[0] == 2 for c in calls) and calls[0][1] == 5 + len(llm.prompt_after) + start
        widths.append(calls[0][1])
        with torch.no_grad():  # an in-place update (as an optimiser step makes): the cached prefix is computed again
            llm.causal_lm.model.layers[0].mlp.down_proj.weight.mul_(1.0)
        calls.clear()
        StructuredDecoder().decode(llm, prefix, mask)
        assert calls[0] == (1, len(llm.prompt_before))
    assert widths[1] == widths[0] - (len(tiny("paper").prompt_after) - 6)  # the questions left the frame's prefill


def test_a_checkpoint_without_the_option_loads_with_the_papers_layout(smoke_components, tmp_path):
    from wild_drive.training.checkpoint import module_from_checkpoint
    from wild_drive.training.module import WildDriveModule

    assert without_retired({"llm": {"name": "qwen2_tiny"}})["llm"]["prompt_layout"] == "paper"
    assert without_retired({"llm": {"name": "qwen2_tiny", "prompt_layout": "text_first"}})["llm"] == {
        "name": "qwen2_tiny",
        "prompt_layout": "text_first",
    }
    torch.manual_seed(0)
    module = WildDriveModule(components=smoke_components("llm.prompt_layout=text_first"), phase=1)
    assert module.model.llm.prompt_layout == "text_first"
    new = tmp_path / "new.ckpt"
    torch.save({"state_dict": module.state_dict(), "hyper_parameters": dict(module.hparams)}, new)
    hparams = dict(module.hparams)
    llm = {k: v for k, v in hparams["components"]["llm"].items() if k != "prompt_layout"}
    hparams["components"] = {**hparams["components"], "llm": llm}
    old = tmp_path / "old.ckpt"
    torch.save({"state_dict": module.state_dict(), "hyper_parameters": hparams}, old)
    assert module_from_checkpoint(new)[0].model.llm.prompt_layout == "text_first"
    loaded = module_from_checkpoint(old)[0].model.llm
    assert loaded.prompt_layout == "paper"
    assert loaded.tokenizer.decode(loaded.prompt_after).startswith("<|vision_end|>\n1. ")  # the questions follow
