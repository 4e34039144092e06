"""``llm.vocab=trimmed`` (``models/llm/trimmed_vocab.py``): the tiny LLM keeps only the embedding / LM head rows of the
ids the prompt and the OR-C2P answers can produce; the text in and out is the full model's."""

from __future__ import annotations

import inspect
import random
from pathlib import Path

import pytest
import torch
from omegaconf import OmegaConf

from wild_drive.batch import SLOTS, TASKS
from wild_drive.build.qa import default_spec, parse_caption, render_answer, render_caption
from wild_drive.models.llm.caption_grammar import CaptionGrammar
from wild_drive.models.llm.qwen_models import PretrainedQwen, Qwen2Tiny
from wild_drive.models.llm.structured import StructuredDecoder
from wild_drive.models.llm.trimmed_vocab import OutsideVocabularyError
from wild_drive.vocab import vocabularies

SHAPE = dict(
    hidden_size=64,
    num_layers=2,
    num_heads=4,
    num_kv_heads=2,
    intermediate_size=128,
    head_dtype="float32",
    system_prompt="Answer.",
    instruction="Scene:",
)
CONF = Path(__file__).resolve().parents[2] / "conf"


def random_labels(rng: random.Random) -> dict[str, str]:
    return {slot: rng.choice(values) for slot, values in vocabularies().items()}


def kept_rows_copy(full: Qwen2Tiny, trimmed: Qwen2Tiny) -> None:
    """``trimmed`` takes ``full``'s weights: every tensor as it is, the embedding's (= the tied head's) kept rows."""
    kept = trimmed.token_rows.ids_kept
    source = full.state_dict()
    state = {
        key: source[key][kept] if value.shape != source.get(key, value).shape else source.get(key, value)
        for key, value in trimmed.state_dict().items()
    }
    trimmed.load_state_dict(state)


@pytest.fixture(scope="module")
def pair(pytestconfig):
    """A full and a trimmed tiny LLM with the same weights on the kept rows; the layers' weights are large, so the
    answers depend on the bridge tokens."""
    cache = str(pytestconfig.cache.mkdir("wild_drive_qwen_tokenizer"))
    full = Qwen2Tiny(cache_dir=cache, seed=0, **SHAPE).eval()
    with torch.no_grad():
        for weight in full.causal_lm.model.layers.parameters():
            if weight.dim() == 2:
                weight.normal_(0.0, 0.3, generator=torch.Generator().manual_seed(weight.numel()))
    trimmed = Qwen2Tiny(cache_dir=cache, seed=1, vocab="trimmed", **SHAPE).eval()
    kept_rows_copy(full, trimmed)
    return full, trimmed


def test_the_kept_ids_cover_every_caption_task_answer_prompt_and_special_token(pair):
    full, trimmed = pair
    tokenizer, kept = full.tokenizer, set(trimmed.token_rows.ids_kept.tolist())
    encode = lambda text: tokenizer.encode(text, add_special_tokens=False)  # noqa: E731
    rng = random.Random(0)
    labels = [random_labels(rng) for _ in range(200)]
    labels += [{**labels[0], slot: value} for slot, values in vocabularies().items() for value in values]
    spec = default_spec()
    for one in labels:
        assert set(encode(render_caption(one))) <= kept, one
        for task in TASKS:
            assert set(encode(render_answer(task, one, spec))) <= kept
            assert set(encode(spec.separator + render_answer(task, one, spec))) <= kept
    assert set(full.prompt_before + full.prompt_after) <= kept
    specials = ["<|plan|>", "<|im_end|>", "<|im_start|>", "<|endoftext|>", "<|vision_start|>", "<|vision_end|>"]
    assert set(tokenizer.convert_tokens_to_ids(specials)) <= kept
    assert len(kept) < 1000 and trimmed.causal_lm.get_input_embeddings().num_embeddings == len(kept)
    assert trimmed.causal_lm.lm_head.weight is trimmed.causal_lm.get_input_embeddings().weight  # still tied


def test_trimmed_and_full_give_the_same_logits_on_the_kept_ids(pair):
    full, trimmed = pair
    kept = trimmed.token_rows.ids_kept
    ids = torch.tensor(
        [
            full.prompt_before
            + full.tokenizer.encode(render_caption(random_labels(random.Random(1))), add_special_tokens=False)
            + [full.plan_token_id]
        ]
    )
    with torch.no_grad():
        theirs = full.causal_lm(inputs_embeds=full.embed(ids)).logits[0]  # (L, 151936)
        ours = trimmed.causal_lm(inputs_embeds=trimmed.embed(ids)).logits[0]  # (L, K)
    assert ours.shape == (ids.shape[1], kept.numel())
    torch.testing.assert_close(ours, theirs[:, kept], atol=1e-5, rtol=1e-5)


def test_the_text_loss_is_the_full_model_s_logits_renormalised_over_the_kept_ids(pair):
    full, trimmed = pair
    kept = trimmed.token_rows.ids_kept
    torch.manual_seed(0)
    prefix, mask = torch.randn(2, 3, 64), torch.ones(2, 3, dtype=torch.bool)
    answers = [render_caption(random_labels(random.Random(seed))) for seed in (2, 3)]
    with torch.no_grad():
        loss = trimmed(prefix, mask, answers).loss
        hidden, _, (rows, cols, targets) = full._teacher_forced(prefix, mask, full._answer_ids(answers), plan=True)
        logits = full.causal_lm.lm_head(hidden[rows, cols])[:, kept]  # (K, kept) the full head on the kept ids
        column = (targets[:, None] == kept[None]).float().argmax(-1)  # each target's place among the kept ids
        expected = torch.nn.functional.cross_entropy(logits, column)
    torch.testing.assert_close(loss, expected, atol=1e-5, rtol=1e-5)


def test_structured_and_speculative_decoding_write_the_full_model_s_text(pair):
    full, trimmed = pair
    torch.manual_seed(1)
    prefix = torch.randn(4, 5, 64)
    mask = torch.tensor([[1, 1, 1, 1, 1], [1, 0, 1, 1, 0], [0, 0, 1, 1, 1], [1, 1, 1, 1, 1]], dtype=torch.bool)
    theirs, ours = StructuredDecoder().decode(full, prefix, mask), StructuredDecoder().decode(trimmed, prefix, mask)
    assert ours.texts == theirs.texts and len(set(ours.texts)) > 1
    assert [parse_caption(t) for t in ours.texts] == ours.labels == theirs.labels
    torch.testing.assert_close(ours.plan_state, theirs.plan_state, atol=1e-4, rtol=1e-4)
    drafts = [theirs.labels[0], random_labels(random.Random(4)), None, theirs.labels[3]]
    drafted = StructuredDecoder().decode(trimmed, prefix, mask, drafts=drafts)
    assert drafted.texts == theirs.texts and drafted.accepted_slots[0] == len(SLOTS)


def test_greedy_generate_is_the_full_model_s_greedy_over_the_kept_ids(pair):
    full, trimmed = pair
    kept = trimmed.token_rows.ids_kept
    torch.manual_seed(2)
    prefix, mask = torch.randn(1, 3, 64), torch.ones(1, 3, dtype=torch.bool)
    texts, _ = trimmed.generate(prefix, mask, max_new_tokens=8)
    answer: list[int] = []  # the reference: no cache, the full model's logits at the kept ids
    for _ in range(8):
        with torch.no_grad():
            hidden, layout, _ = full._teacher_forced(prefix, mask, [answer], plan=False)
            logits = full.causal_lm.lm_head(hidden[0, layout.last_index[0]])  # (151936,)
        answer.append(int(kept[logits[kept].argmax()]))
        if answer[-1] == full.end_token_id:
            break
    expected = full.tokenizer.decode([t for t in answer if t != full.end_token_id], skip_special_tokens=True)
    assert texts == [expected]


def test_text_outside_the_kept_ids_is_refused_naming_it(pair):
    _, trimmed = pair
    prefix, mask = torch.randn(1, 2, 64), torch.ones(1, 2, dtype=torch.bool)
    with pytest.raises(OutsideVocabularyError, match=r"'Weather: sunny, hello world\.'.*' hello'"):
        trimmed(prefix, mask, ["Weather: sunny, hello world."])
    with pytest.raises(OutsideVocabularyError, match="Zebra"):
        trimmed.text_log_likelihood(prefix, mask, [" Zebra"])
    hello = trimmed.tokenizer.encode("Hello", add_special_tokens=False)
    assert not set(hello) & set(trimmed.token_rows.ids_kept.tolist())
    with pytest.raises(OutsideVocabularyError, match="outside the trimmed vocabulary"):
        trimmed.embed(torch.tensor([hello]))


def test_weights_of_another_kept_id_set_and_a_hugging_face_export_are_refused(pair, tmp_path):
    _, trimmed = pair
    state = trimmed.state_dict()
    state["token_rows.ids_kept"] = state["token_rows.ids_kept"].flip(0)
    with pytest.raises(ValueError, match="trimmed vocabulary"):
        trimmed.load_state_dict(state)
    with pytest.raises(ValueError, match="llm.vocab=full"):
        trimmed.save_pretrained(str(tmp_path))


def test_the_grammar_s_tokens_are_the_same_ids_through_a_trimmed_model(pair):
    full, trimmed = pair
    labels = random_labels(random.Random(5))
    assert CaptionGrammar(trimmed.tokenizer, trimmed.end_token_id).tokens(labels) == CaptionGrammar(
        full.tokenizer, full.end_token_id
    ).tokens(labels)


def test_the_paper_size_configs_keep_the_full_vocabulary():
    for name in ("qwen2_5_0_5b", "qwen2_5_3b"):
        assert OmegaConf.load(CONF / "llm" / f"{name}.yaml").get("vocab", "full") == "full"
    assert "vocab" not in inspect.signature(PretrainedQwen.__init__).parameters  # real weights: every row
    assert inspect.signature(Qwen2Tiny.__init__).parameters["vocab"].default == "full"  # what old checkpoints had


def test_an_old_full_vocabulary_checkpoint_still_loads(smoke_components, tmp_path, one_thread):
    """A checkpoint of the tiny model written before ``vocab`` existed stores no ``vocab``: it builds the full model."""
    from wild_drive.training.checkpoint import module_from_checkpoint
    from wild_drive.training.module import WildDriveModule

    components = smoke_components("llm.vocab=full")
    components["llm"] = {k: v for k, v in components["llm"].items() if k != "vocab"}
    torch.manual_seed(0)
    module = WildDriveModule(components=components, phase=1)
    path = tmp_path / "old.ckpt"
    torch.save({"state_dict": module.state_dict(), "hyper_parameters": dict(module.hparams)}, path)
    loaded, _ = module_from_checkpoint(path)
    assert loaded.model.llm.causal_lm.get_input_embeddings().num_embeddings == 151936
    assert loaded.model.llm.token_rows is None
