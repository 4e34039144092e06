"""Structured decoding of the caption: our trie (``models/llm/structured.py``) against the libraries' logits masks.

    PYTHONPATH=src .venv/bin/python benchmarks/bench_constrained_decoding.py [--frames 8] [--repeats 3]
        [--ckpt CKPT --data-dir DIR | --shape tiny|0_5b] [--decoders NAME ...]

Needs the optional extra ``grammars`` (xgrammar, llguidance).

On the same frames, greedy, the same model and prompt:
- ``trie``: :class:`~wild_drive.models.llm.structured.StructuredDecoder` (forced runs fed together, a forward pass
  per decision, logits of the allowed tokens only);
- each library grammar (below, generated from the trie's :class:`CaptionGrammar`: xgrammar on the text,
  llguidance on the text, llguidance on the trie's tokens) as a logits mask: a forward pass per token, the full LM
  head, the library's bitmask applied, argmax; ``+ff``: the library's own forced tokens (jump-forward) fed together
  with the chosen one; ``+ff+rows``: also only the head rows of the ids the bitmask allows (the trie's way).

Per decoder it prints seconds per sample (best of ``--repeats``), forward passes, how many answers are the trie's
token for token (and as text, and how many parse as a caption), and the per-token cost of the constraint: the
library's bitmask fill + apply and its consume / jump-forward, against the trie's ``options`` / ``advance`` and its
choice over the allowed head rows. Structured decoding itself keeps the trie (why: ``docs/inference.md``).

The grammars' two levels: ``text`` (:func:`caption_ebnf` for xgrammar, :func:`caption_lark` with ``tokens=False``):
the caption's characters, so the mask allows every tokenisation of that text (``" f" "ront"`` as well as
``" front"``), not only the one training used; ``tokens`` (:func:`caption_lark` with ``tokens=True``, llguidance's
``<[id]>`` token literals): each literal and value as the token ids the trie holds, the trie's language exactly
(xgrammar's grammar has no token literals). The end-of-turn token closes both (a token literal for llguidance,
xgrammar's stop token).

Without ``--ckpt``: a random LLM (``--shape``; ``tiny`` is the conf's ``qwen2_tiny`` with large layer weights, so
answers depend on the prefix) and random prefixes.
"""

from __future__ import annotations

import argparse
import json
import time
from collections import defaultdict
from dataclasses import dataclass, field
from typing import Any

import torch

from wild_drive.build.qa import QAError, parse_caption, render_caption
from wild_drive.models.llm.caption_grammar import CaptionGrammar
from wild_drive.models.llm.structured import StructuredDecoder, _Rows


# ---------------------------------------------------------------- the caption grammar for the libraries
def _token_run(ids: list[int] | tuple[int, ...]) -> str:
    return "".join(f"<[{int(i)}]>" for i in ids)


def _rules(grammar: CaptionGrammar, *, tokens: bool) -> tuple[list[str], list[tuple[str, list[str]]]]:
    """The start rule's items (literals and slot rule names, in caption order) and each slot rule's alternatives."""
    if tokens:
        literals = [_token_run(ids) for ids in grammar.literals]  # the last one ends in the end-of-turn token
        values = [sorted(_token_run(path) for path in trie.ends) for trie in grammar.tries]
    else:
        literals = [json.dumps(text) for text in grammar.literal_text]
        values = [
            [json.dumps(grammar.spell(i, v)) for v in grammar.spec.vocab[slot]] for i, slot in enumerate(grammar.slots)
        ]
    items = [item for i, slot in enumerate(grammar.slots) for item in (literals[i], slot)] + [literals[-1]]
    return items, list(zip(grammar.slots, values))


def caption_lark(grammar: CaptionGrammar, *, tokens: bool, end_token_id: int) -> str:
    """llguidance's Lark text of the caption, then ``<|im_end|>`` (as ``<[end_token_id]>``); ``tokens``: every
    literal and value as its token ids (the trie's language exactly), else as text."""
    items, slots = _rules(grammar, tokens=tokens)
    if not tokens:
        items = items + [_token_run([end_token_id])]
    return "\n".join([f"start: {' '.join(items)}"] + [f"{name}: {' | '.join(alts)}" for name, alts in slots]) + "\n"


def caption_ebnf(grammar: CaptionGrammar) -> str:
    """xgrammar's EBNF text of the caption (text level; the end-of-turn token is the matcher's stop token)."""
    items, slots = _rules(grammar, tokens=False)
    return (
        "\n".join([f"root ::= {' '.join(items)}"] + [f"{name} ::= {' | '.join(alts)}" for name, alts in slots]) + "\n"
    )


class LibraryMask:
    """One library's compiled caption grammar; :meth:`matcher` gives a fresh per-answer matcher with ``fill(bitmask,
    row)`` (the allowed next tokens into an int32 bitmask row), ``consume(token) -> bool`` (False: not allowed),
    ``forced() -> list[int]`` (the library's jump-forward tokens) and ``finished() -> bool``."""

    name = "library"

    def matcher(self) -> Any:
        raise NotImplementedError


class LLGuidanceMask(LibraryMask):
    """llguidance on the caption's Lark text (``tokens``: the token-level grammar, else the text-level one);
    ``vocab_size``: the LM head's rows (at least the tokenizer's ids), the bitmask's width."""

    def __init__(
        self, grammar: CaptionGrammar, tokenizer: Any, end_token_id: int, *, tokens: bool, vocab_size: int
    ) -> None:
        import llguidance
        import llguidance.hf

        self.name = f"llguidance-{'tokens' if tokens else 'text'}"
        self._tokenizer = llguidance.hf.from_tokenizer(tokenizer, n_vocab=vocab_size)
        self._grammar = llguidance.LLMatcher.grammar_from_lark(
            caption_lark(grammar, tokens=tokens, end_token_id=end_token_id)
        )
        self.matcher()  # a grammar the library refuses fails here, with its message

    def matcher(self) -> "_LLGuidanceMatcher":
        return _LLGuidanceMatcher(self._tokenizer, self._grammar)


class _LLGuidanceMatcher:
    def __init__(self, tokenizer: Any, grammar: str) -> None:
        import llguidance
        import llguidance.torch

        self._fill = llguidance.torch.fill_next_token_bitmask
        self.inner = llguidance.LLMatcher(tokenizer, grammar)
        if self.inner.is_error():
            raise ValueError(f"llguidance refused the caption grammar: {self.inner.get_error()}")

    def fill(self, bitmask: Any, row: int = 0) -> None:
        self._fill(self.inner, bitmask, row)

    def consume(self, token: int) -> bool:
        return bool(self.inner.consume_token(int(token))) and not self.inner.is_error()

    def forced(self) -> list[int]:
        return list(self.inner.compute_ff_tokens())

    def finished(self) -> bool:
        return bool(self.inner.is_stopped())


class XGrammarMask(LibraryMask):
    """xgrammar on the caption's EBNF (text level), ``end_token_id`` its only stop token; ``vocab_size``: the LM
    head's rows (at least the tokenizer's ids)."""

    name = "xgrammar-text"

    def __init__(self, grammar: CaptionGrammar, tokenizer: Any, end_token_id: int, *, vocab_size: int) -> None:
        import xgrammar

        info = xgrammar.TokenizerInfo.from_huggingface(tokenizer, vocab_size=vocab_size, stop_token_ids=[end_token_id])
        self._compiled = xgrammar.GrammarCompiler(info).compile_grammar(caption_ebnf(grammar))
        self._end = int(end_token_id)

    def matcher(self) -> "_XGrammarMatcher":
        return _XGrammarMatcher(self._compiled, self._end)


class _XGrammarMatcher:
    def __init__(self, compiled: Any, end_token_id: int) -> None:
        import xgrammar

        self.inner = xgrammar.GrammarMatcher(compiled, override_stop_tokens=[end_token_id])

    def fill(self, bitmask: Any, row: int = 0) -> None:
        self.inner.fill_next_token_bitmask(bitmask, row)

    def consume(self, token: int) -> bool:
        return bool(self.inner.accept_token(int(token)))

    def forced(self) -> list[int]:
        return list(self.inner.find_jump_forward_tokens())

    def finished(self) -> bool:
        return bool(self.inner.is_terminated())


def library_masks(grammar: CaptionGrammar, tokenizer: Any, end_token_id: int, *, vocab_size: int) -> list[LibraryMask]:
    """The three library grammars of the caption: xgrammar (text), llguidance (text), llguidance (tokens)."""
    return [
        XGrammarMask(grammar, tokenizer, end_token_id, vocab_size=vocab_size),
        LLGuidanceMask(grammar, tokenizer, end_token_id, tokens=False, vocab_size=vocab_size),
        LLGuidanceMask(grammar, tokenizer, end_token_id, tokens=True, vocab_size=vocab_size),
    ]


# ---------------------------------------------------------------- the decoders
@dataclass
class Answer:
    tokens: list[int]  # the answer's ids, end-of-turn included
    passes: int
    seconds: float = 0.0
    timers: dict[str, float] = field(default_factory=dict)  # seconds in the constraint's parts
    steps: int = 0  # tokens chosen by the model (the library's sampled tokens; the trie's decisions)


class TimedGrammar:
    """A :class:`CaptionGrammar` whose ``options`` / ``advance`` calls add their seconds to ``timers``."""

    def __init__(self, grammar: CaptionGrammar, timers: dict[str, float]) -> None:
        self._grammar, self._timers = grammar, timers

    def __getattr__(self, name):
        return getattr(self._grammar, name)

    def options(self, state):
        start = time.perf_counter()
        out = self._grammar.options(state)
        self._timers["options"] += time.perf_counter() - start
        self._timers["decisions"] += 1
        return out

    def advance(self, state, token):
        start = time.perf_counter()
        out = self._grammar.advance(state, token)
        self._timers["advance"] += time.perf_counter() - start
        return out


class TimedTrieDecoder(StructuredDecoder):
    """The trie decoder, its grammar calls and its choice over the allowed head rows timed."""

    def __init__(self) -> None:
        super().__init__()
        self.timers: dict[str, float] = defaultdict(float)

    def grammar(self, llm):
        return TimedGrammar(super().grammar(llm), self.timers)

    def _choose(self, llm, hidden, options):
        start = time.perf_counter()
        out = super()._choose(llm, hidden, options)
        self.timers["choose"] += time.perf_counter() - start
        return out


def trie_decode(decoder: TimedTrieDecoder, llm, prefix: torch.Tensor, mask: torch.Tensor) -> Answer:
    decoder.timers.clear()
    start = time.perf_counter()
    out = decoder.decode(llm, prefix, mask)
    seconds = time.perf_counter() - start
    timers = dict(decoder.timers)
    tokens = decoder.grammar(llm).tokens(out.labels[0])
    return Answer(tokens, out.forward_passes, seconds, timers, int(timers.get("decisions", 0)))


def allowed_ids(bitmask: torch.Tensor, vocab: int) -> torch.Tensor:
    """The ids whose bit is set in row 0 of an int32 bitmask."""
    bits = (bitmask[0, :, None] >> torch.arange(32, dtype=torch.int32)) & 1  # (W, 32), bit j of word i: id 32 i + j
    return bits.flatten()[:vocab].nonzero().flatten()


def masked_decode(
    decoder: StructuredDecoder,
    library,
    llm,
    prefix: torch.Tensor,
    mask: torch.Tensor,
    *,
    jump_forward: bool,
    rows_only: bool = False,
) -> Answer:
    """One sample (``prefix`` (1, N, hidden)) under ``library``'s mask, a token at a time on the KV cache (the trie
    decoder's prefix cache and feed, so positions and masks are the same). ``rows_only``: the allowed ids read from
    the bitmask and only their head rows multiplied (as the trie decoder does), instead of the full head masked."""
    from transformers import DynamicCache

    start = time.perf_counter()
    timers: dict[str, float] = defaultdict(float)
    head = llm.causal_lm.get_output_embeddings().weight  # (V, hidden)
    vocab = head.shape[0]
    bitmask = torch.full((1, (vocab + 31) // 32), -1, dtype=torch.int32)
    import xgrammar  # lazy: an optional extra, and --help stays fast

    matcher = library.matcher()
    embed_dtype = head.dtype
    cache = DynamicCache()
    for index, (keys, values) in enumerate(decoder.prefix_cache(llm, prefix.device, embed_dtype)):
        cache.update(keys.contiguous(), values.contiguous(), index)
    before = len(llm.prompt_before)
    rows = _Rows(
        cache=cache,
        mask=torch.ones(1, before, dtype=torch.bool),
        slots=torch.zeros(1, before, dtype=torch.bool),
        states=[None],
        pending=[[llm.prompt_after[-1]]],
        values=[{}],
        plan_state=prefix.new_zeros(1, llm.hidden_size),
        done=[False],
        drafts=[None],
        checks=[[]],
        accepted=[0],
    )
    after = torch.tensor(llm.prompt_after[:-1])[None]  # (1, A - 1): the last prompt token is the first pending one
    lead = torch.cat((prefix.to(embed_dtype), llm.embed(after)), dim=1)
    lead_mask = torch.cat((mask.bool(), torch.ones_like(after, dtype=torch.bool)), dim=1)
    lead_slots = torch.zeros_like(lead_mask)
    if getattr(llm, "bridge_positions", "attended") == "slots":
        lead_slots[:, : mask.shape[1]] = ~mask.bool()
    answer: list[int] = []

    def forced() -> list[int]:
        if not jump_forward:
            return []
        tick = time.perf_counter()
        tokens = matcher.forced()
        for token in tokens:
            matcher.consume(token)
        timers["forced"] += time.perf_counter() - tick
        return tokens

    rows.pending[0] += forced()
    answer += rows.pending[0][1:]
    hidden, _ = decoder._feed(llm, rows, lead, lead_mask, lead_slots)
    passes, steps = 1, 0
    while not matcher.finished():
        state = hidden[:, -1].to(head.dtype)  # (1, hidden)
        ticks = [time.perf_counter()]
        if rows_only:
            matcher.fill(bitmask, 0)
            ticks.append(time.perf_counter())
            ids = allowed_ids(bitmask, vocab)  # (K,)
            token = int(ids[torch.nn.functional.linear(state, head[ids]).argmax(-1)])
            parts = ("fill", "rows")
        else:
            logits = torch.nn.functional.linear(state, head).float()  # (1, V)
            ticks.append(time.perf_counter())
            matcher.fill(bitmask, 0)
            ticks.append(time.perf_counter())
            xgrammar.apply_token_bitmask_inplace(logits, bitmask, vocab_size=vocab)
            token = int(logits.argmax(-1))
            parts = ("head", "fill", "apply")
        ticks.append(time.perf_counter())
        if not matcher.consume(token):
            raise RuntimeError(f"{library.name}: its own mask allowed token {token}, which it then refused")
        ticks.append(time.perf_counter())
        for part, begin, end in zip(parts + ("consume",), ticks, ticks[1:]):
            timers[part] += end - begin
        steps += 1
        rows.pending[0] = [token] + forced()
        answer += rows.pending[0]
        if matcher.finished():
            break
        hidden, _ = decoder._feed(llm, rows)
        passes += 1
    if answer[-1] != llm.end_token_id:
        raise RuntimeError(f"{library.name}: the answer stopped without the end-of-turn token")
    rows.pending[0].append(llm.plan_token_id)  # the planning token after <|im_end|>, as the trie decoder feeds it
    decoder._feed(llm, rows)
    return Answer(answer, passes + 1, time.perf_counter() - start, dict(timers), steps)


def is_caption(text: str) -> bool:
    try:
        return render_caption(parse_caption(text)) == text
    except QAError:
        return False


def random_llm(shape: str, cache_dir: str):
    """``tiny``: the conf's ``qwen2_tiny`` shape, random, its layers' matrices drawn large (N(0, 0.3)): at the
    default initialisation every prefix gives the same answer. ``0_5b``: Qwen2.5-0.5B's shape, random (float32)."""
    import warnings

    from wild_drive.models.llm.qwen_models import Qwen2_5_0_5B, Qwen2Tiny

    torch.manual_seed(0)
    if shape == "0_5b":
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the RANDOM WEIGHTS warning: wanted here
            return Qwen2_5_0_5B(init="random", dtype="float32", cache_dir=cache_dir, seed=0).eval()
    llm = Qwen2Tiny(cache_dir=cache_dir, seed=0).eval()
    with torch.no_grad():
        for weight in llm.causal_lm.model.layers.parameters():
            if weight.dim() == 2:
                weight.normal_(0.0, 0.3)
    return llm


def checkpoint_frames(ckpt: str, data_dir: str, count: int):
    """The checkpoint's LLM and ``count`` test frames' bridge tokens, one ``((1, N, hidden), (1, N))`` pair each."""
    from common import captioning_checkpoint

    module, data = captioning_checkpoint(ckpt, data_dir, "testing")
    model, frames = module.model, []
    with torch.no_grad():
        for batch in data.test_dataloader():
            bridged = model.bridge(model.encode(batch))
            frames += [(bridged.tokens[i : i + 1], bridged.mask[i : i + 1]) for i in range(bridged.tokens.shape[0])]
            if len(frames) >= count:
                break
    return model.llm, frames[:count]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--frames", type=int, default=8)
    parser.add_argument("--repeats", type=int, default=3, help="runs per frame and decoder; the best is kept")
    parser.add_argument("--prefix-tokens", type=int, default=32, help="bridge tokens per random frame")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--ckpt", help="a trained checkpoint with an LLM (else a random tiny LLM)")
    parser.add_argument("--data-dir", help="with --ckpt: the folder holding orc2p/ (its test split's frames)")
    parser.add_argument("--cache-dir", default=".cache", help="the Qwen2.5 tokenizer's cache (random LLM)")
    parser.add_argument("--shape", choices=("tiny", "0_5b"), default="tiny", help="the random LLM's shape")
    parser.add_argument("--decoders", nargs="*", help="only these decoders (names as printed; trie always runs)")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    if args.ckpt:
        if not args.data_dir:
            parser.error("--ckpt needs --data-dir")
        llm, frames = checkpoint_frames(args.ckpt, args.data_dir, args.frames)
    else:
        llm = random_llm(args.shape, args.cache_dir)
        generator = torch.Generator().manual_seed(1)
        frames = [
            (
                torch.randn(1, args.prefix_tokens, llm.hidden_size, generator=generator),
                torch.ones(1, args.prefix_tokens, dtype=torch.bool),
            )
            for _ in range(args.frames)
        ]
    if llm.token_rows is not None:
        raise SystemExit("this benchmark masks the full vocabulary: the LLM must have vocab=full")
    llm.eval()
    grammar = CaptionGrammar(llm.tokenizer, llm.end_token_id)
    vocab = llm.causal_lm.get_output_embeddings().weight.shape[0]
    tick = time.perf_counter()
    libraries = library_masks(grammar, llm.tokenizer, llm.end_token_id, vocab_size=vocab)
    print(f"library grammars built in {time.perf_counter() - tick:.2f} s (tokenizer tables, compile)")
    trie = TimedTrieDecoder()
    variants = {"": (False, False), "+ff": (True, False), "+ff+rows": (True, True)}  # (jump_forward, rows_only)
    decoders = [("trie", None, (False, False))] + [
        (lib.name + suffix, lib, variant)
        for lib in libraries
        for suffix, variant in variants.items()
        if not args.decoders or lib.name + suffix in args.decoders
    ]
    results: dict[str, list[Answer]] = {name: [] for name, _, _ in decoders}
    with torch.no_grad():
        for prefix, mask in frames:
            for name, library, (jump, rows_only) in decoders:
                runs = [
                    trie_decode(trie, llm, prefix, mask)
                    if library is None
                    else masked_decode(trie, library, llm, prefix, mask, jump_forward=jump, rows_only=rows_only)
                    for _ in range(args.repeats)
                ]
                results[name].append(min(runs, key=lambda a: a.seconds))
    print(
        f"{len(frames)} frames ({'checkpoint ' + args.ckpt if args.ckpt else 'random LLM of shape ' + args.shape}), batch 1, "
        f"greedy, {torch.get_num_threads()} thread(s), best of {args.repeats}; torch {torch.__version__}"
    )
    reference = results["trie"]
    texts = lambda answers: [llm.tokenizer.decode(a.tokens, skip_special_tokens=True) for a in answers]  # noqa: E731
    print(f"distinct trie answers: {len(set(texts(reference)))} of {len(reference)}")
    header = f"{'decoder':<27}{'ms/sample':>10}{'passes':>8}{'steps':>7}{'same tokens':>12}{'same text':>10}{'captions':>9}  constraint us/step"
    print(header)
    for name, _, _ in decoders:
        answers = results[name]
        seconds = sum(a.seconds for a in answers) / len(answers)
        same_tokens = sum(a.tokens == r.tokens for a, r in zip(answers, reference))
        same_text = sum(a == b for a, b in zip(texts(answers), texts(reference)))
        captions = sum(is_caption(t) for t in texts(answers))
        steps = sum(a.steps for a in answers)
        parts = defaultdict(float)
        for a in answers:
            for key, value in a.timers.items():
                if key != "decisions":
                    parts[key] += value
        detail = ", ".join(f"{key} {1e6 * value / steps:.1f}" for key, value in sorted(parts.items()))
        print(
            f"{name:<27}{1e3 * seconds:>10.2f}{sum(a.passes for a in answers) / len(answers):>8.1f}"
            f"{steps / len(answers):>7.1f}{same_tokens:>7}/{len(answers):<4}{same_text:>6}/{len(answers):<3}"
            f"{captions:>5}/{len(answers):<3} {detail}"
        )


if __name__ == "__main__":
    main()
