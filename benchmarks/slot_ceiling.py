"""How much of each caption slot the encoders can learn from the world alone: no LLM, no bridge.

Fresh camera / LiDAR encoders of an experiment (``+experiment=wild_drive_tiny`` unless overridden) and a
slot head with token positions on their fused tokens (``attention_pool``, ``positions=true``) train on the
training split with the slot loss only (``--freespace W`` adds ``W * L_freespace`` of the ``cells`` free-space
head, which needs ``gt_image`` masks; ``--obstacle W`` adds ``W * L_obstacle`` of the ``cells`` obstacle head,
which needs the synthetic world's ``labels/`` locations); every ``--every`` steps the per-slot accuracy on
``--eval-split`` is printed next to the training split's majority class: how much of a slot these encoders
learn from this many scenes when the slot loss reaches them directly. With the obstacle head, the obstacle
direction and distance bins of its decoded location are printed too, on ``--eval-split`` and on the
training split's first batches (how well the encoder finds the obstacle, and whether that generalises).
With ``data.augmentations`` set, the training batches are drawn again every epoch (new transform draws);
without, one epoch's batches are kept in memory and repeated.

    .venv/bin/python benchmarks/slot_ceiling.py --data-dir DATA --steps 800 --every 200
    .venv/bin/python benchmarks/slot_ceiling.py --data-dir DATA --steps 800 --every 200 --freespace 1.0
    .venv/bin/python benchmarks/slot_ceiling.py --data-dir DATA --steps 800 --every 400 --obstacle 1.0 'data.augmentations=[mirror]'
"""

from __future__ import annotations

import argparse
import time


def accuracy_line(predicted: list, truth: list) -> str:
    from wild_drive.batch import SLOTS
    from wild_drive.metrics.captions import slot_accuracy

    scores = slot_accuracy(predicted, truth)
    return " ".join(f"{slot} {100 * scores[slot]:.1f}" for slot in (*SLOTS, "mean"))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data-dir", required=True, help="folder holding orc2p/ (the builder's output)")
    parser.add_argument("--steps", type=int, default=800)
    parser.add_argument("--every", type=int, default=200, help="evaluate every this many steps")
    parser.add_argument("--lr", type=float, default=1e-3)
    parser.add_argument("--freespace", type=float, default=0.0, help="weight of L_freespace (0: off)")
    parser.add_argument("--obstacle", type=float, default=0.0, help="weight of L_obstacle (0: off)")
    parser.add_argument("--obstacle-sigma", type=float, default=1.0, help="the obstacle target's spread, in BEV cells")
    parser.add_argument("--eval-split", choices=("testing", "validation", "training"), default="testing")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("overrides", nargs="*",
                        help="Hydra overrides of conf/train.yaml (+experiment=wild_drive_tiny applied first)")
    args = parser.parse_args()

    import torch
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    from wild_drive import registry
    from wild_drive.config import config_dir
    from wild_drive.metrics.captions import majority_labels
    from wild_drive.models.scene import encode_scene
    from wild_drive.plugins import discover
    from wild_drive.synth.labels import location_bins
    from wild_drive.training.datamodule import ORC2PDataModule

    discover(None)
    with initialize_config_dir(config_dir=config_dir(), version_base="1.3"):
        cfg = compose("train", overrides=["+experiment=wild_drive_tiny", f"paths.data_dir={args.data_dir}", *args.overrides])
    torch.manual_seed(args.seed)
    camera = registry.build("camera_encoder", cfg.camera_encoder) if (cfg.camera_encoder or {}).get("name") else None
    lidar = registry.build("lidar_encoder", cfg.lidar_encoder) if (cfg.lidar_encoder or {}).get("name") else None
    width = int(cfg.model_dim)
    head = registry.build("slot_head", {"name": "attention_pool", "positions": True}, in_dim=width)
    freespace = registry.build("freespace_head", {"name": "cells"}, in_dim=width) if args.freespace else None
    obstacle = (registry.build("obstacle_head", {"name": "cells", "sigma": args.obstacle_sigma}, in_dim=width)
                if args.obstacle else None)
    modules = [m for m in (camera, lidar, head, freespace, obstacle) if m is not None]

    start = time.perf_counter()
    data_args = OmegaConf.to_container(cfg.data, resolve=True)
    located = obstacle is not None
    train_data = ORC2PDataModule(**data_args, seed=args.seed, freespace=freespace is not None, obstacle_location=located)
    train_data.setup("fit")
    train = list(train_data.train_dataloader())  # one epoch's batches, kept in memory
    eval_data = ORC2PDataModule(**data_args, seed=args.seed, test_split=args.eval_split, obstacle_location=located)
    eval_data.setup("test")
    held_out = list(eval_data.test_dataloader())
    majority = majority_labels(label for batch in train for label in batch.labels)
    truth = [label for batch in held_out for label in batch.labels]
    print(f"loaded {sum(b.size for b in train)} training / {len(truth)} {args.eval_split} samples "
          f"({time.perf_counter() - start:.0f} s)")
    print(f"majority of the training split on {args.eval_split}: {accuracy_line([majority] * len(truth), truth)}")

    def evaluate(step: int) -> None:
        for m in modules:
            m.eval()
        predicted = []
        with torch.no_grad():
            for batch in held_out:
                scene = encode_scene(camera, lidar, batch)
                predicted.extend(head.predict(scene.fused_tokens, scene.fused_valid, positions=scene.token_positions()))
        print(f"step {step} {args.eval_split}: {accuracy_line(predicted, truth)}", flush=True)
        if obstacle is not None:
            for name, batches in ((args.eval_split, held_out), ("training", train[: len(held_out)])):
                decoded, labels = [], []
                with torch.no_grad():
                    for batch in batches:
                        decoded.extend(location_bins(*xy.tolist()) for xy in obstacle.locate(encode_scene(camera, lidar, batch)))
                        labels.extend(batch.labels)
                hits = {key: sum(d[key] == t[key] for d, t in zip(decoded, labels)) / len(labels) for key in decoded[0]}
                scores = " ".join(f"{k} {100 * v:.1f}" for k, v in hits.items())
                print(f"  obstacle head's location on {name}: {scores}", flush=True)
        for m in modules:
            m.train()

    optimiser = torch.optim.AdamW([p for m in modules for p in m.parameters()], lr=args.lr, weight_decay=0.01)
    start = time.perf_counter()
    for step in range(1, args.steps + 1):
        if cfg.data.get("augmentations") and step > 1 and (step - 1) % len(train) == 0:
            loader = train_data.train_dataloader()
            loader.sampler.set_epoch((step - 1) // len(train))  # new transform draws (and order) this epoch
            train = list(loader)
        batch = train[(step - 1) % len(train)]
        scene = encode_scene(camera, lidar, batch)
        loss = head.loss(scene.fused_tokens, scene.fused_valid, batch.labels, positions=scene.token_positions())
        extra = freespace.loss(scene, batch) if freespace is not None else None
        if extra is not None:
            loss = loss + args.freespace * extra
        located_loss = obstacle.loss(scene, batch) if obstacle is not None else None
        if located_loss is not None:
            loss = loss + args.obstacle * located_loss
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
        if step % 100 == 0:
            tail = f", L_freespace {extra.item():.3f}" if extra is not None else ""
            tail += f", L_obstacle {located_loss.item():.3f}" if located_loss is not None else ""
            print(f"step {step}: loss {loss.item():.3f}{tail} ({time.perf_counter() - start:.0f} s)", flush=True)
        if step % args.every == 0 or step == args.steps:
            evaluate(step)


if __name__ == "__main__":
    main()
