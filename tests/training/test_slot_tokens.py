"""``slot_head.llm_tokens``: the bridge-token slot head's per-slot tokens are appended to what the LLM reads, in
training and in prediction alike, and the text loss trains them."""

from __future__ import annotations

import pytest
import torch

from wild_drive.batch import SLOTS
from wild_drive.training.model import WildDrive

from _dense_heads import first_and_last, reached


@pytest.fixture(scope="module")
def model(smoke_components):
    torch.manual_seed(0)
    return WildDrive(**smoke_components("slot_head.llm_tokens=true"))


@pytest.fixture(scope="module")
def batch(tiny_orc2p):
    return first_and_last(tiny_orc2p)


def test_the_llm_reads_the_bridge_tokens_then_one_token_per_slot(model, batch):
    scene = model.encode(batch)
    plain = model.bridge(scene)
    read, logits = model.bridge_for_llm(scene)
    count = plain.tokens.shape[1]
    assert read.tokens.shape == (2, count + len(SLOTS), plain.tokens.shape[2])
    assert torch.equal(read.tokens[:, :count], plain.tokens)
    assert torch.allclose(read.tokens[:, count:], model.slot_head.value_tokens(logits))
    assert read.mask[:, count:].all() and torch.equal(read.mask[:, :count], plain.mask)
    assert torch.equal(read.token_task[count:], model.slot_head.slot_task)


def test_the_text_loss_trains_the_slot_tokens_and_the_head_loss_reuses_their_logits(model, batch):
    model.train()
    model.zero_grad()
    model(batch).losses["text"].backward()
    assert model.slot_head.value_embeddings.grad is not None and model.slot_head.value_embeddings.grad.abs().sum() > 0
    assert reached(model.slot_head)
    model.zero_grad()
    model.eval()
    with torch.no_grad():
        scene = model.encode(batch)
        bridged = model.bridge(scene)
        expected = model.slot_head.loss(bridged.tokens, bridged.mask, batch.labels, bridged.token_task)
        assert torch.allclose(model(batch).losses["slots"], expected, atol=1e-6)


def test_prediction_reads_the_same_prefix(model, batch):
    model.eval()
    texts, _, bridged = model.predict(batch, max_new_tokens=4)
    assert len(texts) == 2
    with torch.no_grad():
        expected, _ = model.bridge_for_llm(model.encode(batch))
    assert bridged.tokens.shape[1] == model.bridge(model.encode(batch)).tokens.shape[1] + len(SLOTS)
    assert torch.allclose(bridged.tokens, expected.tokens)


def test_slot_tokens_need_an_llm(smoke_components):
    components = smoke_components("slot_head.llm_tokens=true")
    components["llm"] = None
    with pytest.raises(ValueError, match="no LLM"):
        WildDrive(**components)
