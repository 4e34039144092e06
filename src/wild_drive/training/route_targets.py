"""Phase-2 routing targets (``phase.route_target``).

- ``availability`` (the paper, section III-D): every routed query of a sample gets the expert of the modalities it has
  (LiDAR-only -> LiDAR, camera-only -> camera, both -> fusion).
- ``loss`` (not in the paper): per routed task, the expert whose tokens give the frozen LLM the lowest text loss on that
  task's answer, given the caption before it: every routed query to that expert, the answer scored teacher-forced
  (``text_log_likelihood``). An expert whose modality the sample lacks is never a target. So darkness, fog or a sparse
  LiDAR, not only a missing sensor, can move a task's queries, which the availability labels cannot teach.
"""

from __future__ import annotations

import torch

from wild_drive.batch import TASKS, Batch

ROUTE_TARGETS = ("availability", "loss")


@torch.no_grad()
def loss_route_targets(model, batch: Batch, routed) -> torch.Tensor:
    """``(B, T_r)`` long: per sample and routed task (the bridge's ``routed_tasks`` order), the expert with the highest
    log-likelihood of that task's answer; ``routed``: the batch's decoded queries (``MoRoFormer.route_and_decode``)."""
    from wild_drive.build.qa import default_spec, render_answer
    from wild_drive.models.bridges.moroformer import EXPERTS

    bridge, spec = model.bridge, default_spec()
    answers = {t: [render_answer(t, labels, spec) for labels in batch.labels] for t in TASKS}
    scored = []  # per routed task: (given, text), the same for every expert
    for task in bridge.routed_tasks:
        earlier = TASKS[: TASKS.index(task)]
        given = [spec.separator.join(answers[t][i] for t in earlier) for i in range(batch.size)]
        text = [(spec.separator if earlier else "") + answers[task][i] for i in range(batch.size)]
        scored.append((given, text))
    scores = []  # per expert: (B, T_r)
    for expert in range(len(EXPERTS)):
        tokens = bridge.with_expert(routed, expert)
        scores.append(
            torch.stack(
                [
                    model.llm.text_log_likelihood(tokens.tokens, tokens.mask, text, given=given)
                    for given, text in scored
                ],
                dim=1,
            )
        )  # (B, T_r)
    scores = torch.stack(scores, dim=-1)  # (B, T_r, 3)
    scores = scores.masked_fill(~routed.available[:, None, :], float("-inf"))
    return scores.argmax(-1)


def per_query_targets(route_task: torch.Tensor, routed_tasks, targets: torch.Tensor) -> torch.Tensor:
    """``targets (B, T_r)`` in ``routed_tasks`` order -> ``(B, Q_r)``: each routed query's task's target (``route_task
    (Q_r,)``, the TASKS index of each routed query), for ``module.route_loss``."""
    column = torch.tensor([list(routed_tasks).index(TASKS[t]) for t in route_task.tolist()], device=targets.device)
    return targets[:, column]
