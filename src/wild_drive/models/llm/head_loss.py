"""``L_text``'s last step, ``cross_entropy(hidden @ weight.T, targets)``, without the ``(K, V)`` logits.

Over Qwen2.5's 151,936-entry vocabulary the logits of a batch's answer tokens are the largest tensor of
a training step, and passing over them (log-softmax, its backward, the two head matmuls) was most of
the tiny default's step on the CPU. Here the head is evaluated in vocabulary tiles of ``vocab_chunk``
rows of ``weight``, small enough to stay in cache:

1. each row's log-sum-exp from per-tile maxima and sums, and its target logit;
2. when gradients are wanted, each tile again: ``softmax - onehot`` times ``weight`` / ``hidden``
   accumulates ``d loss / d hidden`` and ``d loss / d weight`` (fp32), so ``backward`` only scales them
   (not at all for the usual upstream gradient of 1 on the CPU; on an accelerator always, reading it would sync).

With ``skip_below`` > 0 the second pass runs only for the rows whose loss is at or above it; the others (a trained
model's confident tokens, e.g. a caption's template words) get no gradient, the value stays exact.

The matmuls, and the elementwise passes over each ``(K, chunk)`` tile (done in place on its logits), run
in ``compute_dtype`` (``head_dtype``: bf16 where the hardware has it, see :func:`resolve_head_dtype`);
sums accumulate in fp32 and everything per row is fp32. In bf16 the logits carry bf16 rounding, as they
do under mixed-precision training with an autocast LM head, and a tile's sum is rounded to bf16 (2^-9
relative, ~0.004 at most on a log-sum-exp). ``float32`` gives ``F.cross_entropy``'s value and gradients
to float rounding (tested). Speed: ``python benchmarks/bench_head_loss.py``; figures in docs/experiments.md.
"""

from __future__ import annotations

import torch

from wild_drive.models.precision import resolve_compute_dtype


def resolve_head_dtype(name: str, device: torch.device) -> torch.dtype:
    """``head_dtype`` -> the matmul dtype: ``auto`` is bf16 where the hardware is fast at it, else fp32."""
    return resolve_compute_dtype(name, device, option="llm.head_dtype")


def _tiles(vocab: int, chunk: int) -> range:
    return range(0, vocab, chunk)


def _log_normaliser(
    hidden: torch.Tensor, weight: torch.Tensor, targets: torch.Tensor, chunk: int
) -> tuple[torch.Tensor, torch.Tensor]:
    """Pass 1: ``(K,)`` log-sum-exp and ``(K,)`` target logit, both fp32, from tiles of ``weight`` (compute dtype).

    Per tile, in place on its logits in the compute dtype: the row max, ``exp(logits - max)`` and its sum (fp32
    accumulation, rounded to the compute dtype: a relative error of 2^-9 in bf16, below the logits' own
    rounding); the ``(K, tiles)`` partial maxima and sums are combined once at the end."""
    rows = hidden.shape[0]
    target_logit = torch.zeros(rows, dtype=hidden.dtype, device=hidden.device)
    maxima, sums = [], []
    for start in _tiles(weight.shape[0], chunk):
        logits = hidden @ weight[start : start + chunk].t()  # (K, chunk), compute dtype
        local = targets - start
        inside = (local >= 0) & (local < logits.shape[1])  # rows whose target lies in this tile (no host sync)
        picked = logits.gather(1, local.clamp(0, logits.shape[1] - 1)[:, None]).squeeze(1)
        target_logit = torch.where(inside, picked, target_logit)  # the tile's own rounding, before the in-place exp
        tile_max = logits.amax(dim=-1)
        sums.append(logits.sub_(tile_max[:, None]).exp_().sum(dim=-1))  # fp32 accumulator, compute-dtype result
        maxima.append(tile_max)
    partial = torch.stack(maxima, dim=-1).float() + torch.stack(sums, dim=-1).float().log()  # (K, tiles)
    return torch.logsumexp(partial, dim=-1), target_logit.float()


def _gradient_pass(
    h: torch.Tensor,
    w: torch.Tensor,
    hidden: torch.Tensor,
    weight: torch.Tensor,
    targets: torch.Tensor,
    lse: torch.Tensor,
    rows: int,
    chunk: int,
    grad_weight: torch.Tensor | None,
) -> torch.Tensor:
    """Pass 2 over the vocabulary tiles for k of the ``rows`` rows (``h``, ``hidden`` (k, H) in the compute dtype and
    as given, their ``targets`` and ``lse`` (k,)): returns their ``(softmax - onehot) / rows @ weight`` (k, H) fp32 and
    writes ``(softmax - onehot).T / rows @ hidden`` into ``grad_weight`` (V, H) fp32, when given.

    softmax = exp(logits - shift) * fix per row: the shift is lse in the compute dtype, so each tile's exp runs in
    place on its logits; fix = exp(shift - lse) (fp32, ~1) and 1 / rows (the mean) scale the (k, H) factors instead
    of the (k, chunk) tiles."""
    shift = lse.to(h.dtype)
    fix = (shift.float() - lse).exp_() / rows  # (k,)
    h_fixed = (h.float() * fix[:, None]).to(h.dtype)  # (k, H)
    grad_hidden = torch.zeros(h.shape, dtype=torch.float32, device=h.device)
    for start in _tiles(w.shape[0], chunk):
        tile = w[start : start + chunk]
        probs = (h @ tile.t()).sub_(shift[:, None]).exp_()  # (k, chunk), softmax / fix
        grad_hidden += probs @ tile
        if grad_weight is not None:
            grad_weight[start : start + chunk] = probs.t() @ h_fixed  # every row of grad_weight is written
    grad_hidden *= fix[:, None]
    grad_hidden -= weight[targets].float() / rows  # the one-hot part of softmax - onehot, exactly
    if grad_weight is not None:
        grad_weight.index_add_(0, targets, hidden.float(), alpha=-1.0 / rows)
    return grad_hidden


class _LinearCrossEntropy(torch.autograd.Function):
    @staticmethod
    def forward(ctx, hidden, weight, targets, compute_dtype, chunk, skip_below):
        h, w = hidden.detach().to(compute_dtype), weight.detach().to(compute_dtype)  # (K, H), (V, H)
        lse, target_logit = _log_normaliser(h, w, targets, chunk)
        rows = hidden.shape[0]
        row_loss = lse - target_logit  # (K,) fp32
        grad_weight = (
            torch.empty(weight.shape, dtype=torch.float32, device=weight.device) if ctx.needs_input_grad[1] else None
        )
        if skip_below > 0:  # pass 2 only for the rows at or above skip_below; the others get no gradient
            kept = (row_loss >= skip_below).nonzero().squeeze(1)  # (k,); a host sync on an accelerator
            grad_hidden = torch.zeros(hidden.shape, dtype=torch.float32, device=hidden.device)
            grad_hidden[kept] = _gradient_pass(
                h[kept], w, hidden.detach()[kept], weight.detach(), targets[kept], lse[kept], rows, chunk, grad_weight
            )  # k = 0: grad_weight all zero
        else:
            grad_hidden = _gradient_pass(h, w, hidden.detach(), weight.detach(), targets, lse, rows, chunk, grad_weight)
        ctx.save_for_backward(grad_hidden, grad_weight if grad_weight is not None else torch.empty(0))
        ctx.has_weight_grad = grad_weight is not None
        ctx.dtypes = (hidden.dtype, weight.dtype)
        return row_loss.mean()  # every row counts in the value and in the mean's divisor

    @staticmethod
    def backward(ctx, grad_output):
        grad_hidden, grad_weight = ctx.saved_tensors
        # the usual case (loss weight 1) skips a pass over the (V, H) gradient; reading the value is free on the
        # CPU, on an accelerator it would be a host sync every step, so there the pass is always made
        unit = grad_output.device.type == "cpu" and bool(grad_output == 1)

        def scaled(grad: torch.Tensor, dtype: torch.dtype) -> torch.Tensor:
            return (grad if unit else grad * grad_output.float()).to(dtype)

        weight_grad = scaled(grad_weight, ctx.dtypes[1]) if ctx.has_weight_grad else None
        return scaled(grad_hidden, ctx.dtypes[0]), weight_grad, None, None, None, None


def linear_cross_entropy(
    hidden: torch.Tensor,
    weight: torch.Tensor,
    targets: torch.Tensor,
    *,
    compute_dtype: torch.dtype = torch.float32,
    vocab_chunk: int = 1024,
    skip_below: float = 0.0,
) -> torch.Tensor:
    """Mean cross-entropy of ``hidden (K, H) @ weight (V, H).T`` against ``targets (K,)`` (no bias, no ignore index).

    ``skip_below`` > 0: rows whose loss is below it get no gradient (their ``softmax - onehot`` has an L1 norm of
    ``2 (1 - exp(-loss))`` < ``2 skip_below``), so the second pass over the vocabulary runs only for the others; the
    value, and the gradient of every other row, stay exact. 0: every row's exact gradient."""
    if hidden.dim() != 2 or weight.dim() != 2 or hidden.shape[1] != weight.shape[1]:
        raise ValueError(
            f"linear_cross_entropy: hidden (K, H) and weight (V, H), got {tuple(hidden.shape)} and {tuple(weight.shape)}"
        )
    if targets.shape != hidden.shape[:1]:
        raise ValueError(f"linear_cross_entropy: targets {tuple(targets.shape)} for {hidden.shape[0]} rows")
    if hidden.shape[0] == 0:
        raise ValueError("linear_cross_entropy: no target rows (every label is ignored)")
    if vocab_chunk < 1:
        raise ValueError(f"linear_cross_entropy: vocab_chunk must be positive, got {vocab_chunk}")
    if not skip_below >= 0:
        raise ValueError(f"linear_cross_entropy: skip_below must be >= 0, got {skip_below}")
    if torch.is_grad_enabled() and (hidden.requires_grad or weight.requires_grad):
        return _LinearCrossEntropy.apply(hidden, weight, targets, compute_dtype, int(vocab_chunk), float(skip_below))
    return -token_log_probs(hidden, weight, targets, compute_dtype=compute_dtype, vocab_chunk=vocab_chunk).mean()


@torch.no_grad()
def token_log_probs(
    hidden: torch.Tensor,
    weight: torch.Tensor,
    targets: torch.Tensor,
    *,
    compute_dtype: torch.dtype = torch.float32,
    vocab_chunk: int = 1024,
) -> torch.Tensor:
    """``(K,)`` fp32 log-probability of each target under ``log_softmax(hidden (K, H) @ weight (V, H).T)``, in tiles
    (no (K, V) logits held; no gradient)."""
    lse, target_logit = _log_normaliser(hidden.to(compute_dtype), weight.to(compute_dtype), targets, int(vocab_chunk))
    return target_logit - lse
