"""Component options that left with their code paths (docs/experiments.md, "Options that left"), each with the value
every run had. A checkpoint stores its components' options: one of these at that value is dropped when the model is
rebuilt, so such checkpoints still load; at another value the model it describes no longer exists, and the error says
which option. Options added since (:data:`ADDED`) get, in a checkpoint written before them, the value that reproduces
the model it was trained as."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

RETIRED: dict[tuple[str, str], dict[str, Any]] = {
    ("bridge", "moroformer"): {
        "query_positions": False,
        "proposal_tasks": [],
        "group_embedding": True,
        "projector": "mlp",
        "mask_unavailable_experts": True,
        "sampled_stacked_p": None,
    },
    ("bridge", "qformer"): {"cross_attention_freq": 1},
    ("bridge", "mlp"): {"hidden": None},
}


# options added since (the paper-literal MoRo-Former, issue 47; the prompt layout, issue 50): a checkpoint without the
# key was trained with this value, whatever the option's default is now
ADDED: dict[tuple[str, str], dict[str, Any]] = {
    ("bridge", "moroformer"): {"expert_windows": True, "self_attention": "task"},
    # issue 50: the bridge tokens between the instruction and the questions, as before the option
    **{("llm", name): {"prompt_layout": "paper"} for name in ("qwen2_tiny", "qwen2_5_0_5b", "qwen2_5_3b")},
}


def _plain(value: Any) -> Any:
    return list(value) if isinstance(value, tuple) else value


def without_retired(components: Mapping[str, Any], source: str = "checkpoint") -> dict[str, Any]:
    """``components`` (kind -> ``{name, **options}``) without the retired options at their one value, and with each
    :data:`ADDED` option it lacks at its earlier behaviour; a retired option at another value is a ``ValueError``
    naming ``source``, the component and the option."""
    out = dict(components)
    for kind, name in {**RETIRED, **ADDED}:
        options = out.get(kind)
        if not isinstance(options, Mapping) or options.get("name") != name:
            continue
        kept = dict(options)
        for key, value in RETIRED.get((kind, name), {}).items():
            if key in kept and _plain(kept.pop(key)) != value:
                raise ValueError(
                    f"{source}: {kind} {name!r} has {key}={options[key]!r}, an option that was removed "
                    f"(docs/experiments.md, 'Options that left'); only {key}={value!r} still loads"
                )
        out[kind] = {**ADDED.get((kind, name), {}), **kept}
    return out
