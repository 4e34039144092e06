"""Seconds per forward + backward of the text loss's LM head: full logits + ``F.cross_entropy`` against
``linear_cross_entropy`` (vocabulary tiles) in float32 and bfloat16, at the tiny default's shape.

    .venv/bin/python benchmarks/bench_head_loss.py [--rows 768] [--hidden 128] [--chunk 1024] [--repeats 3]
        [--confident 0.6 --skip-below 0.01]

``--rows``: answer tokens per batch (16 captions of ~48 tokens for ``wild_drive_tiny``). ``--confident F --skip-below S``:
a fraction F of the rows made confident (loss ~0) and ``skip_below=S``, whose second pass skips them.
"""

from __future__ import annotations

import argparse
import statistics
import time

import torch
import torch.nn.functional as F

from wild_drive.models.llm.head_loss import linear_cross_entropy

QWEN2_5_VOCAB = 151936


def median_time(fn, repeats: int) -> float:
    """Median seconds of ``fn()`` over ``repeats`` calls after one warm-up call."""
    fn()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--rows", type=int, default=768)
    parser.add_argument("--hidden", type=int, default=128)
    parser.add_argument("--vocab", type=int, default=QWEN2_5_VOCAB)
    parser.add_argument("--chunk", type=int, default=1024)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument(
        "--confident",
        type=float,
        default=0.0,
        help="fraction of the rows made confident (their loss far below --skip-below)",
    )
    parser.add_argument("--skip-below", type=float, default=0.0, help="linear_cross_entropy's skip_below")
    args = parser.parse_args()
    g = torch.Generator().manual_seed(0)
    hidden = torch.randn(args.rows, args.hidden, generator=g).requires_grad_()
    weight = (torch.randn(args.vocab, args.hidden, generator=g) * 0.05).requires_grad_()
    targets = torch.randint(args.vocab, (args.rows,), generator=g)
    with torch.no_grad():  # the first rows point at their target: a trained model's template tokens
        confident = int(round(args.confident * args.rows))
        hidden[:confident] = 80.0 * weight[targets[:confident]]  # target logit ~26 above the others' ~0
        below = int((F.cross_entropy(hidden @ weight.t(), targets, reduction="none") < args.skip_below).sum())

    def full():
        F.cross_entropy(hidden @ weight.t(), targets).backward()

    def tiles(dtype):
        return lambda: linear_cross_entropy(
            hidden, weight, targets, compute_dtype=dtype, vocab_chunk=args.chunk, skip_below=args.skip_below
        ).backward()

    print(
        f"K={args.rows} answer tokens ({below} with a loss below skip_below {args.skip_below}), hidden {args.hidden}, "
        f"vocabulary {args.vocab}, {torch.get_num_threads()} threads"
    )
    for name, step in (
        ("F.cross_entropy (full logits)", full),
        ("linear_cross_entropy float32", tiles(torch.float32)),
        ("linear_cross_entropy bfloat16", tiles(torch.bfloat16)),
    ):
        print(f"  {name:32s} {median_time(step, args.repeats):.3f} s per forward + backward")


if __name__ == "__main__":
    main()
