"""The lexical slot head: values scored by the LLM's own word embeddings, as the caption writes them."""

from __future__ import annotations

import pytest
import torch

from wild_drive import registry
from wild_drive.batch import SLOTS
from wild_drive.build.qa import default_spec, render_caption
from wild_drive.models.heads.lexical import value_word_ids
from wild_drive.models.llm.qwen_models import Qwen2Tiny
from wild_drive.plugins import discover

TINY = dict(hidden_size=32, num_layers=1, num_heads=2, num_kv_heads=1, intermediate_size=64, seed=0)


@pytest.fixture(autouse=True)
def _builtins():
    discover(None)


@pytest.fixture(scope="module")
def llm(pytestconfig):
    return Qwen2Tiny(cache_dir=str(pytestconfig.cache.mkdir("wild_drive_qwen_tokenizer")), **TINY)


def _head(llm, **options):
    head = registry.build("slot_head", {"name": "lexical_pool", **options}, in_dim=llm.hidden_size)
    head.bind_llm(llm)
    return head


def _labels(k: int) -> dict[str, str]:
    """The k-th value of every slot (wrapping), a label set that need not be consistent."""
    vocab = default_spec().vocab
    return {slot: vocab[slot][k % len(vocab[slot])] for slot in SLOTS}


def test_value_words_are_the_captions_tokens(llm):
    """Each value's ids occur in the token ids of a caption that answers it (the words the LLM must write)."""
    vocab = default_spec().vocab
    ids = value_word_ids(llm.tokenizer, vocab, default_spec().underscore_as)
    assert len(ids) == sum(len(vocab[slot]) for slot in SLOTS)
    flat = [(slot, value) for slot in SLOTS for value in vocab[slot]]
    for k in range(4):
        labels = _labels(k)
        caption = llm.tokenizer(render_caption(labels), add_special_tokens=False)["input_ids"]
        for slot in SLOTS:
            words = ids[flat.index((slot, labels[slot]))]
            assert any(caption[i : i + len(words)] == words for i in range(len(caption))), (slot, labels[slot])
    partially = ids[flat.index(("availability", "partially_blocked"))]
    assert llm.tokenizer.decode(partially) == " partially blocked"


def test_a_token_that_is_a_values_word_answers_that_value(llm):
    """A token equal to the mean embedding of a value's words scores that value highest within its slot."""
    head = _head(llm)
    words = head.word_vectors().detach()  # (V_all, C)
    offsets = torch.tensor([0] + [len(head.vocab[s]) for s in SLOTS]).cumsum(0)
    for slot_index, slot in enumerate(SLOTS):
        for k in range(len(head.vocab[slot])):
            token = words[offsets[slot_index] + k].expand(1, 3, -1)  # three copies: whatever the pooling, that word
            logits = head(token, torch.ones(1, 3, dtype=torch.bool))[slot_index]
            assert logits.argmax(-1).item() == k, (slot, head.vocab[slot][k])


def test_the_slot_loss_reaches_the_word_embeddings_unless_detached(llm):
    tokens, mask = torch.randn(2, 5, llm.hidden_size, requires_grad=True), torch.ones(2, 5, dtype=torch.bool)
    labels = [_labels(0), _labels(1)]
    embedding = llm.causal_lm.get_input_embeddings().weight
    for detach, reaches in ((False, True), (True, False)):
        embedding.grad = None
        _head(llm, detach_words=detach).loss(tokens, mask, labels).backward()
        assert (embedding.grad is not None and embedding.grad.abs().sum() > 0) == reaches
    assert tokens.grad.abs().sum() > 0  # and always the tokens (the bridge)


def test_the_llm_stays_outside_the_heads_parameters(llm):
    head = _head(llm)
    assert {name for name, _ in head.named_parameters()} == {"norm.weight", "norm.bias", "queries", "log_scale"}
    assert not any(key.startswith("word") for key in head.state_dict())  # rebuilt from the tokenizer on load


def test_unbound_head_says_what_it_needs(llm):
    head = registry.build("slot_head", {"name": "lexical_pool"}, in_dim=llm.hidden_size)
    with pytest.raises(RuntimeError, match="bind_llm"):
        head(torch.randn(1, 2, llm.hidden_size), torch.ones(1, 2, dtype=torch.bool))
    narrow = registry.build("slot_head", {"name": "lexical_pool"}, in_dim=8)
    with pytest.raises(ValueError, match="8-wide tokens"):
        narrow.bind_llm(llm)


def test_a_model_without_an_llm_refuses_it():
    from wild_drive.training.model import WildDrive

    with pytest.raises(ValueError, match="lexical_pool reads the LLM's word embeddings: the experiment has no LLM"):
        WildDrive(
            camera_encoder={"name": "tiny_cnn", "out_dim": 16, "widths": [4, 4, 8, 16]},
            lidar_encoder=None,
            bridge=None,
            llm=None,
            planner={"name": "mtp", "horizons": [1.0, 2.0], "num_modes": 2, "hidden_dim": 16},
            model_dim=16,
            slot_head={"name": "lexical_pool"},
        )
