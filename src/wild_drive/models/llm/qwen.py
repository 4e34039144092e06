"""A Qwen2 causal LM behind the ``llm`` contract: prompt layout, planning token, loss, greedy decoding.

The registered backbones (``qwen_models.py``) only differ in how they obtain the Hugging Face model
and tokenizer; everything that touches sequences lives here.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence
from typing import Any

import torch
from torch import nn

from wild_drive.models.llm.base import LLMBackbone, LLMOutput
from wild_drive.models.llm.head_loss import linear_cross_entropy, resolve_head_dtype, token_log_probs
from wild_drive.models.llm.lora import apply_lora
from wild_drive.models.llm.prompt import (
    DEFAULT_INSTRUCTION,
    DEFAULT_SYSTEM_PROMPT,
    END_OF_TURN,
    PLAN_TOKEN,
    PROMPT_LAYOUTS,
    prompt_token_ids,
    question_list,
)
from wild_drive.models.llm.splice import BRIDGE_POSITIONS, build_layout, label_positions, splice
from wild_drive.models.llm.trimmed_vocab import VOCABS, TokenRows, trim_embeddings, trimmed_token_ids

log = logging.getLogger(__name__)


class QwenBackbone(LLMBackbone):
    """Wraps ``model`` (``Qwen2ForCausalLM``) and its ``tokenizer``; adds ``<|plan|>`` and optional LoRA.

    ``lora``: ``None`` trains every weight; a mapping (``r``, ``alpha``, ``dropout``,
    ``target_modules``) freezes the model and trains LoRA adapters. ``head_dtype`` is the matmul dtype of
    the LM head in the text loss (``auto``: bf16 where the hardware has it; ``float32``: exact); ``head_skip_below`` > 0
    gives the answer tokens whose loss is already below it no gradient, and saves their part of the head's second
    pass (``linear_cross_entropy``; 0: every token's exact gradient). The planning token's input
    embedding is a separate parameter (``plan_embedding``), trainable in both cases, so LoRA runs
    never need the whole (vocabulary x hidden) embedding matrix to be trainable.

    ``vocab``: ``full`` keeps every row of the embedding / LM head; ``trimmed`` keeps only the rows of the ids the
    prompt, the OR-C2P answers and the special tokens can produce (``trimmed_vocab.py``), for a model trained from
    scratch. The ids in and out stay Qwen2.5's either way; :meth:`vocab_rows` / :meth:`vocab_ids` map them to rows.

    ``prompt_layout`` (``prompt.py``): ``paper`` puts the bridge tokens between the instruction and the questions;
    ``text_first`` puts every text token of the prompt before them, so :meth:`text_prefix_cache` holds the whole text
    prompt and a frame's prefill is its bridge tokens and the assistant turn's header.
    """

    def __init__(
        self,
        *,
        model: Any,
        tokenizer: Any,
        pretrained: bool,
        lora: Mapping[str, Any] | None = None,
        questions: Sequence[str] | Mapping[str, str] | None = None,
        system_prompt: str | None = None,
        instruction: str | None = None,
        padding_side: str = "right",
        gradient_checkpointing: bool = False,
        head_dtype: str = "auto",
        head_skip_below: float = 0.0,
        bridge_positions: str = "attended",
        vocab: str = "full",
        prompt_layout: str = "paper",
    ) -> None:
        super().__init__()
        if bridge_positions not in BRIDGE_POSITIONS:
            raise ValueError(f"llm.bridge_positions must be one of {BRIDGE_POSITIONS}, got {bridge_positions!r}")
        self.bridge_positions = bridge_positions
        if prompt_layout not in PROMPT_LAYOUTS:
            raise ValueError(f"llm.prompt_layout must be one of {PROMPT_LAYOUTS}, got {prompt_layout!r}")
        self.prompt_layout = prompt_layout
        self._text_prefix: tuple[tuple, list[tuple[torch.Tensor, torch.Tensor]]] | None = None
        if vocab not in VOCABS:
            raise ValueError(f"llm.vocab must be one of {VOCABS}, got {vocab!r}")
        resolve_head_dtype(head_dtype, torch.device("cpu"))  # an unknown name fails here, not at the first step
        if not head_skip_below >= 0:
            raise ValueError(f"llm.head_skip_below must be >= 0, got {head_skip_below}")
        self.head_dtype = head_dtype
        self.head_skip_below = float(head_skip_below)
        self.tokenizer = tokenizer
        self.pretrained = bool(pretrained)
        self.padding_side = padding_side
        tokenizer.add_special_tokens({"additional_special_tokens": [PLAN_TOKEN]})
        self.plan_token_id = int(tokenizer.convert_tokens_to_ids(PLAN_TOKEN))
        self.end_token_id = int(tokenizer.convert_tokens_to_ids(END_OF_TURN))
        self.pad_token_id = int(tokenizer.pad_token_id if tokenizer.pad_token_id is not None else self.end_token_id)
        if model.get_input_embeddings().num_embeddings <= self.plan_token_id:
            model.resize_token_embeddings(len(tokenizer), mean_resizing=True)
        self.hidden_size = int(model.config.hidden_size)
        embeddings = model.get_input_embeddings().weight.detach()
        # The mean embedding: a start inside the distribution of real tokens.
        self.plan_embedding = nn.Parameter(embeddings[: self.plan_token_id].float().mean(dim=0).clone())
        self.questions = question_list(questions)
        self.system_prompt = system_prompt if system_prompt is not None else DEFAULT_SYSTEM_PROMPT
        self.instruction = instruction if instruction is not None else DEFAULT_INSTRUCTION
        self.prompt_before, self.prompt_after = prompt_token_ids(
            tokenizer,
            system_prompt=self.system_prompt,
            instruction=self.instruction,
            questions=self.questions,
            layout=prompt_layout,
        )
        self.vocab = vocab
        self.token_rows: TokenRows | None = None
        if vocab == "trimmed":
            self.token_rows = TokenRows(
                trimmed_token_ids(
                    tokenizer, end_token_id=self.end_token_id, prompt_ids=self.prompt_before + self.prompt_after
                ),
                tokenizer,
            )
            trim_embeddings(model, self.token_rows)
        if gradient_checkpointing:
            model.gradient_checkpointing_enable()
        self.model = apply_lora(model, lora) if lora is not None else model
        if self.causal_lm.lm_head.bias is not None:
            raise ValueError("QwenBackbone: the LM head has a bias, which linear_cross_entropy does not take")

    # -- pieces of the Hugging Face model ---------------------------------------------------------
    @property
    def causal_lm(self) -> Any:
        """The ``Qwen2ForCausalLM`` (inside the peft wrapper when LoRA is on)."""
        return self.model.get_base_model() if hasattr(self.model, "get_base_model") else self.model

    def num_parameters(self) -> int:
        return sum(p.numel() for p in self.parameters())

    def vocab_rows(self, token_ids: torch.Tensor) -> torch.Tensor:
        """Qwen2.5 ids (any shape) -> rows of the embedding / LM head (the same ids unless ``vocab=trimmed``)."""
        return token_ids if self.token_rows is None else self.token_rows.rows(token_ids)

    def vocab_ids(self, rows: torch.Tensor) -> torch.Tensor:
        """Rows of the embedding / LM head (any shape) -> Qwen2.5 ids."""
        return rows if self.token_rows is None else self.token_rows.ids(rows)

    def encode(self, texts: Sequence[str]) -> list[list[int]]:
        """Each text's ids (no special tokens added); with ``vocab=trimmed`` a text with a token outside the kept ids
        is refused, naming it."""
        encoded = self.tokenizer(list(texts), add_special_tokens=False)["input_ids"] if texts else []
        if self.token_rows is not None:
            for text, ids in zip(texts, encoded):
                self.token_rows.check_text(text, ids)
        return encoded

    def embed(self, input_ids: torch.Tensor) -> torch.Tensor:
        """(B, L) ids -> (B, L, hidden) input embeddings, ``plan_embedding`` at the planning token."""
        embeds = self.causal_lm.get_input_embeddings()(self.vocab_rows(input_ids))
        plan = self.plan_embedding.to(embeds.dtype).expand_as(embeds)
        return torch.where((input_ids == self.plan_token_id)[..., None], plan, embeds)

    def _decode(self, embeds: torch.Tensor, mask: torch.Tensor, positions: torch.Tensor, cache: Any = None) -> Any:
        return self.causal_lm.model(
            inputs_embeds=embeds,
            attention_mask=mask,
            position_ids=positions,
            cache=cache,
            use_cache=cache is not None,
        )

    @torch.no_grad()
    def text_prefix_cache(self, device: torch.device, dtype: torch.dtype) -> list[tuple[torch.Tensor, torch.Tensor]]:
        """Per layer (keys, values) ``(1, kv_heads, P, head_dim)`` of ``prompt_before``, the text every sample starts
        with (with ``prompt_layout=text_first`` the whole text prompt). Kept on the model and shared by every decoder
        and batch; computed again when the weights change (an optimiser step, a quantised copy of a module) or the
        device, dtype or autocast does."""
        from transformers import DynamicCache

        base = self.causal_lm.model
        layers = base.layers
        autocast = torch.get_autocast_dtype(device.type) if torch.is_autocast_enabled(device.type) else None
        key = (
            id(layers[0].self_attn.q_proj),
            id(layers[-1].mlp.down_proj),
            sum(p._version for p in base.parameters()),  # in-place updates (optimiser steps) bump the versions
            device,
            dtype,
            autocast,
            tuple(self.prompt_before),
        )
        if self._text_prefix is None or self._text_prefix[0] != key:
            cache = DynamicCache()
            ids = torch.tensor([self.prompt_before], device=device)  # (1, P)
            self._decode(
                self.embed(ids).to(dtype),
                torch.ones_like(ids, dtype=torch.bool),
                torch.arange(ids.shape[1], device=device)[None],
                cache,
            )
            self._text_prefix = (key, [(layer.keys, layer.values) for layer in cache.layers])
        return self._text_prefix[1]

    def _answer_ids(self, answers: Sequence[str]) -> list[list[int]]:
        encoded = self.encode(answers)
        return [ids + [self.end_token_id] for ids in encoded]

    def _prefix_parts(self, prefix_embeds: torch.Tensor, prefix_mask: torch.Tensor) -> tuple[list, list]:
        if prefix_embeds.dim() != 3 or prefix_embeds.shape[-1] != self.hidden_size:
            raise ValueError(f"prefix_embeds must be (B, N, {self.hidden_size}), got {tuple(prefix_embeds.shape)}")
        if prefix_mask.shape != prefix_embeds.shape[:2]:
            raise ValueError(
                f"prefix_mask {tuple(prefix_mask.shape)} does not match prefix_embeds {tuple(prefix_embeds.shape[:2])}"
            )
        batch = prefix_embeds.shape[0]
        return [self.prompt_before] * batch, [self.prompt_after] * batch

    # -- the contract -----------------------------------------------------------------------------
    def forward(self, prefix_embeds: torch.Tensor, prefix_mask: torch.Tensor, answers: Sequence[str]) -> LLMOutput:
        hidden, layout, (rows, cols, targets) = self._teacher_forced(
            prefix_embeds, prefix_mask, self._answer_ids(answers), plan=True
        )
        # The head only where a target exists, in vocabulary tiles (head_loss.py): the (vocabulary x hidden)
        # head is most of the cost.
        loss = linear_cross_entropy(
            hidden[rows, cols],
            self.causal_lm.lm_head.weight,
            self.vocab_rows(targets),  # (K, hidden), (V, hidden)
            compute_dtype=resolve_head_dtype(self.head_dtype, hidden.device),
            skip_below=self.head_skip_below,
        )
        batch_index = torch.arange(hidden.shape[0], device=hidden.device)
        plan_state = hidden[batch_index, layout.plan_index.to(hidden.device)]  # (B, hidden)
        return LLMOutput(loss=loss, plan_state=plan_state)

    @torch.no_grad()
    def text_log_likelihood(
        self,
        prefix_embeds: torch.Tensor,
        prefix_mask: torch.Tensor,
        texts: Sequence[str],
        *,
        end: bool = False,
        given: str | Sequence[str] = "",
    ) -> torch.Tensor:
        """(B,) fp32 summed log-probability of each answer text (teacher-forced, exact fp32 head), after the prompt
        and the bridge tokens; ``end``: with the end-of-turn token that closes an answer. Scoring candidate
        answers with it reads what the LLM believes without decoding (``benchmarks/diagnostics/caption_reading.py``).

        ``given``: answer text that comes before each text (one for all rows, or one per row), read teacher-forced
        and not scored: ``log p(text | prompt, tokens, given)``. Its tokens are encoded apart from the text's, so
        start each text at a word boundary (e.g. with the separating space)."""
        if not isinstance(given, str) and len(given) != len(texts):
            raise ValueError(f"text_log_likelihood: {len(given)} given texts for {len(texts)} texts")
        ids = self.encode(texts)
        ids = [row + [self.end_token_id] for row in ids] if end else ids
        if not all(ids):
            raise ValueError("text_log_likelihood: an empty text has nothing to score")
        if isinstance(given, str):  # one given text for every row: encoded once
            context = (self.encode([given]) if given else [[]]) * len(ids)
        else:
            context = [self.encode([text])[0] if text else [] for text in given]
        hidden, _, (rows, cols, targets) = self._teacher_forced(
            prefix_embeds, prefix_mask, [c + row for c, row in zip(context, ids)], plan=False
        )
        # label_positions lists each row's targets in order: the first len(context[row]) of them are the given text
        counts = torch.bincount(rows, minlength=len(ids))  # (B,)
        ordinal = torch.arange(rows.numel(), device=rows.device) - (counts.cumsum(0) - counts)[rows]  # (K,)
        scored = ordinal >= torch.tensor([len(c) for c in context], device=rows.device)[rows]
        rows, cols, targets = rows[scored], cols[scored], targets[scored]
        log_probs = token_log_probs(hidden[rows, cols], self.causal_lm.lm_head.weight, self.vocab_rows(targets))  # (K,)
        return torch.zeros(hidden.shape[0], device=hidden.device).index_add_(0, rows, log_probs)

    def _teacher_forced(
        self, prefix_embeds: torch.Tensor, prefix_mask: torch.Tensor, answer_ids: list[list[int]], *, plan: bool
    ):
        """Prompt + bridge tokens + answer ids (+ ``<|plan|>``) through the decoder: the (B, L, hidden) last hidden
        states, the layout and, on the device, the (rows, source columns, target ids) of the answer tokens."""
        before, after = self._prefix_parts(prefix_embeds, prefix_mask)
        if len(answer_ids) != prefix_embeds.shape[0]:
            raise ValueError(f"{len(answer_ids)} answers for a batch of {prefix_embeds.shape[0]}")
        device = prefix_embeds.device
        layout = build_layout(
            before=before,
            after=after,
            prefix_mask=prefix_mask,
            answers=answer_ids,
            plan_id=self.plan_token_id if plan else None,
            pad_id=self.pad_token_id,
            padding_side=self.padding_side,
            bridge_positions=self.bridge_positions,
        )
        input_ids = layout.input_ids.to(device)
        embeds = splice(self.embed(input_ids), prefix_embeds, layout.prefix_positions)  # (B, L, hidden)
        hidden = self._decode(
            embeds, layout.attention_mask.to(device), layout.position_ids.to(device)
        ).last_hidden_state
        targets = tuple(t.to(device) for t in label_positions(layout.labels))
        return hidden, layout, targets

    @torch.no_grad()
    def generate(
        self,
        prefix_embeds: torch.Tensor,
        prefix_mask: torch.Tensor,
        max_new_tokens: int = 64,
        padding_side: str = "left",
    ) -> tuple[list[str], torch.Tensor]:
        """Greedy answers (KV cache) and ``s`` read after feeding ``<|plan|>``: (texts, (B, hidden))."""
        before, after = self._prefix_parts(prefix_embeds, prefix_mask)
        device = prefix_embeds.device
        layout = build_layout(
            before=before,
            after=after,
            prefix_mask=prefix_mask,
            pad_id=self.pad_token_id,
            padding_side=padding_side,
            bridge_positions=self.bridge_positions,
        )
        from transformers import DynamicCache

        cache = DynamicCache()
        mask = layout.attention_mask.to(device)
        embeds = splice(self.embed(layout.input_ids.to(device)), prefix_embeds, layout.prefix_positions)
        out = self._decode(embeds, mask, layout.position_ids.to(device), cache)
        batch_index = torch.arange(mask.shape[0], device=device)
        last = out.last_hidden_state[batch_index, layout.last_index.to(device)]  # (B, hidden)
        next_position = layout.position_ids.to(device)[batch_index, layout.last_index.to(device)] + 1  # (B,)
        finished = torch.zeros(mask.shape[0], dtype=torch.bool, device=device)
        generated = []

        def step(tokens: torch.Tensor, visible: torch.Tensor) -> torch.Tensor:
            nonlocal mask, next_position
            mask = torch.cat([mask, visible[:, None]], dim=1)
            out = self._decode(self.embed(tokens[:, None]), mask, next_position[:, None], cache)
            next_position = next_position + visible.long()
            return out.last_hidden_state[:, 0]  # (B, hidden)

        for _ in range(max_new_tokens):
            token = self.vocab_ids(self.causal_lm.lm_head(last).argmax(dim=-1))  # (B,) Qwen2.5 ids
            alive = ~finished
            token = torch.where(alive, token, torch.full_like(token, self.pad_token_id))
            generated.append(token)
            finished = finished | (token == self.end_token_id)
            last = step(token, alive)  # rows that finished earlier feed an invisible pad
            if bool(finished.all()):
                break
        if not bool(finished.all()):  # close the turn as in training: answer <|im_end|> <|plan|>
            closing = torch.full_like(finished, self.end_token_id, dtype=torch.long)
            step(torch.where(finished, self.pad_token_id, closing), ~finished)
        plan_state = step(torch.full_like(finished, self.plan_token_id, dtype=torch.long), torch.ones_like(finished))
        texts = self._texts(
            torch.stack(generated, dim=1) if generated else torch.empty(mask.shape[0], 0, dtype=torch.long)
        )
        return texts, plan_state

    def _texts(self, tokens: torch.Tensor) -> list[str]:
        """(B, T) generated ids -> strings, cut at the first ``<|im_end|>``."""
        texts = []
        for row in tokens.tolist():
            if self.end_token_id in row:
                row = row[: row.index(self.end_token_id)]
            texts.append(self.tokenizer.decode(row, skip_special_tokens=True))
        return texts

    def save_pretrained(self, directory: str) -> None:
        """The Hugging Face model (LoRA merged into a copy if on) and the tokenizer, for ``from_pretrained``."""
        if self.token_rows is not None:
            raise ValueError(
                "save_pretrained: with llm.vocab=trimmed the model's rows are not the tokenizer's ids, so "
                "a Hugging Face snapshot of it would decode to other text; export a llm.vocab=full model"
            )
        model = self.model
        if hasattr(model, "merge_and_unload"):
            import copy

            model = copy.deepcopy(model).merge_and_unload()
        model.save_pretrained(directory)
        self.tokenizer.save_pretrained(directory)
