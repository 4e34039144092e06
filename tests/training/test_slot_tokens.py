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


def test_teacher_forced_slot_tokens_are_the_true_values_in_training_only(smoke_components, batch):
    from wild_drive.models.heads.base import slot_targets

    torch.manual_seed(0)
    model = WildDrive(**smoke_components("slot_head.llm_tokens=true", "slot_head.hard_tokens=true",
                                         "slot_head.token_teacher_forcing=1.0"))
    head = model.slot_head
    truth = slot_targets(batch.labels, head.vocab)  # (2, S)
    tables = head.value_embeddings.split(head.sizes)
    true_tokens = torch.stack([torch.stack([tables[s][truth[b, s]] for s in range(len(SLOTS))]) for b in range(2)])
    with torch.no_grad():
        model.train()
        scene = model.encode(batch)
        read, logits = model.bridge_for_llm(scene, batch.labels)
        assert torch.allclose(read.tokens[:, -len(SLOTS):], true_tokens)
        model.eval()
        scene = model.encode(batch)
        read, logits = model.bridge_for_llm(scene, batch.labels)  # prediction writes the head's own argmax
        guess = torch.stack([z.argmax(-1) for z in logits], dim=1)  # (2, S)
        own = torch.stack([torch.stack([tables[s][guess[b, s]] for s in range(len(SLOTS))]) for b in range(2)])
        assert torch.allclose(read.tokens[:, -len(SLOTS):], own)
        assert not torch.equal(guess, truth)  # an untrained head: what prediction writes is not the truth


SCENE_TOKENS = ("+scene_slot_head.positions=true", "+scene_slot_head.llm_tokens=true", "+scene_slot_head.hard_tokens=true")


def test_the_encoder_tokens_head_can_write_the_slot_tokens_at_the_llms_width(smoke_components, batch):
    torch.manual_seed(0)
    model = WildDrive(**smoke_components(*SCENE_TOKENS))
    assert model.token_head is model.scene_slot_head and not model.slot_head.feeds_llm
    model.eval()
    with torch.no_grad():
        scene = model.encode(batch)
        plain = model.bridge(scene)
        read, logits = model.bridge_for_llm(scene)
        assert read.tokens.shape == (2, plain.tokens.shape[1] + len(SLOTS), model.llm.hidden_size)
        assert model.scene_slot_head.value_embeddings.shape[1] == model.llm.hidden_size != scene.fused_tokens.shape[2]
        own = model.scene_slot_head(scene.fused_tokens, scene.fused_valid, positions=scene.token_positions())
        assert all(torch.equal(a, b) for a, b in zip(logits, own))  # it read the encoder tokens, with their places
        assert torch.allclose(read.tokens[:, plain.tokens.shape[1]:], model.scene_slot_head.value_tokens(own))
        expected = model.scene_slot_head.loss(scene.fused_tokens, scene.fused_valid, batch.labels,
                                              positions=scene.token_positions())
        assert torch.allclose(model(batch).losses["scene_slots"], expected, atol=1e-6)


def test_one_head_writes_the_slot_tokens(smoke_components):
    with pytest.raises(ValueError, match="both set llm_tokens"):
        WildDrive(**smoke_components(*SCENE_TOKENS, "slot_head.llm_tokens=true"))


def test_the_bridge_tokens_head_does_not_read_the_teacher_forced_slot_tokens(smoke_components, batch):
    torch.manual_seed(0)
    model = WildDrive(**smoke_components(*SCENE_TOKENS, "+scene_slot_head.token_teacher_forcing=1.0"))
    model.train()
    with torch.no_grad():
        losses = model(batch).losses
        bridged = model.bridge(model.encode(batch))  # train mode: the same batch statistics, no dropout
        own = model.slot_head.loss(bridged.tokens, bridged.mask, batch.labels, bridged.token_task)
        prefix, _ = model.with_slot_tokens(model.encode(batch), bridged, batch.labels)  # the true values appended
        leaked = model.slot_head.loss(prefix.tokens, prefix.mask, batch.labels, prefix.token_task)
    assert torch.allclose(losses["slots"], own, atol=1e-6)
    assert not torch.allclose(own, leaked, atol=1e-3)  # reading the appended tokens would change it
