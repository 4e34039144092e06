"""How fast a randomly initialised LLM learns to read scene tokens, with the encoders taken out.

The scene tokens are oracles: one learned embedding per true slot value (ten tokens per sample), so
what is measured is only the LLM's side (prompt layout, size, learning rate). Trains on an OR-C2P
manifest, then greedy-decodes the validation split and prints the text CE and the slot accuracy.

    .venv/bin/python benchmarks/diagnostics/llm_reading.py --data-dir data --steps 150
    .venv/bin/python benchmarks/diagnostics/llm_reading.py --data-dir data --steps 150 \
        llm.system_prompt=null llm.instruction=null          # the full default prompt
"""

from __future__ import annotations

import argparse
import collections
import time


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data-dir", required=True, help="folder holding orc2p/ (the builder's output)")
    parser.add_argument("--steps", type=int, default=150)
    parser.add_argument("--lr", type=float, default=2e-3)
    parser.add_argument("--val-batches", type=int, default=4)
    parser.add_argument(
        "overrides", nargs="*", help="Hydra overrides of conf/train.yaml (+experiment=wild_drive_tiny applied first)"
    )
    args = parser.parse_args()

    import torch
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    from wild_drive import registry
    from wild_drive.batch import SLOTS
    from wild_drive.build.qa import default_spec, parse_caption
    from wild_drive.config import config_dir
    from wild_drive.models.heads.base import slot_targets
    from wild_drive.plugins import discover
    from wild_drive.training.datamodule import ORC2PDataModule

    torch.manual_seed(0)
    discover(None)
    with initialize_config_dir(config_dir=config_dir(), version_base="1.3"):
        cfg = compose(
            "train", overrides=["+experiment=wild_drive_tiny", f"paths.data_dir={args.data_dir}", *args.overrides]
        )
    data = ORC2PDataModule(**OmegaConf.to_container(cfg.data, resolve=True), seed=0)
    data.setup("fit")
    llm = registry.build("llm", cfg.llm)
    vocab = default_spec().vocab
    oracle = torch.nn.ModuleList(torch.nn.Embedding(len(vocab[slot]), llm.hidden_size) for slot in SLOTS)

    def tokens(labels):  # (B, 10, hidden)
        index = slot_targets(labels, vocab)
        return torch.stack([oracle[i](index[:, i]) for i in range(len(SLOTS))], dim=1)

    optimiser = torch.optim.AdamW([*llm.trainable_parameters(), *oracle.parameters()], lr=args.lr, weight_decay=0.01)
    start, step = time.perf_counter(), 0
    while step < args.steps:
        for batch in data.train_dataloader():
            prefix = tokens(batch.labels)
            loss = llm(prefix, torch.ones(prefix.shape[:2], dtype=torch.bool), list(batch.caption)).loss
            optimiser.zero_grad()
            loss.backward()
            optimiser.step()
            step += 1
            if step % 25 == 0:
                print(f"step {step}: text CE {loss.item():.3f} ({time.perf_counter() - start:.0f} s)", flush=True)
            if step >= args.steps:
                break
    llm.eval()
    correct, total = collections.Counter(), 0
    with torch.no_grad():
        for _, batch in zip(range(args.val_batches), data.val_dataloader()):
            prefix = tokens(batch.labels)
            texts, _ = llm.generate(prefix, torch.ones(prefix.shape[:2], dtype=torch.bool), max_new_tokens=96)
            for text, labels in zip(texts, batch.labels):
                parsed = parse_caption(text, strict=False)
                total += 1
                correct.update(slot for slot in SLOTS if parsed.get(slot) == labels[slot])
    accuracy = {slot: round(correct[slot] / max(total, 1), 2) for slot in SLOTS}
    print(f"validation slot accuracy over {total} samples: {accuracy}")
    print(f"mean slot accuracy: {sum(correct.values()) / max(total, 1) / len(SLOTS):.3f}")


if __name__ == "__main__":
    main()
