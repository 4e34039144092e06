"""Where a phase-1 training step's time goes: the forward of each component, the backward, the optimiser.

Runs ``WildDriveModule.training_step`` (the real code path, ``+experiment=wild_drive_tiny`` and any overrides) on
batches of an OR-C2P training split; each component's forward is timed by hooks, the backward and the fused AdamW
step around them. Prints medians over ``--steps`` after two warm-up steps.

    .venv/bin/python benchmarks/bench_train_step.py --data-dir DATA [--steps 6] [--weights CKPT] [overrides ...]
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections import defaultdict

from common import tiny_config


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data-dir", required=True, help="folder holding orc2p/ (the builder's output)")
    parser.add_argument("--steps", type=int, default=6)
    parser.add_argument("--weights", help="a phase-1 checkpoint of the same recipe to start from (a trained model's "
                        "step: e.g. its confident answer tokens, which llm.head_skip_below skips)")
    parser.add_argument("overrides", nargs="*", help="Hydra overrides of conf/train.yaml (+experiment=wild_drive_tiny applied first)")
    args = parser.parse_args()

    import torch

    from wild_drive.training.run import build_phase

    cfg = tiny_config(args.data_dir, *args.overrides)
    torch.manual_seed(0)
    module, data = build_phase(cfg, 1)
    if args.weights:
        module.load_state_dict(torch.load(args.weights, map_location="cpu", weights_only=False)["state_dict"])
    module.log = lambda *a, **k: None  # no trainer here
    module.train()
    data.setup("fit")
    optimiser = torch.optim.AdamW([p for p in module.parameters() if p.requires_grad], lr=module.optimizer_cfg["lr"], fused=True)

    parts = {"camera encoder": module.model.camera_encoder, "LiDAR encoder": module.model.lidar_encoder,
             "bridge": module.model.bridge, "LLM": module.model.llm, "planner": module.model.planner}
    current: dict[str, float] = defaultdict(float)
    for name, part in parts.items():
        if part is None:
            continue
        part.register_forward_pre_hook(lambda *_, n=name: current.__setitem__(f"_{n}", time.perf_counter()))
        part.register_forward_hook(lambda *_, n=name: current.__setitem__(n, current[n] + time.perf_counter() - current[f"_{n}"]))

    rows = []
    batches = iter(data.train_dataloader())
    for step in range(args.steps + 2):
        batch = next(batches)
        current.clear()
        start = time.perf_counter()
        loss = module.training_step(batch, step)
        forward = time.perf_counter()
        loss.backward()
        backward = time.perf_counter()
        optimiser.step()
        optimiser.zero_grad(set_to_none=True)
        done = time.perf_counter()
        row = {f"forward: {n}": current[n] for n in parts if n in current}
        row["forward: the rest (heads, losses)"] = forward - start - sum(row.values())
        row.update({"backward": backward - forward, "optimiser": done - backward, "step": done - start})
        if step >= 2:
            rows.append(row)
    print(f"phase-1 training step, batch {cfg.data.batch_size}, median of {len(rows)} steps:")
    for key in rows[0]:
        print(f"  {key:36s} {statistics.median(r[key] for r in rows):6.3f} s")


if __name__ == "__main__":
    main()
