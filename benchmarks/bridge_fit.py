"""Bridge fitting: does a bridge pass on what the frozen encoders know? Probe, Q-Former and MoRo-Former side by side.

The camera / LiDAR encoders come from a checkpoint (an encoder warm-up or a whole phase-1 run) and stay frozen; their
tokens for the training and test splits are computed once. Each reader then trains from the same seed for ``--steps``
steps on the training split's slot answers (the auxiliary slot head's ``L_slots``, no LLM):

- ``probe``: the attention-pool slot head with token positions on the fused encoder tokens (the ceiling);
- ``qformer_tiny``, ``moroformer_tiny`` (or any ``conf/bridge`` name): a fresh bridge, the slot head on its tokens.

It prints per-slot accuracy on the training split (how well each reader fits) and on the test split (how well it
generalises), beside the majority class. MoRo-Former trains in phase 1's layout (``--train-routing``: ``all``, every
expert stacked, as the paper's phase 1) and is read twice: stacked (``NAME/stacked``, as a phase-1 checkpoint is
evaluated) and as a phase-2 router reads clean input (``NAME``: every routed query to the fusion expert).

    .venv/bin/python benchmarks/bridge_fit.py --ckpt RUN/phase1/checkpoints/last.ckpt --data-dir data [--steps 600]
"""

from __future__ import annotations

import argparse
import time


def reader_logits(name: str, cfg, width: int, train_routing: str = "all"):
    """``(parameters, head, logits(scene), readings)`` of a fresh reader: the probe or a bridge plus the slot head;
    ``readings`` lists ``(suffix, set_up())`` pairs, each a way the trained reader is read."""
    from omegaconf import OmegaConf

    from common import always_fusion
    from wild_drive import registry

    if name == "probe":
        head = registry.build(
            "slot_head", {**OmegaConf.to_container(cfg.scene_slot_head), "positions": True}, in_dim=width
        )
        return (
            list(head.parameters()),
            head,
            lambda scene: head(scene.fused_tokens, scene.fused_valid, None, scene.token_positions()),
            [("", lambda: None)],
        )
    from hydra import compose, initialize_config_dir

    from wild_drive.config import config_dir

    bridge, *options = name.split("@")  # e.g. moroformer_tiny@queries_per_task=4@window_lidar=11
    with initialize_config_dir(config_dir=config_dir(), version_base="1.3"):
        bridge_cfg = compose(
            "train",
            overrides=[
                f"bridge={bridge}",
                *(f"+bridge.{o[1:]}" if o.startswith("+") else f"bridge.{o}" for o in options),
            ],
        ).bridge
    bridge = registry.build("bridge", bridge_cfg, in_dim=width, d_llm=width)
    head = registry.build("slot_head", cfg.slot_head, in_dim=width)
    routed = hasattr(bridge, "router_parameters")
    if routed:
        bridge.routing = train_routing

    def logits(scene):
        out = bridge(scene)
        return head(out.tokens, out.mask, out.token_task)

    def stacked():
        bridge.eval()
        bridge.routing = "all"

    readings = [("", bridge.eval)]
    if routed:
        readings = [("/stacked", stacked), ("", lambda: always_fusion(bridge))]
    return [*bridge.parameters(), *head.parameters()], head, logits, readings


def train_reader(params, head, logits, batches, steps: int, lr: float, report_every: int = 0) -> float:
    """AdamW on the slot head's ``L_slots`` over ``batches`` (``[(scene, labels)]``, cycled) for ``steps``; the last loss."""
    import torch

    optimiser = torch.optim.AdamW(params, lr=lr, weight_decay=0.01)
    start = time.perf_counter()
    for step in range(steps):
        scene, labels = batches[step % len(batches)]
        loss = head.loss_from_logits(logits(scene), labels)
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
        if report_every and (step + 1) % report_every == 0:
            print(f"step {step + 1}: slot CE {loss.item():.3f} ({time.perf_counter() - start:.0f} s)", flush=True)
    return float(loss.item())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--ckpt",
        required=True,
        help="a checkpoint whose encoders are read, frozen (an encoder stage's, "
        "or any phase-1 checkpoint of wild_drive_tiny's encoders)",
    )
    parser.add_argument("--data-dir", required=True, help="folder holding orc2p/ (the builder's output)")
    parser.add_argument(
        "--readers",
        nargs="+",
        default=["probe", "qformer_tiny", "moroformer_tiny"],
        help="probe and conf/bridge names, each with @key=value overrides of its own",
    )
    parser.add_argument("--steps", type=int, default=600)
    parser.add_argument("--lr", type=float, default=2e-3)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--train-routing",
        default="all",
        choices=("all", "sampled"),
        help="MoRo-Former's layout while it trains (all: the paper's phase 1)",
    )
    args = parser.parse_args()

    import torch

    from common import encode_split, tiny_config
    from wild_drive.batch import SLOTS
    from wild_drive.metrics.captions import majority_labels, slot_accuracy
    from wild_drive.plugins import discover
    from wild_drive.training.run import build_phase

    discover(None)
    cfg = tiny_config(args.data_dir, f"encoders_from={args.ckpt}")
    model = build_phase(cfg, 1)[0].model.eval()  # the checkpoint's encoders and their heads (an encoder stage's)
    start = time.perf_counter()
    splits = {"training": encode_split(model, cfg, "training"), "testing": encode_split(model, cfg, "testing")}
    print(
        f"encoded {sum(len(y) for _, y in splits['training'])} training / {sum(len(y) for _, y in splits['testing'])} "
        f"test samples ({time.perf_counter() - start:.0f} s)"
    )
    train = splits["training"]
    majority = majority_labels(label for _, labels in train for label in labels)
    scores: dict[str, dict[str, dict[str, float]]] = {}
    for name in args.readers:
        torch.manual_seed(args.seed)
        params, head, logits, readings = reader_logits(name, cfg, int(cfg.model_dim), args.train_routing)
        start = time.perf_counter()
        loss = train_reader(params, head, logits, train, args.steps, args.lr)
        for suffix, set_up in readings:
            set_up()
            scores[name + suffix] = {}
            with torch.no_grad():
                for split, batches in splits.items():
                    predicted = [p for scene, _ in batches for p in head.predict_from_logits(logits(scene))]
                    scores[name + suffix][split] = slot_accuracy(
                        predicted, [label for _, labels in batches for label in labels]
                    )
        print(
            f"{name}: {args.steps} steps in {time.perf_counter() - start:.0f} s, final slot CE {loss:.3f}", flush=True
        )
    for split, batches in splits.items():
        truth = [label for _, labels in batches for label in labels]
        base = slot_accuracy([majority] * len(truth), truth)
        names = list(scores)
        print(f"\n{split} split, slot accuracy % ({len(truth)} samples; majority of the training split):")
        width = max(16, *(len(n) for n in names))
        print(f"  {'slot':20s} {'majority':>9s} " + " ".join(f"{n:>{width}s}" for n in names))
        for slot in (*SLOTS, "mean"):
            print(
                f"  {slot:20s} {100 * base[slot]:9.1f} "
                + " ".join(f"{100 * scores[n][split][slot]:{width}.1f}" for n in names)
            )


if __name__ == "__main__":
    main()
