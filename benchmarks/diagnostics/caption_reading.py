"""Where the LLM loses a caption slot: its greedy captions against its teacher-forced reading of the same tokens.

For every sample of ``--split`` and every slot, each value of the slot's vocabulary is scored by the LLM's
log-likelihood of the caption up to that value (the true answers before it, ``wild_drive.build.qa.caption_prefix``;
``QwenBackbone.text_log_likelihood``), on the bridge tokens of the checkpoint's own evaluation layout; the most
likely value is the teacher-forced answer. Printed per slot beside the greedy captions' accuracy and the training
split's majority class. A slot that ``benchmarks/diagnostics/head_reading.py`` finds on the bridge tokens and this finds at
the majority in both columns is lost in the LLM's reading; one read teacher-forced but not in the captions, in
decoding (an earlier wrong answer leads the later ones). The teacher-forced answer knows the true earlier slots,
so slots that follow from them (the obstacle's direction and distance after "Obstacle: none") read higher.

    .venv/bin/python benchmarks/diagnostics/caption_reading.py --ckpt RUN/train/phase2/checkpoints/last.ckpt --data-dir DATA
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: the shared helpers (common.py)

from common import captioning_checkpoint, checkpoint_parser


def main() -> None:
    parser = checkpoint_parser(__doc__, "a checkpoint of an experiment with an LLM")
    args = parser.parse_args()

    import torch

    from wild_drive.batch import SLOTS
    from wild_drive.build.qa import caption_prefix, default_spec, parse_caption
    from wild_drive.metrics.captions import majority_labels, slot_accuracy
    from wild_drive.training.report import read_manifest_labels

    module, data = captioning_checkpoint(args.ckpt, args.data_dir, args.split)
    model, spec = module.model, default_spec()
    # every slot's candidates of one sample in one batch: (slot, value) pairs
    candidates = [(slot, value) for slot in SLOTS for value in spec.vocab[slot]]

    start = time.perf_counter()
    greedy, forced, truth = [], [], []
    with torch.no_grad():
        for batch in data.test_dataloader():
            texts, _, bridged = model.predict(batch, max_new_tokens=module.max_new_tokens)
            greedy += [parse_caption(text, spec, strict=False) for text in texts]
            for i, labels in enumerate(batch.labels):
                prefixes = [caption_prefix({**labels, slot: value}, slot, spec) for slot, value in candidates]
                n = len(prefixes)
                scores = model.llm.text_log_likelihood(
                    bridged.tokens[i : i + 1].expand(n, -1, -1), bridged.mask[i : i + 1].expand(n, -1), prefixes
                )  # (n,)
                best: dict[str, tuple[float, str]] = {}
                for (slot, value), score in zip(candidates, scores.tolist()):
                    if slot not in best or score > best[slot][0]:
                        best[slot] = (score, value)
                forced.append({slot: value for slot, (_, value) in best.items()})
            truth += list(batch.labels)
    majority = majority_labels(read_manifest_labels(data.manifest("training")))
    rows = {
        "greedy captions": slot_accuracy(greedy, truth),
        "teacher-forced": slot_accuracy(forced, truth),
        "majority class": slot_accuracy([majority] * len(truth), truth),
    }
    print(f"{args.split} slot accuracy over {len(truth)} samples ({time.perf_counter() - start:.0f} s):")
    print(f"  {'slot':20s} " + " ".join(f"{name:>16s}" for name in rows))
    for slot in (*SLOTS, "mean"):
        print(f"  {slot:20s} " + " ".join(f"{100 * scores[slot]:16.1f}" for scores in rows.values()))


if __name__ == "__main__":
    main()
