"""Whether a trained LLM puts the slot tokens into words: its text loss with the true values' tokens and with the head's.

For a checkpoint whose slot head writes the LLM's slot tokens (``llm_tokens``), the teacher-forced text loss ``L_text``
on the first ``--batches`` batches of ``--split`` is computed twice on the same bridge tokens: with every slot token
the true value's embedding (as training writes them with ``token_teacher_forcing: 1.0``) and with the head's own
answers (as prediction writes them). An LLM that copies the tokens has a much lower loss with the true values; one
that ignores them has about the same loss both ways.

    .venv/bin/python benchmarks/slot_token_copy.py --ckpt RUN/train/phase1/checkpoints/last.ckpt --data-dir DATA --split training
"""

from __future__ import annotations

from bridge_reading import checkpoint_parser, tiny_config


def main() -> None:
    parser = checkpoint_parser(__doc__, "a checkpoint whose slot head writes the LLM's slot tokens (llm_tokens)")
    parser.add_argument("--batches", type=int, default=4)
    args = parser.parse_args()

    import torch
    from omegaconf import OmegaConf

    from wild_drive.models.heads.base import slot_targets
    from wild_drive.plugins import discover
    from wild_drive.training.datamodule import ORC2PDataModule
    from wild_drive.training.evaluate import load_module

    discover(None)
    model = load_module(args.ckpt).model.eval()
    head = model.token_head
    if head is None or model.llm is None:
        raise SystemExit(f"{args.ckpt}: no slot head writes the LLM's slot tokens (llm_tokens=false)")
    model.set_routing("all")
    cfg = tiny_config(args.data_dir)
    data = ORC2PDataModule(**OmegaConf.to_container(cfg.data, resolve=True), seed=0, test_split=args.split)
    data.setup("test")
    losses = {"true values' tokens": [], "the head's own tokens": []}
    with torch.no_grad():
        for index, batch in enumerate(data.test_dataloader()):
            if index == args.batches:
                break
            scene = model.encode(batch)
            bridged = model.bridge(scene)
            own, logits = model.with_slot_tokens(scene, bridged)  # eval mode: the head's answers
            truth = slot_targets(batch.labels, head.vocab).to(logits[0].device)  # (B, S)
            forced = own.tokens.clone()
            forced[:, -truth.shape[1]:] = head.true_tokens(truth).to(forced.dtype)  # the last S tokens: the slots'
            for name, tokens in (("true values' tokens", forced), ("the head's own tokens", own.tokens)):
                losses[name].append(float(model.llm(tokens, own.mask, list(batch.caption)).loss))
    for name, values in losses.items():
        print(f"{args.split}, {len(values)} batches: L_text with {name}: {sum(values) / len(values):.3f}")


if __name__ == "__main__":
    main()
