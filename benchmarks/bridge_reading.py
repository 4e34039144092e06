"""How fast a fresh bridge learns the caption slots from frozen encoder tokens, with the LLM taken out.

The camera / LiDAR encoders come from a phase-1 checkpoint and are frozen; their tokens for the training
and test splits are computed once. Then either a fresh bridge plus the auxiliary slot head on its tokens
(``--reader bridge``), or the slot head alone on the fused encoder tokens (``--reader encoders``, with
``--positions`` the head adds each token's grid cell), trains for ``--steps`` steps and the per-slot test
accuracy is printed next to the majority class. So what is measured is how much of each slot the encoders
carry and how much of it a bridge passes on within a number of steps. A checkpoint with an obstacle head gives the
encoded scenes its heatmap (``WildDrive.obstacle_heatmap``), so a fresh MoRo-Former can be read with
``bridge.proposal_tasks=[obstacle]``.

MoRo-Former: ``--train-routing`` is the phase-1 training layout (``all``: stacked, ``sampled``: the
default recipe's); ``--eval-layout fusion`` reads the test split the way a trained phase-2 router does on
clean input (every routed query to the fusion expert; ``routing_share`` in the eval metrics), ``stacked``
as phase 1's validation does. ``--eval-split training`` reads the training split instead of the test one: a
slot that a reader fits there but not on the test split is memorised, one it misses on both is not learned.
``--located`` (encoders reader, a checkpoint with an obstacle head): the head also gets where the checkpoint's
obstacle head puts the obstacle, as the probability of each obstacle direction and distance bin (its softmax summed
over the BEV cells in the bin, "no obstacle" to ``none``); a learned linear map of their logs is added to those two
slots' logits. So it measures whether that located answer adds to what the pooled tokens say.

    .venv/bin/python benchmarks/bridge_reading.py --ckpt RUN/phase1/checkpoints/last.ckpt --data-dir DATA
    .venv/bin/python benchmarks/bridge_reading.py --ckpt ... --data-dir DATA --reader encoders --positions [--located]
    .venv/bin/python benchmarks/bridge_reading.py --ckpt ... --data-dir DATA bridge.compressed_tokens=4
"""

from __future__ import annotations

import argparse
import time


def checkpoint_parser(doc: str, ckpt_help: str) -> argparse.ArgumentParser:
    """The arguments of the scripts that read a trained checkpoint on a split (head_reading, caption_reading)."""
    parser = argparse.ArgumentParser(description=doc.splitlines()[0])
    parser.add_argument("--ckpt", required=True, help=ckpt_help)
    parser.add_argument("--data-dir", required=True, help="folder holding orc2p/ (the builder's output)")
    parser.add_argument("--split", choices=("testing", "validation", "training"), default="testing")
    return parser


def tiny_config(data_dir: str, *overrides: str):
    """``conf/train.yaml`` with ``+experiment=wild_drive_tiny`` on ``data_dir`` (its data settings, heads)."""
    from hydra import compose, initialize_config_dir

    from wild_drive.config import config_dir

    with initialize_config_dir(config_dir=config_dir(), version_base="1.3"):
        return compose("train", overrides=["+experiment=wild_drive_tiny", f"paths.data_dir={data_dir}", *overrides])


def captioning_checkpoint(ckpt: str, data_dir: str, split: str):
    """``(module, data)``: a trained checkpoint with an LLM in its evaluation routing, in eval mode, and the
    ``split`` of ``data_dir`` as a set-up test datamodule (``wild_drive_tiny``'s data settings)."""
    from omegaconf import OmegaConf

    from wild_drive.plugins import discover
    from wild_drive.training.datamodule import ORC2PDataModule
    from wild_drive.training.evaluate import load_module

    discover(None)
    module = load_module(ckpt).eval()
    if module.model.llm is None:
        raise SystemExit(f"{ckpt}: the model has no LLM to read")
    module.model.set_routing(module.routing["eval"])
    data = ORC2PDataModule(**OmegaConf.to_container(tiny_config(data_dir).data, resolve=True), seed=0, test_split=split)
    data.setup("test")
    return module, data


def encode_split(model, cfg, split: str) -> list:
    """``[(SceneFeatures, labels)]`` per batch of ``split``, from the frozen encoders."""
    import torch
    from omegaconf import OmegaConf

    from wild_drive.training.datamodule import ORC2PDataModule

    data = ORC2PDataModule(**OmegaConf.to_container(cfg.data, resolve=True), seed=0, test_split=split)
    data.setup("test")
    with torch.no_grad():
        encoded = [(model.encode(batch), list(batch.labels)) for batch in data.test_dataloader()]
        for scene, _ in encoded:
            scene.bev_heatmap = model.obstacle_heatmap(scene)  # for a fresh bridge with proposal_tasks
        return encoded


LOCATED_SLOTS = ("obstacle_direction", "obstacle_distance")


def located_bin_maps(scene, vocab) -> dict:
    """``{slot: (N_l + 1, |vocab_slot|)}`` one-hot: the direction / distance bin of each BEV cell's centre, and
    ``none`` for the obstacle head's last entry ("no obstacle"); the same for every batch of a grid, for ``--located``."""
    import torch

    from wild_drive.models.encoders.base import bev_index_to_metric
    from wild_drive.synth.labels import location_bins

    cells = scene.lidar_grid[0] * scene.lidar_grid[1]
    centres = bev_index_to_metric(torch.arange(cells), scene.lidar_grid, scene.point_cloud_range, scene.bev_cell)
    bins = [location_bins(x, y) for x, y in centres.tolist()] + [location_bins(float("nan"), float("nan"))]
    maps = {}
    for slot in LOCATED_SLOTS:
        maps[slot] = torch.zeros(cells + 1, len(vocab[slot]))
        maps[slot][torch.arange(cells + 1), torch.tensor([vocab[slot].index(b[slot]) for b in bins])] = 1.0
    return maps


def located_log_probs(model, scene, maps) -> dict:
    """``{slot: (B, |vocab_slot|)}`` log-probability of each direction / distance bin under the obstacle head's
    softmax over the BEV cells and "no obstacle" (``maps``: :func:`located_bin_maps`)."""
    import torch

    with torch.no_grad():
        probs = model.obstacle_head(scene).float().softmax(1)  # (B, N_l + 1)
    return {slot: (probs @ to_value).clamp(min=1e-4).log() for slot, to_value in maps.items()}  # (B, V) each


def always_fusion(bridge) -> None:
    """A router that picks the fusion expert for every routed query (a phase-2 router on clean input)."""
    import torch

    from wild_drive.models.bridges.moroformer import FUSION_EXPERT

    last = bridge.router_head[-1]
    with torch.no_grad():
        last.weight.zero_()
        last.bias.zero_()
        last.bias[FUSION_EXPERT] = 1.0
    bridge.routing = "hard"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ckpt", required=True, help="a phase-1 checkpoint (its encoders are used, frozen)")
    parser.add_argument("--data-dir", required=True, help="folder holding orc2p/ (the builder's output)")
    parser.add_argument("--reader", choices=("bridge", "encoders"), default="bridge")
    parser.add_argument("--positions", action="store_true", help="encoders reader: the head adds token positions")
    parser.add_argument("--located", action="store_true",
                        help="encoders reader: add the obstacle head's direction / distance bins to those slots' logits")
    parser.add_argument("--steps", type=int, default=300)
    parser.add_argument("--lr", type=float, default=2e-3)
    parser.add_argument("--train-routing", choices=("all", "sampled"), default="sampled")
    parser.add_argument("--eval-layout", choices=("fusion", "stacked"), default="fusion")
    parser.add_argument("--eval-split", choices=("testing", "training"), default="testing",
                        help="split the accuracy is read on (training: how well the reader fits)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("overrides", nargs="*", help="Hydra overrides of conf/train.yaml (+experiment=wild_drive_tiny applied first)")
    args = parser.parse_args()

    import torch
    from omegaconf import OmegaConf

    from wild_drive import registry
    from wild_drive.batch import SLOTS
    from wild_drive.metrics.captions import majority_labels, slot_accuracy
    from wild_drive.plugins import discover
    from wild_drive.training.evaluate import load_module

    discover(None)
    cfg = tiny_config(args.data_dir, *args.overrides)
    model = load_module(args.ckpt).model.eval()
    if args.located and (args.reader != "encoders" or model.obstacle_head is None):
        parser.error("--located reads the checkpoint's obstacle head beside the encoder tokens: it needs --reader "
                     "encoders and a checkpoint with an obstacle_head")
    start = time.perf_counter()
    train = encode_split(model, cfg, "training")
    test = train if args.eval_split == "training" else encode_split(model, cfg, args.eval_split)
    print(f"encoded {sum(len(l) for _, l in train)} training / {sum(len(l) for _, l in test)} {args.eval_split} samples "
          f"({time.perf_counter() - start:.0f} s)")

    torch.manual_seed(args.seed)
    width = int(cfg.model_dim)
    if args.reader == "bridge":
        bridge = registry.build("bridge", cfg.bridge, in_dim=width, d_llm=width)
        head = registry.build("slot_head", cfg.slot_head, in_dim=width)
        params = [*bridge.parameters(), *head.parameters()]
        routed = hasattr(bridge, "router_parameters")

        def read(scene):
            out = bridge(scene)
            return out.tokens, out.mask, out.token_task, None  # token_task: for slot_head.task_aligned=true
    else:
        head_cfg = {**OmegaConf.to_container(cfg.scene_slot_head or {"name": "attention_pool"}), "positions": args.positions}
        head = registry.build("slot_head", head_cfg, in_dim=width)
        params, bridge, routed = list(head.parameters()), None, False

        def read(scene):
            return scene.fused_tokens, scene.fused_valid, None, scene.token_positions() if args.positions else None

    mix = None
    if args.located:  # per located slot a (V, V) map of the obstacle head's bin log-probabilities onto its logits
        mix = torch.nn.ModuleDict({slot: torch.nn.Linear(len(head.vocab[slot]), len(head.vocab[slot]))
                                   for slot in LOCATED_SLOTS})
        params += list(mix.parameters())
        maps = located_bin_maps(train[0][0], head.vocab)
        for scene, _ in (*train, *test):
            scene.located = located_log_probs(model, scene, maps)

    def logits(scene):
        tokens, mask, token_task, positions = read(scene)
        z = head(tokens, mask, token_task, positions)  # S x (B, |vocab_s|)
        for slot in LOCATED_SLOTS if mix is not None else ():
            z[SLOTS.index(slot)] = z[SLOTS.index(slot)] + mix[slot](scene.located[slot])
        return z

    from bridge_fit import train_reader

    if routed:
        bridge.routing = args.train_routing
    train_reader(params, head, logits, train, args.steps, args.lr, report_every=100)

    if bridge is not None:
        bridge.eval()
        if routed and args.eval_layout == "fusion":
            always_fusion(bridge)
        elif routed:
            bridge.routing = "all"
    predicted, truth = [], []
    with torch.no_grad():
        for scene, labels in test:
            predicted.extend(head.predict_from_logits(logits(scene)))
            truth.extend(labels)
    model_scores = slot_accuracy(predicted, truth)
    majority = majority_labels(l for _, labels in train for l in labels)
    majority_scores = slot_accuracy([majority] * len(truth), truth)
    print(f"{args.eval_split} slot accuracy over {len(truth)} samples (reader {args.reader}{', located' if mix is not None else ''}), "
          "majority class (of the training split) in brackets:")
    for slot in (*SLOTS, "mean"):
        print(f"  {slot:20s} {100 * model_scores[slot]:5.1f}  ({100 * majority_scores[slot]:5.1f})")

if __name__ == "__main__":
    main()
