"""Where a trained model loses a caption slot: its own slot heads, before and after the bridge.

A phase-1 checkpoint of an experiment with both auxiliary heads (``wild_drive_tiny``) is read as trained:
``scene_slot_head`` on the fused encoder tokens and ``slot_head`` on the bridge's tokens (what the LLM reads),
each slot's accuracy on ``--split`` beside the training split's majority class. A slot the first head answers
above the majority and the second does not is lost in the bridge; one both miss, in the encoders. The bridge
runs in ``--layout fusion`` (every routed query to the fusion expert, as a phase-2 router on clean input) or
``stacked`` (phase 1's layout). For a MoRo-Former it also prints each task's query collapse
(:func:`wild_drive.models.bridges.diagnostics.query_collapse` of the fusion expert's decoded queries: 1 = the
task's queries vary together, so the task reads one pooled view of the scene). With an obstacle head
(``obstacle_head``) it also prints the obstacle direction and distance that the head's decoded location gives
(:func:`wild_drive.synth.labels.location_bins` of ``locate``; the other slots are not its to answer, ``-``).

    .venv/bin/python benchmarks/diagnostics/head_reading.py --ckpt RUN/train/phase1/checkpoints/last.ckpt --data-dir DATA [--confusion obstacle]
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: the shared helpers (common.py)

from common import always_fusion, checkpoint_parser, encode_split, tiny_config


def main() -> None:
    parser = checkpoint_parser(__doc__, "a phase-1 checkpoint with slot_head and scene_slot_head")
    parser.add_argument("--layout", choices=("fusion", "stacked"), default="fusion")
    parser.add_argument(
        "--confusion",
        action="append",
        default=[],
        metavar="SLOT",
        help="also print each head's confusion {true value: {answer: count}} for SLOT (repeatable)",
    )
    args = parser.parse_args()

    import torch

    from wild_drive.batch import SLOTS
    from wild_drive.metrics.captions import majority_labels, slot_accuracy, slot_confusion
    from wild_drive.models.bridges.diagnostics import query_collapse
    from wild_drive.models.bridges.moroformer import FUSION_EXPERT
    from wild_drive.plugins import discover
    from wild_drive.synth.labels import location_bins
    from wild_drive.training.evaluate import load_module

    unknown = sorted(set(args.confusion) - set(SLOTS))
    if unknown:
        parser.error(f"--confusion: unknown slots {unknown}; the slots are {list(SLOTS)}")
    discover(None)
    cfg = tiny_config(args.data_dir)
    model = load_module(args.ckpt).model.eval()
    if model.slot_head is None or model.scene_slot_head is None or model.llm is None:
        raise SystemExit(f"{args.ckpt}: the model needs an LLM, a slot_head and a scene_slot_head to be read here")
    if model.routed and args.layout == "fusion":
        always_fusion(model.bridge)
    else:
        model.set_routing("all")

    encoded = encode_split(model, cfg, args.split)
    majority = majority_labels(label for _, labels in encode_split(model, cfg, "training") for label in labels)
    encoder_side, bridge_side, located, truth, decoded = [], [], [], [], []
    with torch.no_grad():
        for scene, labels in encoded:
            encoder_side += model.scene_slot_head.predict(
                scene.fused_tokens, scene.fused_valid, positions=scene.token_positions()
            )
            if model.routed:  # decode once: the collapse reads the queries, the slot head the tokens made of them
                routed = model.bridge.route_and_decode(scene)
                decoded.append(routed.expert_outputs[:, FUSION_EXPERT])  # (B, Q, C)
                bridged = model.bridge.output(routed)
            else:
                bridged = model.bridge(scene)
            bridge_side += model.slot_head.predict(bridged.tokens, bridged.mask, bridged.token_task)
            if model.obstacle_head is not None:  # (B, 2) x, y of the head's cell, NaN: no obstacle
                located += [location_bins(*xy) for xy in model.obstacle_head.locate(scene).tolist()]
            truth += labels
    answers = {
        "encoder tokens": encoder_side,
        f"bridge tokens, {args.layout}": bridge_side,
    }  # scene_slot_head, slot_head
    if located:
        answers["obstacle head's location"] = located
    answers["majority class"] = [majority] * len(truth)
    rows = {name: slot_accuracy(given, truth) for name, given in answers.items()}

    def answered(name: str, slot: str) -> bool:  # the obstacle head answers the direction and distance only
        return name != "obstacle head's location" or slot in located[0]

    print(f"{args.split} slot accuracy over {len(truth)} samples:")
    print(f"  {'slot':20s} " + " ".join(f"{name[:24]:>24s}" for name in rows))
    for slot in (*SLOTS, "mean"):
        print(
            f"  {slot:20s} "
            + " ".join(
                f"{100 * scores[slot]:24.1f}" if answered(name, slot) else f"{'-':>24s}"
                for name, scores in rows.items()
            )
        )
    tables = (
        {name: slot_confusion(given, truth) for name, given in answers.items() if name != "majority class"}
        if args.confusion
        else {}
    )
    for slot in args.confusion:
        for name, table in tables.items():
            if answered(name, slot):
                print(f"{slot} confusion, {name}: {table[slot]}")
    if decoded:
        collapse = query_collapse(torch.cat(decoded), model.bridge.task_of_query)
        print(
            "query collapse of the fusion expert (1 = a task's queries vary together): "
            + ", ".join(f"{task} {float(value):.3f}" for task, value in zip(model.bridge.tasks, collapse))
        )


if __name__ == "__main__":
    main()
