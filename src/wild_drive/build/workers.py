"""The per-sequence passes of a build: in this process or in ``workers`` processes, restartable.

One sequence's pass (poses by KISS-ICP or from poses.txt, keyframes, labels, planning targets:
:func:`wild_drive.build.sequence.process_sequence`) is the unit of work. The process that runs it writes its part
(:mod:`wild_drive.build.parts`) the moment it is done, so nothing waits in memory and a killed build loses at most
the sequences in flight. Before any pass, each sequence's part is looked up: a whole part of the same fingerprint is
reused, any other is built again. Workers are forked where the platform can (they inherit the imports; the parent
runs no pass itself, so no odometry thread pool is forked), else spawned (fresh interpreters that import the plugins
the parent was told of); each builds its own annotator once.
"""

from __future__ import annotations

import multiprocessing as mp
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from wild_drive.build import parts


@dataclass(frozen=True)
class Planned:
    """One sequence of the build: where its part goes and the fingerprint that part must carry."""

    split: str
    name: str
    frames: int
    fingerprint: str
    part: Path

    @property
    def key(self) -> str:
        return f"{self.split}/{self.name}"


def counts_delta(after: Any, before: Any) -> Any:
    """``after - before`` of nested count dicts (counts that did not change dropped, the dicts themselves kept)."""
    if isinstance(after, Mapping):
        before = before if isinstance(before, Mapping) else {}
        out = {k: counts_delta(v, before.get(k)) for k, v in after.items()}
        return {k: v for k, v in out.items() if isinstance(v, Mapping) or v != 0}
    if isinstance(after, (int, float)) and not isinstance(after, bool):
        return after - (before if isinstance(before, (int, float)) else 0)
    return after


def counts_sum(total: dict, add: Mapping) -> dict:
    """``total += add`` of nested count dicts, in place; keys kept sorted, so the sum is independent of order."""
    for key, value in add.items():
        if isinstance(value, Mapping):
            total[key] = counts_sum(dict(total.get(key, {})), value)
        elif isinstance(value, (int, float)) and not isinstance(value, bool):
            total[key] = total.get(key, 0) + value
        else:
            total[key] = value
    return dict(sorted(total.items()))


def run_pass(root: Path, item: Planned, options: Mapping[str, Any], labeler: Any, progress: Any = None) -> dict:
    """One sequence's pass, its part written; returns the part's header."""
    from wild_drive.build import sequence
    from wild_drive.build.manifest import partial_record
    from wild_drive.data.orad3d.dataset import Sequence

    seq = Sequence(root / item.split / item.name, item.split)
    before = labeler.stats()
    result = sequence.process_sequence(seq, annotator=labeler, progress=progress, **options)
    header = {
        "fingerprint": item.fingerprint,
        "split": item.split,
        "sequence": item.name,
        "frames": result.frames,
        "pose_source": result.pose_source,
        "ate": result.ate,
        "skipped": dict(result.skipped),
        "examples": list(result.examples),
        "annotator": counts_delta(labeler.stats(), before),
        "odometry_s": result.odometry_s,
    }
    records = [partial_record(item.split, item.name, sample, root) for sample in result.samples]
    parts.write_part(item.part, header, result, records)
    return {**header, "samples": len(records)}


_worker_labeler: Any = None
_START = "fork" if "fork" in mp.get_all_start_methods() else "spawn"


def _start_worker(annotator: Any, plugins_dir: Any) -> None:
    global _worker_labeler
    from wild_drive.plugins import discover
    from wild_drive.registry import build

    discover(plugins_dir)
    _worker_labeler = build("annotator", annotator)


def _worker_pass(root: Path, item: Planned, options: Mapping[str, Any]) -> dict:
    return run_pass(root, item, options, _worker_labeler)


def run_passes(
    root: Path,
    todo: list[Planned],
    options: Mapping[str, Any],
    *,
    labeler: Any,
    annotator: Any,
    workers: int,
    bar: Any,
    done: Callable[[dict], None],
) -> None:
    """Every pass of ``todo``: in this process with ``labeler`` (``workers == 1``), else in ``workers`` processes;
    ``done(header)`` as each part lands (completion order). A failing pass stops the build (the parts written stay)."""
    if workers == 1 or len(todo) <= 1:
        for item in todo:
            done(run_pass(root, item, options, labeler, progress=bar.update))
        return
    from concurrent.futures import FIRST_EXCEPTION, ProcessPoolExecutor, wait

    from wild_drive import plugins

    pool = ProcessPoolExecutor(
        max_workers=min(workers, len(todo)),
        mp_context=mp.get_context(_START),
        initializer=_start_worker,
        initargs=(annotator, plugins._configured_dir),
    )
    try:
        pending = {pool.submit(_worker_pass, root, item, options) for item in todo}
        while pending:
            finished, pending = wait(pending, return_when=FIRST_EXCEPTION)
            for future in finished:
                header = future.result()  # a pass's error is raised here
                bar.update(header["frames"])
                done(header)
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
