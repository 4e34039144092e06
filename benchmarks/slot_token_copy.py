"""Whether a trained LLM puts the slot tokens into words: its text loss and its captions with the true values' tokens
and with the head's.

For a checkpoint whose slot head writes the LLM's slot tokens (``llm_tokens``), the teacher-forced text loss ``L_text``
on the first ``--batches`` batches of ``--split`` is computed twice on the same bridge tokens: with every slot token
the true value's embedding (as training writes them with ``token_teacher_forcing: 1.0``) and with the head's own
answers (as prediction writes them). An LLM that copies the tokens has a much lower loss with the true values; one
that ignores them has about the same loss both ways.

``--captions``: the same batches also greedy-decoded both ways, in the checkpoint's evaluation routing (as
``python -m wild_drive.eval`` decodes them), and per slot: the captions' accuracy with the true values' tokens, with the
head's own, and how often the captions with the head's tokens say the head's value ("copied"). An LLM that copies a
slot writes it at ~100 % with the true tokens and copies it at ~100 %; below that, it reads the slot (also) elsewhere,
e.g. in the bridge tokens.

    .venv/bin/python benchmarks/slot_token_copy.py --ckpt RUN/train/phase1/checkpoints/last.ckpt --data-dir DATA --split training
    .venv/bin/python benchmarks/slot_token_copy.py --ckpt RUN/train/phase2/checkpoints/last.ckpt --data-dir DATA --captions --batches 9
"""

from __future__ import annotations

from bridge_reading import checkpoint_parser, tiny_config

TRUE, OWN = "true values' tokens", "the head's own tokens"


def slot_prefixes(model, scene, truth):
    """``({TRUE: (B, N, C), OWN: (B, N, C)}, (B, N) mask, the head's logits)``: the LLM's prefix (bridge tokens in the
    bridge's current routing, then the slot tokens) with the head's own answers and with the true values ``truth (B, S)``
    in the last S tokens."""
    own, logits = model.with_slot_tokens(scene, model.bridge(scene))  # eval mode: the head's answers
    forced = own.tokens.clone()
    forced[:, -truth.shape[1]:] = model.token_head.true_tokens(truth.to(logits[0].device)).to(forced.dtype)
    return {TRUE: forced, OWN: own.tokens}, own.mask, logits


def main() -> None:
    parser = checkpoint_parser(__doc__, "a checkpoint whose slot head writes the LLM's slot tokens (llm_tokens)")
    parser.add_argument("--batches", type=int, default=4)
    parser.add_argument("--captions", action="store_true", help="also decode the captions both ways (per-slot copy)")
    args = parser.parse_args()

    import collections

    import torch
    from omegaconf import OmegaConf

    from wild_drive.batch import SLOTS
    from wild_drive.build.qa import parse_caption
    from wild_drive.models.heads.base import slot_targets
    from wild_drive.plugins import discover
    from wild_drive.training.datamodule import ORC2PDataModule
    from wild_drive.training.evaluate import load_module

    discover(None)
    module = load_module(args.ckpt)
    model = module.model.eval()
    head = model.token_head
    if head is None or model.llm is None:
        raise SystemExit(f"{args.ckpt}: no slot head writes the LLM's slot tokens (llm_tokens=false)")
    cfg = tiny_config(args.data_dir)
    data = ORC2PDataModule(**OmegaConf.to_container(cfg.data, resolve=True), seed=0, test_split=args.split)
    data.setup("test")
    losses = {TRUE: [], OWN: []}
    right = {TRUE: collections.Counter(), OWN: collections.Counter()}
    copied, samples = collections.Counter(), 0
    with torch.no_grad():
        for index, batch in enumerate(data.test_dataloader()):
            if index == args.batches:
                break
            truth = slot_targets(batch.labels, head.vocab)  # (B, S)
            scene = model.encode(batch)  # the encoders do not depend on the routing: once for both layouts
            model.set_routing("all")  # the loss in the stacked layout
            tokens, mask, _ = slot_prefixes(model, scene, truth)
            for name in losses:
                losses[name].append(float(model.llm(tokens[name], mask, list(batch.caption)).loss))
            if not args.captions:
                continue
            model.set_routing(module.routing["eval"])  # the captions as the evaluation decodes them
            tokens, mask, logits = slot_prefixes(model, scene, truth)
            answers = head.predict_from_logits(logits)  # B x {slot: value}
            for name in right:
                texts, _ = model.llm.generate(tokens[name], mask, max_new_tokens=module.max_new_tokens)
                for text, labels, said in zip(texts, batch.labels, answers):
                    parsed = parse_caption(text, strict=False)  # None where a slot is unreadable
                    right[name].update(slot for slot in SLOTS if parsed.get(slot) == labels[slot])
                    if name == OWN:
                        copied.update(slot for slot in SLOTS if parsed.get(slot) == said[slot])
            samples += batch.size
    for name, values in losses.items():
        print(f"{args.split}, {len(values)} batches: L_text with {name}: {sum(values) / len(values):.3f}")
    if args.captions:
        print(f"{args.split}, {samples} samples: the captions' slot accuracy (%) with the {TRUE} and with {OWN}, and "
              "how often the latter say the head's value")
        print(f"  {'slot':20s} {'true tokens':>12s} {'own tokens':>12s} {'copied':>8s}")
        for slot in SLOTS:
            print(f"  {slot:20s} {100 * right[TRUE][slot] / samples:12.1f} {100 * right[OWN][slot] / samples:12.1f} "
                  f"{100 * copied[slot] / samples:8.1f}")


if __name__ == "__main__":
    main()
