"""Would another decision rule over the LLM's own answer distribution answer a task's slots better than greedy?

For every sample of ``--split``, the greedy caption is decoded as in evaluation; then each combination of
``--task``'s slot values that the training split holds (for the obstacle: ``none, none, none`` or a class with a
side and a distance) is scored by the LLM's log-likelihood of that task's answer sentence after the caption's own
earlier answers (``QwenBackbone.text_log_likelihood(..., given=...)``, the checkpoint's bridge tokens). Softmax
over the combinations gives the LLM's posterior of the sentence. Printed per slot of the task, beside the greedy
captions' accuracy:

- joint MAP: the most likely sentence (what an exhaustive beam search would write);
- slot MBR: minimum Bayes risk under the benchmark's metric, the sentence with the highest expected number of
  correct slots (the sum of each value's marginal). Greedy decoding picks the obstacle class before its side and
  distance, so "none" can win over eight classes that share the mass, and "none" decides the two slots after it;
  this rule weighs all three.

For a task whose sentences include the all-"none" one (the obstacle), the posterior of that sentence is printed too, for
the samples whose true answer is "none" and for the others; ``--confusion`` prints each rule's confusion of the
task's slots (``{true value: {answer: count}}``).

    .venv/bin/python benchmarks/slot_mbr.py --ckpt RUN/train/phase2/checkpoints/last.ckpt --data-dir DATA [--task obstacle] [--confusion]
"""

from __future__ import annotations

import time

from bridge_reading import captioning_checkpoint, checkpoint_parser


def main() -> None:
    parser = checkpoint_parser(__doc__, "a checkpoint of an experiment with an LLM")
    parser.add_argument("--task", default="obstacle", help="the OR-C2P task whose answer sentence is re-decided")
    parser.add_argument("--confusion", action="store_true", help="print each rule's confusion of the task's slots")
    args = parser.parse_args()

    import json
    import statistics

    import torch

    from wild_drive.batch import TASKS
    from wild_drive.build.qa import default_spec, parse_caption, render_answer
    from wild_drive.metrics.captions import slot_accuracy, slot_confusion
    from wild_drive.training.report import read_manifest_labels

    module, data = captioning_checkpoint(args.ckpt, args.data_dir, args.split)
    model, spec = module.model, default_spec()
    slots = spec.task_slots(args.task)
    earlier = TASKS[: TASKS.index(args.task)]
    combos = sorted({tuple(labels[s] for s in slots) for labels in read_manifest_labels(data.manifest("training"))})
    sentences = [render_answer(args.task, dict(zip(slots, combo)), spec) for combo in combos]
    sentences = [spec.separator + text for text in sentences] if earlier else sentences
    needed, n = [s for t in earlier for s in spec.task_slots(t)], len(sentences)
    nothing = combos.index(("none",) * len(slots)) if ("none",) * len(slots) in combos else None
    nothing_posterior = {True: [], False: []}  # true answer all "none" -> that sentence's posterior per sample

    start = time.perf_counter()
    decided = {"greedy captions": [], "joint MAP": [], "slot MBR": []}
    truth, skipped = [], 0
    with torch.no_grad():
        for batch in data.test_dataloader():
            texts, _, bridged = model.predict(batch, max_new_tokens=module.max_new_tokens)
            for i, text in enumerate(texts):
                greedy = parse_caption(text, spec, strict=False)
                truth.append(batch.labels[i])
                decided["greedy captions"].append(greedy)
                if any(greedy.get(s) is None for s in needed):  # no readable earlier answers to condition on
                    skipped += 1
                    decided["joint MAP"].append(greedy)
                    decided["slot MBR"].append(greedy)
                    continue
                given = spec.separator.join(render_answer(t, greedy, spec) for t in earlier)
                scores = model.llm.text_log_likelihood(bridged.tokens[i:i + 1].expand(n, -1, -1),
                                                       bridged.mask[i:i + 1].expand(n, -1), sentences, given=given)
                posterior = torch.softmax(scores, dim=0).tolist()  # (n,) over the combinations
                if nothing is not None:
                    nothing_posterior[all(truth[-1][s] == "none" for s in slots)].append(posterior[nothing])
                marginals = [{} for _ in slots]
                for combo, p in zip(combos, posterior):
                    for k, value in enumerate(combo):
                        marginals[k][value] = marginals[k].get(value, 0.0) + p
                expected = [sum(marginals[k][v] for k, v in enumerate(combo)) for combo in combos]
                for rule, index in (("joint MAP", max(range(n), key=scores.__getitem__)),
                                    ("slot MBR", max(range(n), key=expected.__getitem__))):
                    decided[rule].append({**greedy, **dict(zip(slots, combos[index]))})
    rows = {name: slot_accuracy(answers, truth) for name, answers in decided.items()}
    print(f"{args.split}, task {args.task!r}: {len(combos)} sentences from the training split, {len(truth)} samples "
          f"({skipped} without readable earlier answers keep their greedy one), {time.perf_counter() - start:.0f} s")
    print(f"  {'slot':20s} " + " ".join(f"{name:>16s}" for name in rows))
    for slot in (*slots, "mean"):
        print(f"  {slot:20s} " + " ".join(f"{100 * scores[slot]:16.1f}" for scores in rows.values()))
    for absent, values in nothing_posterior.items():
        if len(values) >= 2:
            deciles = " ".join(f"{q:.2f}" for q in statistics.quantiles(values, n=10))
            print(f"posterior of the all-none sentence, {len(values)} samples whose true answer is "
                  f"{'none' if absent else 'not none'}: mean {statistics.mean(values):.3f}, max {max(values):.3f}, deciles {deciles}")
    if args.confusion:
        for name, answers in decided.items():
            table = slot_confusion(answers, truth)
            for slot in slots:
                print(f"{name}, {slot}: {json.dumps(table[slot])}")


if __name__ == "__main__":
    main()
