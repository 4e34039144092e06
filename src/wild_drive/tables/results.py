"""The results page (``docs/results.md``): what ran and how long, the paper's claims checked, then every table."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

from wild_drive.tables.claims import to_markdown, verdicts
from wild_drive.tables.collect import Line


def results_page(
    header: Sequence[str],
    times: Sequence[str],
    lines: Mapping[str, Sequence[Line]],
    tables: Sequence[str],
    plots: Sequence[Path] = (),
) -> str:
    """``header``: the tables' header notes (command, runs, seeds); ``times``: a line per seed; ``lines``: each table's
    collected lines; ``tables``: each table's Markdown; ``plots``: paths of the tables' plots, relative to the page."""
    found = verdicts(lines)
    held = sum(v.status == "held" for v in found)
    out = [
        "# Results",
        "",
        *(f"{note}  " for note in header),
        "",
        "## Time",
        "",
        "Wall time of the suite's jobs (`RUNS/timings.jsonl`):",
        "",
        *(f"- {t}" for t in times),
        "",
        "## The paper's claims here",
        "",
        f"{held} of {len(found)} held. A claim holds when every comparison it makes does (mean over the seeds; "
        "'within one std' marks a margin no larger than the spread over seeds).",
        "",
        to_markdown(found),
        "## Tables",
        "",
        *(f"![{p.stem}]({p.as_posix()})" for p in plots),
        "",
        *tables,
    ]
    return "\n".join(out)
