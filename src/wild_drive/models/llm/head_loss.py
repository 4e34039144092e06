"""``L_text``'s last step, ``cross_entropy(hidden @ weight.T, targets)``, without the ``(K, V)`` logits.

Over Qwen2.5's 151,936-entry vocabulary the logits of a batch's answer tokens are the largest tensor of
a training step, and passing over them (log-softmax, its backward, the two head matmuls) was most of
the tiny default's step on the CPU. Here the head is evaluated in vocabulary tiles of ``vocab_chunk``
rows of ``weight``, small enough to stay in cache:

1. each row's log-sum-exp, online over the tiles (running max and sum), and its target logit;
2. when gradients are wanted, each tile again: ``softmax - onehot`` times ``weight`` / ``hidden``
   accumulates ``d loss / d hidden`` and ``d loss / d weight`` (fp32), so ``backward`` only scales them.

The matmuls run in ``compute_dtype`` (``head_dtype``: bf16 where the hardware has it, see
:func:`resolve_head_dtype`; every reduction is fp32). In bf16 the logits carry bf16 rounding, as
they do under mixed-precision training with an autocast LM head. ``float32`` gives
``F.cross_entropy``'s value and gradients to float rounding (tested).

Measured on a 2-core CPU with AMX, K=768 answer tokens (a batch of 16 captions), hidden 128
(``python benchmarks/bench_head_loss.py``): forward + backward 0.94 s with the full logits and
``F.cross_entropy``, 0.62 s tiled in float32, 0.37 s tiled in bfloat16; the ``wild_drive_tiny``
phase-1 step fell from 1.6-2.0 s to 1.0-1.1 s, and 11 phase-1 epochs of ``make demo`` from 749 s to 528 s.
"""

from __future__ import annotations

import torch

HEAD_DTYPES = ("auto", "float32", "bfloat16")


def bf16_is_fast(device: torch.device) -> bool:
    """Whether bf16 matmuls have hardware support on ``device`` (CUDA bf16, or a CPU with AVX512-BF16 / AMX)."""
    if device.type == "cuda":
        return bool(torch.cuda.is_bf16_supported())
    if device.type == "cpu":
        probes = (getattr(torch.cpu, "_is_avx512_bf16_supported", None), getattr(torch.cpu, "_is_amx_tile_supported", None))
        return any(bool(probe()) for probe in probes if probe is not None)
    return False


def resolve_head_dtype(name: str, device: torch.device) -> torch.dtype:
    """``head_dtype`` -> the matmul dtype: ``auto`` is bf16 where :func:`bf16_is_fast`, else fp32."""
    if name not in HEAD_DTYPES:
        raise ValueError(f"llm.head_dtype must be one of {HEAD_DTYPES}, got {name!r}")
    if name == "auto":
        return torch.bfloat16 if bf16_is_fast(device) else torch.float32
    return getattr(torch, name)


def _tiles(vocab: int, chunk: int) -> range:
    return range(0, vocab, chunk)


def _log_normaliser(hidden: torch.Tensor, weight: torch.Tensor, targets: torch.Tensor, chunk: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Pass 1: ``(K,)`` log-sum-exp and ``(K,)`` target logit, both fp32, from tiles of ``weight`` (compute dtype)."""
    rows = hidden.shape[0]
    running_max = torch.full((rows,), float("-inf"), device=hidden.device)
    running_sum = torch.zeros(rows, device=hidden.device)
    target_logit = torch.zeros(rows, device=hidden.device)
    for start in _tiles(weight.shape[0], chunk):
        logits = (hidden @ weight[start:start + chunk].t()).float()  # (K, chunk)
        new_max = torch.maximum(running_max, logits.max(dim=-1).values)
        running_sum = running_sum * (running_max - new_max).exp() + (logits - new_max[:, None]).exp_().sum(dim=-1)
        running_max = new_max
        local = targets - start
        inside = (local >= 0) & (local < logits.shape[1])  # rows whose target lies in this tile (no host sync)
        picked = logits.gather(1, local.clamp(0, logits.shape[1] - 1)[:, None]).squeeze(1)
        target_logit = torch.where(inside, picked, target_logit)
    return running_max + running_sum.log(), target_logit


class _LinearCrossEntropy(torch.autograd.Function):
    @staticmethod
    def forward(ctx, hidden, weight, targets, compute_dtype, chunk):
        h, w = hidden.detach().to(compute_dtype), weight.detach().to(compute_dtype)  # (K, H), (V, H)
        lse, target_logit = _log_normaliser(h, w, targets, chunk)
        rows = hidden.shape[0]
        grad_hidden = torch.zeros(hidden.shape, dtype=torch.float32, device=hidden.device)
        grad_weight = torch.zeros(weight.shape, dtype=torch.float32, device=weight.device) if ctx.needs_input_grad[1] else None
        for start in _tiles(w.shape[0], chunk):
            tile = w[start:start + chunk]
            probs = (h @ tile.t()).float().sub_(lse[:, None]).exp_().to(compute_dtype)  # (K, chunk) softmax
            grad_hidden += (probs @ tile).float()
            if grad_weight is not None:
                grad_weight[start:start + chunk] = (probs.t() @ h).float()
        # the one-hot part of softmax - onehot, exactly
        grad_hidden -= weight.detach()[targets].float()
        if grad_weight is not None:
            grad_weight.index_add_(0, targets, -hidden.detach().float())
        ctx.save_for_backward(grad_hidden, grad_weight if grad_weight is not None else torch.empty(0))
        ctx.has_weight_grad = grad_weight is not None
        ctx.dtypes = (hidden.dtype, weight.dtype)
        return (lse - target_logit).sum() / rows

    @staticmethod
    def backward(ctx, grad_output):
        grad_hidden, grad_weight = ctx.saved_tensors
        scale = grad_output.float() / grad_hidden.shape[0]
        hidden_grad = (grad_hidden * scale).to(ctx.dtypes[0])
        weight_grad = (grad_weight * scale).to(ctx.dtypes[1]) if ctx.has_weight_grad else None
        return hidden_grad, weight_grad, None, None, None


def linear_cross_entropy(
    hidden: torch.Tensor, weight: torch.Tensor, targets: torch.Tensor, *,
    compute_dtype: torch.dtype = torch.float32, vocab_chunk: int = 1024,
) -> torch.Tensor:
    """Mean cross-entropy of ``hidden (K, H) @ weight (V, H).T`` against ``targets (K,)`` (no bias, no ignore index)."""
    if hidden.dim() != 2 or weight.dim() != 2 or hidden.shape[1] != weight.shape[1]:
        raise ValueError(f"linear_cross_entropy: hidden (K, H) and weight (V, H), got {tuple(hidden.shape)} and {tuple(weight.shape)}")
    if targets.shape != hidden.shape[:1]:
        raise ValueError(f"linear_cross_entropy: targets {tuple(targets.shape)} for {hidden.shape[0]} rows")
    if hidden.shape[0] == 0:
        raise ValueError("linear_cross_entropy: no target rows (every label is ignored)")
    if vocab_chunk < 1:
        raise ValueError(f"linear_cross_entropy: vocab_chunk must be positive, got {vocab_chunk}")
    if torch.is_grad_enabled() and (hidden.requires_grad or weight.requires_grad):
        return _LinearCrossEntropy.apply(hidden, weight, targets, compute_dtype, int(vocab_chunk))
    return -token_log_probs(hidden, weight, targets, compute_dtype=compute_dtype, vocab_chunk=vocab_chunk).mean()


@torch.no_grad()
def token_log_probs(
    hidden: torch.Tensor, weight: torch.Tensor, targets: torch.Tensor, *,
    compute_dtype: torch.dtype = torch.float32, vocab_chunk: int = 1024,
) -> torch.Tensor:
    """``(K,)`` fp32 log-probability of each target under ``log_softmax(hidden (K, H) @ weight (V, H).T)``, in tiles
    (no (K, V) logits held; no gradient)."""
    lse, target_logit = _log_normaliser(hidden.to(compute_dtype), weight.to(compute_dtype), targets, int(vocab_chunk))
    return target_logit - lse
