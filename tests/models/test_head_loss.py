"""linear_cross_entropy: the tiled LM-head loss equals F.cross_entropy on the full logits (value and gradients)."""

from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F

from wild_drive.models import precision
from wild_drive.models.llm import head_loss
from wild_drive.models.llm.head_loss import linear_cross_entropy, resolve_head_dtype

VOCAB, HIDDEN, ROWS, CHUNK = 1000, 16, 37, 96  # 1000 = 10 full tiles of 96 and a last one of 40


def problem(seed: int = 0, scale: float = 1.0):
    g = torch.Generator().manual_seed(seed)
    hidden = (torch.randn(ROWS, HIDDEN, generator=g) * scale).requires_grad_()
    weight = torch.randn(VOCAB, HIDDEN, generator=g).requires_grad_()
    targets = torch.randint(VOCAB, (ROWS,), generator=g)
    targets[:3] = torch.tensor([0, VOCAB - 1, 960])  # first row of the first tile, last of the short last tile
    return hidden, weight, targets


def reference(hidden, weight, targets):
    loss = F.cross_entropy(hidden @ weight.t(), targets)
    return (loss, *torch.autograd.grad(loss, (hidden, weight)))


def tiled(hidden, weight, targets, dtype=torch.float32):
    loss = linear_cross_entropy(hidden, weight, targets, compute_dtype=dtype, vocab_chunk=CHUNK)
    return (loss, *torch.autograd.grad(loss, (hidden, weight)))


def test_float32_equals_full_logits_cross_entropy():
    # scale 3: peaked softmaxes, so the online max / rescaling across tiles is exercised
    for result, expected in zip(tiled(*problem(scale=3.0)), reference(*problem(scale=3.0))):
        torch.testing.assert_close(result, expected, rtol=1e-5, atol=1e-6)


def test_bfloat16_is_close_to_full_logits_cross_entropy():
    loss, grad_h, grad_w = tiled(*problem(), dtype=torch.bfloat16)
    ref_loss, ref_h, ref_w = (t.detach() for t in reference(*problem()))
    assert abs(float(loss.detach() - ref_loss)) < 2e-2 * float(ref_loss)
    assert float((grad_h - ref_h).norm() / ref_h.norm()) < 2e-2
    assert float((grad_w - ref_w).norm() / ref_w.norm()) < 2e-2
    assert grad_h.dtype == torch.float32 and grad_w.dtype == torch.float32


def test_frozen_head_gets_no_gradient_and_hidden_still_does():
    hidden, weight, targets = problem()
    weight.requires_grad_(False)  # LoRA: the LM head is frozen
    loss = linear_cross_entropy(hidden, weight, targets, vocab_chunk=CHUNK)
    loss.backward()
    assert weight.grad is None
    expected = torch.autograd.grad(F.cross_entropy(hidden @ weight.t(), targets), hidden)[0]
    torch.testing.assert_close(hidden.grad, expected, rtol=1e-5, atol=1e-6)


def test_upstream_scale_and_tied_uses_reach_the_gradients():
    hidden, weight, targets = problem()
    # the head's weight is also the input embedding (tied) and the loss is weighted: autograd must add both
    loss = 0.5 * linear_cross_entropy(hidden, weight, targets, vocab_chunk=CHUNK) + weight[targets].pow(2).sum()
    got = torch.autograd.grad(loss, (hidden, weight))
    ref = 0.5 * F.cross_entropy(hidden @ weight.t(), targets) + weight[targets].pow(2).sum()
    for result, expected in zip(got, torch.autograd.grad(ref, (hidden, weight))):
        torch.testing.assert_close(result, expected, rtol=1e-5, atol=1e-6)


def test_no_grad_value_equals_training_value():
    hidden, weight, targets = problem()
    with torch.no_grad():
        evaluated = linear_cross_entropy(hidden, weight, targets, vocab_chunk=CHUNK)
    torch.testing.assert_close(evaluated, linear_cross_entropy(hidden, weight, targets, vocab_chunk=CHUNK).detach())


def test_bad_inputs_are_named():
    hidden, weight, targets = problem()
    with pytest.raises(ValueError, match="hidden .* and weight"):
        linear_cross_entropy(hidden, weight[:, :4], targets)
    with pytest.raises(ValueError, match="targets"):
        linear_cross_entropy(hidden, weight, targets[:5])
    with pytest.raises(ValueError, match="no target rows"):
        linear_cross_entropy(hidden[:0], weight, targets[:0])
    with pytest.raises(ValueError, match="head_dtype"):
        resolve_head_dtype("float16x", torch.device("cpu"))


def test_auto_head_dtype_follows_the_hardware(monkeypatch):
    assert resolve_head_dtype("float32", torch.device("cpu")) is torch.float32
    assert resolve_head_dtype("bfloat16", torch.device("cpu")) is torch.bfloat16
    monkeypatch.setattr(precision, "bf16_is_fast", lambda device: False)
    assert resolve_head_dtype("auto", torch.device("cpu")) is torch.float32
    monkeypatch.setattr(precision, "bf16_is_fast", lambda device: True)
    assert resolve_head_dtype("auto", torch.device("cpu")) is torch.bfloat16


def test_token_log_probs_equal_the_full_log_softmax():
    hidden, weight, targets = problem(scale=3.0)
    expected = F.log_softmax(hidden @ weight.t(), dim=-1).gather(1, targets[:, None]).squeeze(1)
    result = head_loss.token_log_probs(hidden, weight, targets, vocab_chunk=CHUNK)
    torch.testing.assert_close(result, expected.detach(), rtol=1e-5, atol=1e-5)
    assert not result.requires_grad


def test_skip_below_drops_only_the_confident_rows_gradients():
    hidden, weight, targets = problem(scale=3.0)
    with torch.no_grad():  # make the first 12 rows confident: their target logit far above the rest
        hidden[:12] = 4.0 * weight[targets[:12]]
    row_loss = F.cross_entropy(hidden @ weight.t(), targets, reduction="none")
    skip = 1e-3
    confident = row_loss < skip
    assert 5 <= int(confident.sum()) < ROWS  # both kinds of rows are there
    loss = linear_cross_entropy(hidden, weight, targets, vocab_chunk=CHUNK, skip_below=skip)
    grad_h, grad_w = torch.autograd.grad(loss, (hidden, weight))
    torch.testing.assert_close(loss.detach(), row_loss.mean().detach(), rtol=1e-5, atol=1e-6)  # the value: every row
    # the gradients: those of the other rows' summed loss over every row's count (the mean's divisor)
    kept = torch.where(confident, 0.0, row_loss).sum() / ROWS
    ref_h, ref_w = torch.autograd.grad(kept, (hidden, weight), retain_graph=True)
    torch.testing.assert_close(grad_h, ref_h, rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(grad_w, ref_w, rtol=1e-5, atol=1e-6)
    assert float(grad_h[confident].abs().max()) == 0.0
    # and what was dropped is small: the exact gradient of the confident rows is bounded by their loss
    exact_h = torch.autograd.grad(row_loss.mean(), hidden)[0]
    assert float(exact_h[confident].abs().max()) < 2 * skip * float(weight.detach().abs().max()) / ROWS
    # a threshold above every row's loss leaves no gradient at all, and a negative one is refused
    loss = linear_cross_entropy(hidden, weight, targets, vocab_chunk=CHUNK, skip_below=1e9)
    assert all(float(g.abs().max()) == 0.0 for g in torch.autograd.grad(loss, (hidden, weight)))
    with pytest.raises(ValueError, match="skip_below"):
        linear_cross_entropy(hidden, weight, targets, skip_below=-1.0)
