"""A table's lines -> CSV, Markdown, LaTeX and a plot (matplotlib), each headed by the command and git revision that
made it. A row without values (a failed job, one not run yet) is written with its status, never left out."""

from __future__ import annotations

import csv
import io
import textwrap
from collections.abc import Sequence
from pathlib import Path

from wild_drive.tables.collect import Cell, Line
from wild_drive.tables.spec import Table


def _grouped(lines: Sequence[Line]) -> bool:
    return any(line.row.group for line in lines)


def _cell(cell: Cell, digits: int, plus_minus: str = " ± ") -> str:
    if cell.mean is None:
        return "-"
    text = f"{cell.mean:.{digits}f}"
    return text + (f"{plus_minus}{cell.std:.{digits}f}" if cell.std is not None else "")


def to_csv(table: Table, lines: Sequence[Line], header: Sequence[str]) -> str:
    out = io.StringIO()
    for note in header:
        out.write(f"# {note}\n")
    writer = csv.writer(out, lineterminator="\n")
    names = ["group", "row", "experiment", "evaluation", "status", "seeds"]
    writer.writerow(names + [f"{c.header} {part}" for c in table.columns for part in ("mean", "std")])
    for line in lines:
        cells = []
        for column in table.columns:
            cell = line.cells[column.header]
            cells += ["" if cell.mean is None else f"{cell.mean:.6g}", "" if cell.std is None else f"{cell.std:.6g}"]
        writer.writerow(
            [
                line.row.group,
                line.row.label,
                line.row.experiment,
                line.row.evaluation,
                line.status,
                " ".join(map(str, line.seeds)),
            ]
            + cells
        )
    return out.getvalue()


def to_markdown(table: Table, lines: Sequence[Line], header: Sequence[str]) -> str:
    grouped = _grouped(lines)
    heads = (["", "row"] if grouped else ["row"]) + [c.header for c in table.columns] + ["seeds"]
    out = [
        f"### {table.title}",
        "",
        *(f"{note}  " for note in header),
        "",
        "| " + " | ".join(heads) + " |",
        "|" + "---|" * len(heads),
    ]
    for line in lines:
        label = line.row.label if line.status == "ok" else f"{line.row.label} **({line.status})**"
        cells = ([line.row.group] if grouped else []) + [label]
        cells += [_cell(line.cells[c.header], c.digits) for c in table.columns]
        cells.append(",".join(map(str, line.seeds)) or "-")
        out.append("| " + " | ".join(cells) + " |")
    return "\n".join(out) + "\n"


LATEX_SPECIAL = {
    "\\": r"\textbackslash{}",
    "&": r"\&",
    "%": r"\%",
    "$": r"\$",
    "#": r"\#",
    "_": r"\_",
    "{": r"\{",
    "}": r"\}",
    "~": r"\textasciitilde{}",
    "^": r"\textasciicircum{}",
    "²": r"$^2$",
    "±": r"$\pm$",
}


def latex_escape(text: str) -> str:
    return "".join(LATEX_SPECIAL.get(ch, ch) for ch in text)


def to_latex(table: Table, lines: Sequence[Line], header: Sequence[str]) -> str:
    grouped = _grouped(lines)
    heads = (["", "row"] if grouped else ["row"]) + [c.header for c in table.columns]
    out = [f"% {note}" for note in header]
    out += [
        r"\begin{table}[t]",
        r"\centering",
        f"\\caption{{{latex_escape(table.title)}}}",
        r"\begin{tabular}{" + "l" * (2 if grouped else 1) + "r" * len(table.columns) + "}",
        r"\toprule",
        " & ".join(latex_escape(h) for h in heads) + r" \\",
        r"\midrule",
    ]
    for line in lines:
        label = latex_escape(line.row.label) + ("" if line.status == "ok" else f" ({latex_escape(line.status)})")
        cells = ([latex_escape(line.row.group)] if grouped else []) + [label]
        cells += [_cell(line.cells[c.header], c.digits, r"$\pm$") for c in table.columns]
        out.append(" & ".join(cells) + r" \\")
    out += [r"\bottomrule", r"\end{tabular}", f"\\label{{tab:{table.name}}}", r"\end{table}"]
    return "\n".join(out) + "\n"


def plot(table: Table, lines: Sequence[Line], header: Sequence[str], path: Path) -> None:
    """Bars of the table's ``plot`` column (mean, the seeds' standard deviation as error bars); a grouped table's bars
    side by side per group. Failed rows keep their place, empty and labelled."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    groups = list(dict.fromkeys(line.row.group for line in lines))
    labels = list(dict.fromkeys(line.row.label for line in lines))
    width = 0.8 / len(labels)
    fig, ax = plt.subplots(figsize=(min(16.0, max(6.0, 0.4 * len(groups) * len(labels))), 4.5))
    for k, label in enumerate(labels):
        xs, means, errors, failed = [], [], [], []
        for g, group in enumerate(groups):
            for line in lines:
                if line.row.label == label and line.row.group == group:
                    cell = line.cells[table.plot]
                    x = g + (k - (len(labels) - 1) / 2) * width if len(groups) > 1 else k
                    if cell.mean is None:
                        failed.append(x)
                    else:
                        xs.append(x)
                        means.append(cell.mean)
                        errors.append(cell.std or 0.0)
        ax.bar(xs, means, width=width if len(groups) > 1 else 0.8, yerr=errors, capsize=2, label=label)
        for x in failed:
            ax.text(x, 0, "no value", rotation=90, ha="center", va="bottom", fontsize=7)
    if len(groups) > 1:
        ax.set_xticks(range(len(groups)), groups, rotation=60, ha="right", fontsize=7)
        ax.legend(fontsize=7)
    else:
        ax.set_xticks(range(len(labels)), labels, rotation=20, ha="right", fontsize=7)
    ax.set_ylabel(table.plot)
    per_inch = fig.get_figwidth() * 72 / 0.75  # characters of a font size that fit across the figure: 72 / (0.75 size)
    ax.set_title(textwrap.fill(table.title, int(per_inch / 9)), fontsize=9)
    notes = "\n".join(textwrap.fill(note, int(per_inch / 5)) for note in header)
    fig.text(0.01, 0.005, notes, fontsize=5, va="bottom")
    fig.tight_layout(rect=(0, 0.025 * (notes.count("\n") + 1), 1, 1))
    fig.savefig(path, dpi=120, bbox_inches="tight")  # nothing cut at the edges
    plt.close(fig)


def write_table(table: Table, lines: Sequence[Line], header: Sequence[str], out_dir: Path) -> list[Path]:
    """``OUT/NAME.csv``, ``.md``, ``.tex`` and ``.png``; returns their paths."""
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for suffix, render in ((".csv", to_csv), (".md", to_markdown), (".tex", to_latex)):
        path = out_dir / f"{table.name}{suffix}"
        path.write_text(render(table, lines, header))
        paths.append(path)
    paths.append(out_dir / f"{table.name}.png")
    plot(table, lines, header, paths[-1])
    return paths
