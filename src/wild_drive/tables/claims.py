"""The paper's claims, each checked against the tables' lines: held, failed, or not measured (a row not run or failed).

A claim compares cells of the collected tables (:func:`wild_drive.tables.collect.collect`); each comparison is one
"a better than b" on one column (higher or lower is better): a claim holds when all its comparisons do, fails when one
fails, and is not measured while a row it needs has no value. With
several seeds a comparison whose margin is within the larger standard deviation is said to be so.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

from wild_drive.tables.collect import Cell, Line

HELD, FAILED, NOT_MEASURED = "held", "failed", "not measured"


@dataclass(frozen=True)
class Ref:
    """One cell: the row of ``table`` with this experiment / evaluation / report part, in ``column``."""

    table: str
    experiment: str
    column: str
    evaluation: str = "clean"
    report: str = ""
    label: str = ""  # how the verdict names it (default: the row's label)


@dataclass(frozen=True)
class Comparison:
    better: Ref
    worse: Ref
    higher_is_better: bool = True


@dataclass(frozen=True)
class Claim:
    name: str
    paper: str  # where the paper says it, and what it says
    comparisons: Callable[[], Sequence[Comparison]]


@dataclass(frozen=True)
class Verdict:
    claim: Claim
    status: str
    details: list[str]


def _find(lines: Mapping[str, Sequence[Line]], ref: Ref) -> tuple[Line | None, Cell | None]:
    for line in lines.get(ref.table, ()):
        row = line.row
        if (row.experiment, row.evaluation, row.report) == (ref.experiment, ref.evaluation, ref.report):
            cell = line.cells.get(ref.column)
            return line, cell if cell is not None and cell.mean is not None else None
    return None, None


def _shown(cell: Cell) -> str:
    return f"{cell.mean:.2f}" + (f" ± {cell.std:.2f}" if cell.std is not None else "")


def check(claim: Claim, lines: Mapping[str, Sequence[Line]]) -> Verdict:
    """Each comparison of ``claim`` on ``lines`` (table name -> its lines)."""
    details, outcomes, missing = [], [], []
    for c in claim.comparisons():
        (bl, b), (wl, w) = _find(lines, c.better), _find(lines, c.worse)
        names = [
            r.label or (line.row.label if line is not None else r.experiment)
            for r, line in ((c.better, bl), (c.worse, wl))
        ]
        what = f"{c.better.column}" + ("" if c.better.evaluation == "clean" else f" ({c.better.evaluation})")
        if b is None or w is None:
            outcomes.append(NOT_MEASURED)
            missing += [n for n, cell in zip(names, (b, w)) if cell is None and n not in missing]
            continue
        margin = (b.mean - w.mean) if c.higher_is_better else (w.mean - b.mean)
        ok = margin > 0
        outcomes.append(HELD if ok else FAILED)
        spread = max(s for s in (b.std, w.std, 0.0) if s is not None)
        noise = " (within one std)" if spread and abs(margin) <= spread else ""
        sign = ">" if c.higher_is_better else "<"
        details.append(f"{what}: {names[0]} {_shown(b)} {sign if ok else 'not ' + sign} {names[1]} {_shown(w)}{noise}")
    if missing:
        details.append(f"no value yet for {'; '.join(missing)}")
    # one comparison that fails fails the claim, whatever is still missing; a claim holds only when all are measured
    status = FAILED if FAILED in outcomes or not outcomes else (NOT_MEASURED if NOT_MEASURED in outcomes else HELD)
    return Verdict(claim, status, details)


def _captioning() -> list[Comparison]:
    others = ("qformer_tiny", "lidar_only_tiny", "llava_tiny")
    return [
        Comparison(Ref("captioning", "wild_drive_tiny", col), Ref("captioning", other, col))
        for col in ("B-1", "B-2", "B-4", "BERT-P")
        for other in others
    ]


ABLATION_COLUMNS = ("B-4", "BERT-P", "slot acc. %")  # the paper's Tab. IV has B-1, B-4, BERT-P; slot accuracy is ours


def _moro_over_qformer() -> list[Comparison]:
    return [
        Comparison(Ref("ablation", "wild_drive_tiny", col), Ref("ablation", "qformer_tiny", col))
        for col in ABLATION_COLUMNS
    ]


def _both_sensors() -> list[Comparison]:
    return [
        Comparison(Ref("ablation", "qformer_tiny", col), Ref("ablation", alone, col))
        for col in ABLATION_COLUMNS
        for alone in ("camera_only_tiny", "lidar_only_tiny")
    ]


def _stable_under_failure() -> list[Comparison]:
    """Under each single-sensor failure MoRo-Former's slot accuracy stays above the Q-Former's."""
    return [
        Comparison(
            Ref("bridges", "wild_drive_tiny", "slot acc. %", failure),
            Ref("bridges", "qformer_tiny", "slot acc. %", failure),
        )
        for failure in ("camera_blackout", "lidar_failure")
    ]


def _routing_shift() -> list[Comparison]:
    """Under a failure the working sensor's expert gets a larger share of MoRo-Former's queries than on clean input."""
    out = []
    for failure, working in (("camera_blackout", "LiDAR %"), ("lidar_failure", "camera %")):
        clean = Ref("bridges", "wild_drive_tiny", working, label="clean")
        out.append(Comparison(Ref("bridges", "wild_drive_tiny", working, failure, label=failure), clean))
    return out


def _planning(others: Sequence[str]) -> Callable[[], list[Comparison]]:
    """Wild-Drive's FDE@10s and minADE below each of ``others``' (experiments of the planning table)."""

    def comparisons() -> list[Comparison]:
        return [
            Comparison(Ref("planning", "wild_drive_tiny", col), Ref("planning", other, col), higher_is_better=False)
            for col in ("FDE@10s (m)", "minADE@5")
            for other in others
        ]

    return comparisons


CLAIMS = (
    Claim(
        "Wild-Drive captions best",
        "Sec. V-C, Tab. II: Wild-Drive achieves the best BLEU-1/2/4 and BERT-P among the LLM-based methods",
        _captioning,
    ),
    Claim(
        "MoRo-Former over Q-Former",
        "Sec. V-D, Tab. IV: MoRo-Former over a Q-Former with the same encoders and number of queries",
        _moro_over_qformer,
    ),
    Claim(
        "camera + LiDAR over either alone",
        "Sec. V-D, Tab. IV: removing the camera or the LiDAR branch drops BLEU and BERT-P",
        _both_sensors,
    ),
    Claim(
        "more stable under single-sensor failure",
        "Abstract, Sec. V-C: Wild-Drive remains more stable under degraded "
        "sensing than fixed fusion (BEV-LLM's Q-Former)",
        _stable_under_failure,
    ),
    Claim(
        "routing moves away from a failed sensor",
        "Sec. V-C: when one modality is degraded, the router emphasizes "
        "the most reliable expert (the working sensor's expert gets more of the queries)",
        _routing_shift,
    ),
    Claim(
        "LLM-based GRU over the classic planners",
        "Sec. V-C, Tab. III: Wild-Drive's FDE and minADE below CoverNet, MTP and MultiPath (no LLM)",
        _planning(("covernet_tiny", "mtp_tiny", "multipath_tiny")),
    ),
    Claim(
        "MoRo-Former's GRU over BEV-LLM-GRU",
        "Sec. V-C, Tab. III: Wild-Drive's FDE and minADE below BEV-LLM-GRU (Q-Former, planning token, GRU)",
        _planning(("qformer_tiny",)),
    ),
)


def verdicts(lines: Mapping[str, Sequence[Line]]) -> list[Verdict]:
    return [check(claim, lines) for claim in CLAIMS]


def to_markdown(found: Sequence[Verdict]) -> str:
    out = ["| claim | the paper | here |", "|---|---|---|"]
    for v in found:
        out.append(f"| {v.claim.name} | {v.claim.paper} | **{v.status}**: {'; '.join(v.details)} |")
    return "\n".join(out) + "\n"
