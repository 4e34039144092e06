"""``attention_pool``: one learned query per slot pools the tokens (masked softmax), a linear layer per slot classifies.

With ``task_aligned`` and a bridge that says which task each token serves (``BridgeOutput.token_task``,
the MoRo-Former), slot s pools only the tokens of its own task (``terrain`` from the terrain task's
tokens, ...), so the loss reaches the task queries that should carry it instead of being met by global
features from another task's tokens. Without ``token_task`` every slot pools every token.

With ``positions`` the head adds an embedding of each token's place (Fourier features of its grid cell and
its modality, ``SceneFeatures.token_positions``) before pooling, so a slot can depend on where something is
(the obstacle's direction and distance, the free space's side): encoder tokens of a CNN carry what they see
but not where (translation equivariance), and a pooled average of them cannot say left from right.

With ``llm_tokens`` (not in the paper) the head also writes what it read as one token per slot for the LLM
(:meth:`value_tokens`, ``WildDrive.with_slot_tokens`` appends them after the bridge's tokens): its softmax over the
slot's values weighs a learned embedding of each value (``hard_tokens``: its argmax value's embedding), so the LLM
finds every slot's answer in one place instead of learning to read it out of the bridge tokens, which a randomly
initialised LLM does slowly. With ``token_teacher_forcing`` p, a training sample's token of a slot is the true
value's embedding with probability p, so the LLM learns to put the token into words from the start and not to
discount a head that is still learning. The tiny default writes them from the head on the encoder tokens
(``scene_slot_head``, with positions; hard tokens, p = 1; after a 12-epoch encoder warm-up, the encoders fixed after
it): seeds 0 / 1 / 2 give 72.5 / 73.6 / 73.8 % mean slot accuracy (71.1 / 65.9 / 67.4 % after 6 warm-up epochs with the
encoders training on), the recipe before the slot tokens 65.6 / 58.5 / 59.2 % (docs/tiny-recipe.md); the soft tokens of the head on
the bridge tokens (``slot_head.llm_tokens=true``, p = 0) gave 58.8 % with seed 0.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import torch
from torch import nn
from torch.nn import functional as F

from wild_drive.batch import SLOTS, TASKS
from wild_drive.models.bridges.layers import fourier_features, fourier_frequencies
from wild_drive.models.heads.base import SlotHead
from wild_drive.registry import register


@register("slot_head", "attention_pool")
class AttentionPoolSlotHead(SlotHead):
    def __init__(self, *, in_dim: int, vocab: Mapping[str, Sequence[str]] | None = None, task_aligned: bool = False,
                 positions: bool = False, frequencies: int = 6, llm_tokens: bool = False, hard_tokens: bool = False,
                 token_teacher_forcing: float = 0.0, token_dim: int | None = None) -> None:
        super().__init__()
        from wild_drive.build.qa import default_spec

        spec = default_spec()
        if vocab is None:
            vocab = spec.vocab
        missing = [slot for slot in SLOTS if slot not in vocab]
        if missing:
            raise ValueError(f"attention_pool: the vocabulary has no entry for slots {missing}")
        self.vocab = {slot: tuple(vocab[slot]) for slot in SLOTS}
        self.norm = nn.LayerNorm(in_dim)
        self.queries = nn.Parameter(torch.randn(len(SLOTS), in_dim) * in_dim ** -0.5)  # (S, C)
        self.classifiers = nn.ModuleList(nn.Linear(in_dim, len(self.vocab[slot])) for slot in SLOTS)
        self.task_aligned = bool(task_aligned)
        slot_task = [next(TASKS.index(t) for t in TASKS if slot in spec.task_slots(t)) for slot in SLOTS]
        self.register_buffer("slot_task", torch.tensor(slot_task), persistent=False)  # (S,) task of each slot
        self.position = None
        if positions:
            self.register_buffer("freqs", fourier_frequencies(frequencies), persistent=False)
            self.position = nn.Linear(4 * frequencies + 1, in_dim)  # Fourier features of (row, col) + modality
        self.sizes = [len(self.vocab[slot]) for slot in SLOTS]
        self.value_embeddings = None
        if llm_tokens:  # (V_all, d_llm): every slot's values in SLOTS order, at the LLM's embedding scale
            self.value_embeddings = nn.Parameter(torch.randn(sum(self.sizes), token_dim or in_dim) * 0.02)
        if not 0.0 <= token_teacher_forcing <= 1.0:
            raise ValueError(f"attention_pool: token_teacher_forcing={token_teacher_forcing} is a probability, in [0, 1]")
        if (hard_tokens or token_teacher_forcing) and not llm_tokens:
            raise ValueError("attention_pool: hard_tokens and token_teacher_forcing shape the LLM's slot tokens: set llm_tokens=true")
        self.hard_tokens = bool(hard_tokens)
        self.token_teacher_forcing = float(token_teacher_forcing)

    @property
    def feeds_llm(self) -> bool:
        return self.value_embeddings is not None

    def value_tokens(self, logits: Sequence[torch.Tensor], targets: torch.Tensor | None = None) -> torch.Tensor:
        """S x ``(B, |vocab_s|)`` logits -> ``(B, S, C)``: per slot, the value embeddings weighted by the head's
        softmax (``hard_tokens``: its argmax, one value's embedding). ``targets (B, S)`` (the true values' indices,
        training only) replace each (sample, slot)'s weights by the true value with probability
        ``token_teacher_forcing``."""
        if self.value_embeddings is None:
            raise RuntimeError("attention_pool: value_tokens needs a head built with llm_tokens=true")
        tables = self.value_embeddings.split(self.sizes)  # S x (|vocab_s|, C)
        tokens = []
        for z, table in zip(logits, tables):
            weights = F.one_hot(z.argmax(-1), z.shape[-1]) if self.hard_tokens else z.softmax(-1)  # (B, |vocab_s|)
            tokens.append(weights.to(table.dtype) @ table)  # (B, C)
        tokens = torch.stack(tokens, dim=1)  # (B, S, C)
        if targets is None or self.token_teacher_forcing == 0:
            return tokens
        forced = torch.rand(targets.shape, device=targets.device) < self.token_teacher_forcing  # (B, S)
        return torch.where(forced[..., None], self.true_tokens(targets).to(tokens.dtype), tokens)

    def true_tokens(self, targets: torch.Tensor) -> torch.Tensor:
        """``targets (B, S)`` value indices -> ``(B, S, C)`` those values' embeddings (what teacher forcing writes)."""
        tables = self.value_embeddings.split(self.sizes)  # S x (|vocab_s|, C)
        return torch.stack([table[targets[:, s]] for s, table in enumerate(tables)], dim=1)

    def forward(self, tokens: torch.Tensor, mask: torch.Tensor, token_task: torch.Tensor | None = None,
                positions: torch.Tensor | None = None) -> list[torch.Tensor]:
        x = self.norm(tokens)  # (B, N, C)
        if self.position is not None:
            if positions is None:
                raise ValueError("attention_pool: built with positions=true but called without token positions")
            places = torch.cat((fourier_features(positions[:, :2], self.freqs), positions[:, 2:]), dim=1)  # (N, 4F + 1)
            x = x + self.position(places.to(x.dtype))[None]
        scores = torch.einsum("bnc,sc->bsn", x, self.queries.to(x.dtype))  # (B, S, N)
        allowed = mask.bool()[:, None]  # (B, 1, N)
        if self.task_aligned and token_task is not None:
            allowed = allowed & (token_task.to(self.slot_task.device)[None, None] == self.slot_task[None, :, None])  # (B, S, N)
        scores = scores.masked_fill(~allowed, float("-inf"))
        weights = scores.softmax(-1).nan_to_num(0.0)  # a sample without valid tokens pools nothing
        return self.classify(weights, x, tokens)

    def classify(self, weights: torch.Tensor, normed: torch.Tensor, tokens: torch.Tensor) -> list[torch.Tensor]:
        """Per-slot logits from the pooling weights (B, S, N), the normalised (B, N, C) and the given tokens."""
        pooled = torch.einsum("bsn,bnc->bsc", weights, normed)  # (B, S, C)
        return [head(pooled[:, i]) for i, head in enumerate(self.classifiers)]  # S x (B, |vocab_s|)
