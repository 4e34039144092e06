"""``python -m wild_drive.tables --runs logs/tables --out docs/tables``: each table (and the OR-C2P statistics) from a
runs folder of ``python -m wild_drive.tables.suite`` or of table multiruns (``python -m wild_drive.train --multirun
+table=NAME``: the same layout, and each job's ``.hydra/``), as CSV, Markdown, LaTeX and a plot, plus ``tables.md`` (all
of them in one file); ``--results docs/results.md`` also writes the results page: the runs' time, the paper's claims
checked against the tables (:mod:`wild_drive.tables.claims`), and the tables. A folder whose pieces come from
different code revisions or data fingerprints is refused (``--allow-mixed``: written, with each revision named)."""

from __future__ import annotations

import argparse
import os
import re
import shlex
import sys
from datetime import datetime, timezone
from pathlib import Path

from wild_drive.tables.spec import TABLES


def _seeds(runs: Path, invocations: list[dict], jobs=()) -> list[int]:
    if invocations or jobs:
        return sorted({int(s) for i in invocations for s in i.get("seeds", [])} | {job.seed for job in jobs})
    return sorted(int(m.group(1)) for p in runs.glob("seed*") if (m := re.fullmatch(r"seed(\d+)", p.name)))


def header_lines(command: str, invocations: list[dict], seeds: list[int], multiruns: list[str] = ()) -> list[str]:
    from wild_drive.tables.protocol import git_revision

    now = datetime.now(timezone.utc).isoformat(timespec="seconds")
    notes = [f"Written by `{command}` (git {git_revision()}) on {now}."]
    seen = []
    for i in invocations:
        key = (i.get("command"), i.get("git"))
        if key not in seen:
            seen.append(key)
            notes.append(
                f"Runs: `{i.get('command')}` (git {i.get('git')}, started {i.get('started')}, {i.get('machine')})."
            )
    notes += [f"Runs: `{m}` (Hydra multirun, each job's .hydra/)." for m in multiruns]
    if not invocations and not multiruns:
        notes.append(
            "Runs: no suite.jsonl and no multirun job in the runs folder (the command that made them is unknown)."
        )
    notes.append(
        f"Seeds {', '.join(map(str, seeds)) or '-'}: mean ± sample standard deviation over the seeds that ran "
        "each row (no ± with one)."
    )
    return notes


def _data_dir(invocations: list[dict], jobs) -> Path | None:
    """The builder's metadata.json of the runs: the last suite invocation's data folder, else a multirun job's
    ``paths.data_dir=`` override (None: not known; ``--metadata`` names it)."""
    if invocations:
        return Path(invocations[-1]["data_dir"]) / "orc2p" / "metadata.json"
    given = [o.split("=", 1)[1] for job in jobs for o in job.overrides if o.startswith("paths.data_dir=")]
    return Path(given[-1]) / "orc2p" / "metadata.json" if given else None


def main(argv: list[str] | None = None) -> int:
    from wild_drive.tables.collect import (
        MixedRunsError,
        check_provenance,
        collect,
        invocations,
        multirun_commands,
        multirun_jobs,
        provenance,
        scorers,
    )
    from wild_drive.tables.statistics import statistics_table
    from wild_drive.tables.write import to_markdown, write_table

    parser = argparse.ArgumentParser(prog="python -m wild_drive.tables", description=__doc__.splitlines()[0])
    parser.add_argument("--runs", default="logs/tables", help="a runs folder of the suite or of table multiruns")
    parser.add_argument("--out", default="docs/tables")
    parser.add_argument("--tables", nargs="+", default=list(TABLES), choices=list(TABLES))
    parser.add_argument(
        "--seeds", type=int, nargs="+", help="default: those the suite (RUNS/suite.jsonl) and the multirun jobs ran"
    )
    parser.add_argument("--results", help="also write the results page here (e.g. docs/results.md)")
    parser.add_argument(
        "--metadata", help="the builder's metadata.json (default: DATA_DIR/orc2p/metadata.json of the runs)"
    )
    parser.add_argument(
        "--allow-mixed",
        action="store_true",
        help="write tables from pieces of different code revisions or data (each named in the header)",
    )
    args = parser.parse_args(argv)
    runs, out = Path(args.runs).resolve(), Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if not runs.is_dir():
        print(f"python -m wild_drive.tables: runs folder {runs} does not exist", file=sys.stderr)
        return 2
    command = shlex.join(["python", "-m", "wild_drive.tables", *(sys.argv[1:] if argv is None else argv)])
    found, jobs = invocations(runs), multirun_jobs(runs)
    seeds = args.seeds or _seeds(runs, found, jobs)
    made_by = provenance(runs, [TABLES[name] for name in args.tables], seeds)
    try:
        check_provenance(runs, made_by)
    except MixedRunsError as mixed:
        if not args.allow_mixed:
            print(f"python -m wild_drive.tables: {mixed}", file=sys.stderr)
            return 2
    header = header_lines(command, found, seeds, multirun_commands(jobs))
    header.append(
        "Made by " + "; ".join(f"{what} {', '.join(values) or 'unrecorded'}" for what, values in made_by.items()) + "."
    )
    combined, collected = [], {}
    metadata = Path(args.metadata) if args.metadata else _data_dir(found, jobs)
    if metadata is not None and metadata.is_file():
        table, lines = statistics_table(metadata)
        source = f"From the builder's {metadata.parent.name}/{metadata.name}."
        write_table(table, lines, header[:1] + [source], out)
        combined.append(to_markdown(table, lines, [source]))
    for name in args.tables:
        table = TABLES[name]
        lines = collected[name] = collect(runs, table, seeds)
        notes = list(header)
        if any(c.path.startswith("bertscore/") for c in table.columns):
            models = scorers(runs, table, seeds)
            notes.append(
                f"BERT-P / BERT-F1: BERTScore precision / F1 with {'; '.join(models) or 'no model (no captions scored)'}."
            )
        paths = write_table(table, lines, notes, out)
        combined.append(to_markdown(table, lines, notes[2:]))
        bad = sum(line.status != "ok" for line in lines)
        print(f"{name}: {len(lines)} rows ({bad} not complete) -> {', '.join(str(p) for p in paths)}")
    (out / "tables.md").write_text("\n".join([*(f"{n}  " for n in header[:2]), "", *combined]))
    if args.results:
        from wild_drive.tables.results import results_page

        page = results_page(
            header,
            time_lines(runs, seeds),
            collected,
            combined,
            plots=[
                Path(os.path.relpath(out / f"{name}.png", Path(args.results).resolve().parent)) for name in collected
            ],
        )
        Path(args.results).write_text(page)
        print(f"results -> {args.results}")
    return 0


def time_lines(runs: Path, seeds: list[int]) -> list[str]:
    """Each of ``seeds``' summed job wall time from ``RUNS/timings.jsonl`` (finished jobs and failed ones apart)."""
    from wild_drive.tables.protocol import parse_json_object

    path, per_seed = runs / "timings.jsonl", {}
    if not path.is_file():
        return ["No timings.jsonl in the runs folder."]
    for text in path.read_text().splitlines():
        record = parse_json_object(text)
        if record is None or not str(record.get("job", "")).startswith("seed "):
            continue
        word = str(record["job"]).split()[1]
        seed = int(word) if word.isdigit() else None
        if seed not in seeds:
            continue
        ok, bad = per_seed.setdefault(seed, [0.0, 0.0])
        per_seed[seed] = [ok + record["seconds"], bad] if record.get("ok") else [ok, bad + record["seconds"]]
    return [
        f"seed {seed}: {ok / 60:.1f} min of jobs that finished"
        + (f", {bad / 60:.1f} min in failed or interrupted ones" if bad else "")
        for seed, (ok, bad) in sorted(per_seed.items())
    ] or ["No job of these seeds has run."]


if __name__ == "__main__":
    sys.exit(main())
