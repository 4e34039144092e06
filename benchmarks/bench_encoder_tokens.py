"""What caching the frozen encoders' tokens saves (``data.encoder_cache``): a phase-1 step of a row that starts from
an encoder stage, with the encoders run and with their cached tokens read, on the same batches; and the encoders'
share of a clean evaluation's batches (which run them either way).

Runs ``WildDriveModule.training_step`` (the real code path) for ``--steps`` batches after two warm-up steps, times
each encoder's forward by hooks, then builds the cache in a temporary folder (timed), runs the same batches again
from it and prints the medians, the largest relative difference of the losses and the cache's build time
(``--profile-only``: the encoders' share alone, no cache). ``--clock cpu`` counts the process's CPU seconds instead
of wall seconds (a machine shared with other jobs).

    .venv/bin/python benchmarks/bench_encoder_tokens.py --data-dir DATA [--experiment wild_drive_tiny] [--steps 6]
        [--eval-batches 2] [--clock wall|cpu] [--profile-only] encoders_from=STAGE.ckpt [overrides ...]
"""

from __future__ import annotations

import argparse
import contextlib
import statistics
import tempfile
import time
from collections import defaultdict
from pathlib import Path


def compose(experiment: str, data_dir: str, overrides: list[str]):
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir

    from wild_drive.config import config_dir

    with initialize_config_dir(config_dir=config_dir(), version_base="1.3"):
        return hydra_compose("train", overrides=[f"+experiment={experiment}", f"paths.data_dir={data_dir}", *overrides])


CLOCKS = {"wall": time.perf_counter, "cpu": time.process_time}
now = time.perf_counter


def timed_encoders(model, clock: dict[str, float]) -> None:
    """Add each encoder's forward seconds to ``clock[name]`` (hooks)."""
    for name in ("camera_encoder", "lidar_encoder"):
        part = getattr(model, name)
        if part is None:
            continue
        part.register_forward_pre_hook(lambda *_, n=name: clock.__setitem__(f"_{n}", now()))
        part.register_forward_hook(lambda *_, n=name: clock.__setitem__(n, clock[n] + now() - clock[f"_{n}"]))


def train_steps(module, loader, steps: int, clock: dict[str, float]) -> tuple[list[dict[str, float]], list[float]]:
    import torch

    optimiser = torch.optim.AdamW([p for p in module.parameters() if p.requires_grad], lr=1e-4, fused=True)
    rows, losses = [], []
    batches = iter(loader)
    for step in range(steps + 2):
        batch = next(batches)
        clock.clear()
        torch.manual_seed(step)  # the same sampled routing in both runs
        start = now()
        loss = module.training_step(batch, step)
        forward = now()
        loss.backward()
        optimiser.zero_grad(set_to_none=True)  # no update: both runs see the same weights
        done = now()
        if step >= 2:
            rows.append(
                {
                    "camera encoder": clock.get("camera_encoder", 0.0),
                    "LiDAR encoder": clock.get("lidar_encoder", 0.0),
                    "forward": forward - start,
                    "backward": done - forward,
                    "step": done - start,
                }
            )
            losses.append(float(loss))
    return rows, losses


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data-dir", required=True, help="folder holding orc2p/ (the builder's output)")
    parser.add_argument("--experiment", default="wild_drive_tiny")
    parser.add_argument("--steps", type=int, default=6)
    parser.add_argument(
        "--eval-batches", type=int, default=2, help="test batches of a clean evaluation to time (0: none)"
    )
    parser.add_argument("--clock", choices=tuple(CLOCKS), default="wall")
    parser.add_argument("--profile-only", action="store_true", help="the encoders' share only: no cache, no second run")
    parser.add_argument("overrides", nargs="*", help="Hydra overrides of conf/train.yaml (encoders_from=... needed)")
    args = parser.parse_args()
    global now
    now = CLOCKS[args.clock]

    import torch

    from wild_drive.training.encoder_cache import attach_tokens
    from wild_drive.training.run import build_phase

    cfg = compose(args.experiment, args.data_dir, args.overrides)
    if not cfg.get("encoders_from"):
        raise SystemExit("pass encoders_from=STAGE.ckpt: only a row from an encoder stage keeps its encoders fixed")
    torch.manual_seed(0)
    module, data = build_phase(cfg, 1)
    module.log = lambda *a, **k: None  # no trainer here
    module.on_train_epoch_start()  # the encoders' gradient off, as in training
    module.train()
    data.setup("fit")
    clock: dict[str, float] = defaultdict(float)
    timed_encoders(module.model, clock)

    before, losses_before = train_steps(module, data.train_dataloader(), args.steps, clock)
    after, losses_after, built, size = before, losses_before, 0.0, 0.0
    if not args.profile_only:
        with tempfile.TemporaryDirectory() as folder:
            start = now()
            attach_tokens(
                module, data, Path(folder), precision=str(cfg.trainer.precision), context=contextlib.nullcontext
            )
            built = now() - start
            size = sum(p.stat().st_size for p in Path(folder).iterdir()) / 2**20
            after, losses_after = train_steps(module, data.train_dataloader(), args.steps, clock)
    frames = {split: len(data.dataset(split)) for split in ("training", "validation")}
    print(
        f"{args.experiment}: phase-1 training step (forward + backward), batch {cfg.data.batch_size}, "
        f"median of {len(before)} steps, torch threads {torch.get_num_threads()}, {args.clock} seconds:"
    )
    print(f"  {'':24s} {'encoders run':>13s} {'tokens cached':>14s}")
    for key in before[0]:
        cached = "" if args.profile_only else f"{statistics.median(r[key] for r in after):12.3f} s"
        print(f"  {key:24s} {statistics.median(r[key] for r in before):11.3f} s {cached}")
    share = sum(statistics.median(r[k] for r in before) for k in ("camera encoder", "LiDAR encoder"))
    print(f"  the encoders' forward: {100 * share / statistics.median(r['step'] for r in before):.1f} % of the step")
    if not args.profile_only:
        diff = max(abs(a - b) / max(abs(a), 1e-12) for a, b in zip(losses_before, losses_after))
        print(f"  largest relative difference of the losses: {diff:.2e}")
        print(f"  cache built in {built:.1f} s for {frames} frames ({size:.0f} MiB)")

    if args.eval_batches:
        data.setup("test")
        module.eval()
        module.model.set_routing(module.routing["eval"])
        rows = []
        for i, batch in enumerate(data.test_dataloader()):
            if i >= args.eval_batches:
                break
            clock.clear()
            start = now()
            module.model.predict(batch, max_new_tokens=module.max_new_tokens, decoder=module.decoder)
            rows.append((now() - start, clock.get("camera_encoder", 0.0) + clock.get("lidar_encoder", 0.0)))
        total, encoders = sum(r[0] for r in rows), sum(r[1] for r in rows)
        print(
            f"clean evaluation, {len(rows)} test batches: {total / len(rows):.3f} s a batch, of it the encoders "
            f"{encoders / len(rows):.3f} s ({100 * encoders / total:.1f} %)"
        )


if __name__ == "__main__":
    main()
