"""LLM backbone sizes and CPU latency: parameter counts, prefill / per-token decode of the 0.5B shape
(random weights), and the tiny backbone's training step.

    .venv/bin/python benchmarks/bench_llm.py                # everything (the 0.5B build takes a while)
    .venv/bin/python benchmarks/bench_llm.py --skip-0_5b    # counts + tiny train step only

Prints one line per measurement; times are medians over ``--repeats``.
"""

from __future__ import annotations

import argparse
import contextlib
import statistics
import time
import warnings


def median_time(fn, repeats: int) -> float:
    fn()  # warm-up
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def parameter_counts(cache_dir: str | None) -> None:
    import torch
    from transformers import Qwen2ForCausalLM

    from wild_drive.models.llm.qwen_models import QWEN2_5_SHAPES, Qwen2Tiny, qwen2_config

    tiny = Qwen2Tiny(cache_dir=cache_dir, seed=0)
    print(f"params qwen2_tiny (default conf): {tiny.num_parameters():,}")
    for model_id, shape in QWEN2_5_SHAPES.items():
        with torch.device("meta"):
            model = Qwen2ForCausalLM(qwen2_config(**shape))
        count = sum(p.numel() for p in model.parameters()) + shape["hidden_size"]  # + plan_embedding
        print(f"params {model_id} shape (+ <|plan|> embedding): {count:,}")


def bench_tiny_train_step(cache_dir: str | None, batch: int, prefix_tokens: int, repeats: int) -> None:
    import torch

    from wild_drive.models.llm.qwen_models import Qwen2Tiny

    llm = Qwen2Tiny(cache_dir=cache_dir, seed=0)
    answer = (
        "Weather: sunny, illumination: daylight. Drivable area: clear, free space: front. Terrain: gravel, "
        "difficulty: moderate. Obstacle: tree, direction: front left, distance: mid. Suggestion: turn right."
    )
    prefix = torch.randn(batch, prefix_tokens, llm.hidden_size)
    mask = torch.ones(batch, prefix_tokens, dtype=torch.bool)
    optimiser = torch.optim.AdamW(llm.trainable_parameters(), lr=1e-4, fused=True)

    def step(autocast: bool) -> None:
        context = torch.autocast("cpu", dtype=torch.bfloat16) if autocast else contextlib.nullcontext()
        with context:
            loss = llm(prefix, mask, [answer] * batch).loss
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()

    tokens = len(llm.tokenizer.encode(answer)) + 1
    for autocast in (False, True):
        seconds = median_time(lambda: step(autocast), repeats)
        label = "bf16 autocast" if autocast else "fp32"
        print(f"qwen2_tiny train step, batch {batch}, {prefix_tokens} bridge tokens, {tokens} answer tokens, {label}: "
              f"{seconds * 1e3:.0f} ms")


def bench_0_5b(cache_dir: str | None, prefix_tokens: int, decode_tokens: int, repeats: int) -> None:
    import torch
    from transformers import DynamicCache

    from wild_drive.models.llm.qwen_models import Qwen2_5_0_5B
    from wild_drive.models.llm.splice import build_layout, splice

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        start = time.perf_counter()
        llm = Qwen2_5_0_5B(init="random", lora=None, dtype="float32", cache_dir=cache_dir, seed=0).eval()
        print(f"built Qwen2.5-0.5B shape with RANDOM weights in {time.perf_counter() - start:.1f} s "
              f"(pretrained={llm.pretrained}, {llm.num_parameters():,} params)")
    prefix = torch.randn(1, prefix_tokens, llm.hidden_size) * 0.02
    mask = torch.ones(1, prefix_tokens, dtype=torch.bool)
    layout = build_layout(before=[llm.prompt_before], after=[llm.prompt_after], prefix_mask=mask, pad_id=llm.pad_token_id)
    length = layout.input_ids.shape[1]

    def prefill():
        cache = DynamicCache()
        embeds = splice(llm.embed(layout.input_ids), prefix, layout.prefix_positions)
        out = llm._decode(embeds, layout.attention_mask, layout.position_ids, cache)
        return cache, llm.causal_lm.lm_head(out.last_hidden_state[:, -1])

    def decode(cache):
        attention = layout.attention_mask
        token = torch.tensor([[151645]])
        for i in range(decode_tokens):
            attention = torch.cat([attention, torch.ones(1, 1, dtype=torch.bool)], dim=1)
            out = llm._decode(llm.embed(token), attention, torch.tensor([[length + i]]), cache)
            token = llm.causal_lm.lm_head(out.last_hidden_state[:, -1]).argmax(-1, keepdim=True)

    for autocast in (False, True):
        context = torch.autocast("cpu", dtype=torch.bfloat16) if autocast else contextlib.nullcontext()
        label = "bf16 autocast" if autocast else "fp32"
        with torch.no_grad(), context:
            prefill_s = median_time(prefill, repeats)
            decode_times = []
            for _ in range(repeats):
                cache = prefill()[0]  # a fresh cache each time, outside the timed loop
                start = time.perf_counter()
                decode(cache)
                decode_times.append(time.perf_counter() - start)
            decode_s = statistics.median(decode_times)
        print(f"Qwen2.5-0.5B shape, batch 1, prefill {length} tokens ({prefix_tokens} bridge), {label}: "
              f"{prefill_s * 1e3:.0f} ms; decode {decode_s / decode_tokens * 1e3:.1f} ms/token "
              f"({decode_tokens} tokens after the prompt, KV cache)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--cache-dir", default=".cache", help="tokenizer cache folder (paths.cache_dir)")
    parser.add_argument("--prefix-tokens", type=int, default=320, help="bridge tokens (paper: 5 tasks x 64)")
    parser.add_argument("--decode-tokens", type=int, default=32)
    parser.add_argument("--batch", type=int, default=8, help="tiny train-step batch")
    parser.add_argument("--train-prefix-tokens", type=int, default=64, help="bridge tokens of the tiny train step")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--threads", type=int, default=None, help="torch.set_num_threads (default: torch's)")
    parser.add_argument("--skip-0_5b", action="store_true")
    args = parser.parse_args()

    import torch

    if args.threads:
        torch.set_num_threads(args.threads)
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads, "
          f"CPU capability {torch.backends.cpu.get_cpu_capability()}")
    parameter_counts(args.cache_dir)
    bench_tiny_train_step(args.cache_dir, args.batch, args.train_prefix_tokens, args.repeats)
    if not args.skip_0_5b:
        bench_0_5b(args.cache_dir, args.prefix_tokens, args.decode_tokens, args.repeats)


if __name__ == "__main__":
    main()
