"""Where a phase-1 training step's time goes: the forward of each component, the backward, the optimiser.

Runs ``WildDriveModule.training_step`` (the real code path, ``+experiment=wild_drive_tiny`` and any overrides) on
batches of an OR-C2P training split; each component's forward is timed by hooks (the LLM's text loss, whose LM head
also computes its gradient in the forward, by a wrapper), the backward and the fused AdamW step around them. Prints
medians over ``--steps`` after two warm-up steps, and the step as a multiple of eight float32 1024^3 matmuls timed in
the same process (before and after the steps), a unit that compares CPUs and loads.

    .venv/bin/python benchmarks/bench_train_step.py --data-dir DATA [--steps 6] [--clock wall|cpu] [--weights CKPT] [overrides ...]

float32 everywhere (a stand-in for a CPU without bf16 hardware): ``llm.head_dtype=float32
lidar_encoder.bev_dtype=float32``.
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections import defaultdict

from common import tiny_config

REFERENCE = "eight float32 1024^3 matmuls"
HEAD = "  of the LLM: LM head / text loss"


def insert_after(row: dict, key: str, new: str, value: float):
    """``row``'s items with ``(new, value)`` right after ``key`` (at the end when ``key`` is absent)."""
    for k, v in row.items():
        yield k, v
        if k == key:
            yield new, value
    if key not in row:
        yield new, value


CLOCKS = {"wall": time.perf_counter, "cpu": time.process_time}


def matmul_reference(clock=time.perf_counter, repeats: int = 5) -> float:
    """Median seconds of eight float32 (1024 x 1024) @ (1024 x 1024) matmuls, over ``repeats`` after one warm-up."""
    import torch

    a, b = torch.randn(1024, 1024), torch.randn(1024, 1024)
    times = []
    for _ in range(repeats + 1):
        start = clock()
        for _ in range(8):
            torch.mm(a, b)
        times.append(clock() - start)
    return statistics.median(times[1:])


def cpu_name() -> str:
    """The CPU's model name and its bf16 state, as this process sees them."""
    import platform

    import torch

    from wild_drive.models.precision import bf16_is_fast

    name = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as fh:
            name = next(line.split(":", 1)[1].strip() for line in fh if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    bf16 = "bf16 hardware" if bf16_is_fast(torch.device("cpu")) else "no bf16 hardware"
    return f"{name}, {torch.get_num_threads()} threads, {bf16}, {torch.backends.cpu.get_cpu_capability()}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data-dir", required=True, help="folder holding orc2p/ (the builder's output)")
    parser.add_argument("--steps", type=int, default=6)
    parser.add_argument(
        "--weights",
        help="a phase-1 checkpoint of the same recipe to start from (a trained model's "
        "step: e.g. its confident answer tokens, which llm.head_skip_below skips)",
    )
    parser.add_argument(
        "--clock",
        choices=sorted(CLOCKS),
        default="wall",
        help="wall: seconds on the wall; cpu: the process's CPU seconds (all its threads), for a "
        "contended machine, where wall time measures the share the scheduler gives",
    )
    parser.add_argument(
        "overrides", nargs="*", help="Hydra overrides of conf/train.yaml (+experiment=wild_drive_tiny applied first)"
    )
    args = parser.parse_args()
    clock = CLOCKS[args.clock]

    import torch

    from wild_drive.models.llm import qwen
    from wild_drive.training.run import build_phase

    cfg = tiny_config(args.data_dir, *args.overrides)
    torch.manual_seed(0)
    module, data = build_phase(cfg, 1)
    if args.weights:
        module.load_state_dict(torch.load(args.weights, map_location="cpu", weights_only=False)["state_dict"])
    module.log = lambda *a, **k: None  # no trainer here
    module.train()
    data.setup("fit")
    optimiser = torch.optim.AdamW(
        [p for p in module.parameters() if p.requires_grad], lr=module.optimizer_cfg["lr"], fused=True
    )

    parts = {
        "camera encoder": module.model.camera_encoder,
        "LiDAR encoder": module.model.lidar_encoder,
        "bridge": module.model.bridge,
        "LLM": module.model.llm,
        "planner": module.model.planner,
    }
    current: dict[str, float] = defaultdict(float)
    for name, part in parts.items():
        if part is None:
            continue
        part.register_forward_pre_hook(lambda *_, n=name: current.__setitem__(f"_{n}", clock()))
        part.register_forward_hook(lambda *_, n=name: current.__setitem__(n, current[n] + clock() - current[f"_{n}"]))

    text_loss = qwen.linear_cross_entropy

    def timed_text_loss(*args, **kwargs):
        start = clock()
        try:
            return text_loss(*args, **kwargs)
        finally:
            current[HEAD] += clock() - start

    qwen.linear_cross_entropy = timed_text_loss  # the name QwenBackbone.forward calls

    reference = [matmul_reference(clock)]
    rows = []
    batches = iter(data.train_dataloader())
    for step in range(args.steps + 2):
        batch = next(batches, None)
        if batch is None:  # a small split: another epoch
            batches = iter(data.train_dataloader())
            batch = next(batches)
        current.clear()
        start = clock()
        loss = module.training_step(batch, step)
        forward = clock()
        loss.backward()
        backward = clock()
        optimiser.step()
        optimiser.zero_grad(set_to_none=True)
        done = clock()
        row = {f"forward: {n}": current[n] for n in parts if n in current}
        row["forward: the rest (heads, losses)"] = forward - start - sum(row.values())
        if HEAD in current:  # inside the LLM's forward, so not in the sum above
            row = dict(insert_after(row, "forward: LLM", f"forward: {HEAD}", current[HEAD]))
        row.update({"backward": backward - forward, "optimiser": done - backward, "step": done - start})
        if step >= 2:
            rows.append(row)
    reference.append(matmul_reference(clock))
    llm = module.model.llm
    if llm is not None:
        rows_of_head = llm.causal_lm.get_output_embeddings().weight.shape[0]
        print(
            f"LLM {cfg.llm.name}: {llm.num_parameters() / 1e6:.2f} M parameters, LM head of {rows_of_head} rows "
            f"(llm.vocab={getattr(llm, 'vocab', 'full')})"
        )
    print(f"CPU: {cpu_name()}")
    print(f"phase-1 training step, batch {cfg.data.batch_size}, median of {len(rows)} steps ({args.clock} clock):")
    for key in rows[0]:
        print(f"  {key:42s} {statistics.median(r[key] for r in rows):6.3f} s")
    unit = statistics.median(reference)
    step = statistics.median(r["step"] for r in rows)
    print(f"{REFERENCE}: {unit:.3f} s (before the steps {reference[0]:.3f} s, after {reference[1]:.3f} s)")
    print(f"step / {REFERENCE}: {step / unit:.1f}")


if __name__ == "__main__":
    main()
