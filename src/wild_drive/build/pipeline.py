"""The OR-C2P builder: ORAD-3D root -> manifests, metadata, trajectory set (paper section IV).

Order: every split's sequences are processed (poses, keyframes, labels, planning targets), in ``workers``
processes, each written as a part the moment it is done (:mod:`wild_drive.build.workers`, :mod:`~.parts`; a rerun
reuses the whole parts of the same fingerprint); the action vocabulary is fitted on the training split's full 10 s
futures (or loaded from an earlier benchmark's metadata with ``vocab_from``) and applied to every split; the
manifests are streamed from the parts in split and sequence order (so any ``workers`` writes the same bytes), the
parts removed and metadata.json written last. Frames that fail to read are skipped and counted by reason.
"""

from __future__ import annotations

import json
import shutil
import time
from collections import Counter
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from wild_drive.atomic import save_npy, write_json
from wild_drive.batch import ACTIONS, HORIZONS_S, SLOTS, TASKS
from wild_drive.build import parts
from wild_drive.build.actions import ActionRule, ActionVocabulary
from wild_drive.build.manifest import BUILDER_VERSION, finish_record, write_jsonl
from wild_drive.build.trajectory_set import kmeans_anchors
from wild_drive.build.workers import Planned, counts_sum, run_passes

TRAIN_SPLIT = "training"

CONVENTIONS = {
    "frames": "vehicle frame X right, Y forward, Z up (metres); waypoints in the ego frame of the sample's frame",
    "paths": "record paths are relative to metadata.root",
    "poses": "vehicle -> first posed frame of the sequence; KISS-ICP (deskew off, every frame) or poses.txt",
    "path_spline": "cubic interpolating B-spline (scipy make_interp_spline) of positions against time",
    "waypoint_mask": "False where t + horizon lies past the sequence's last posed frame; the waypoint is then [0, 0]",
    "velocity": "ego-frame displacement over the last 1 s / 1 s; the available history when shorter, 0 at the first frame",
    "action": "K-means centre of the full 10 s future (action_source=kmeans); geometric rule on the longest available horizon otherwise (rule); no future at all: stop (none)",
    "action_rule": "mean speed < stop_speed -> stop; endpoint bearing atan2(x, y) > +turn_angle_deg -> turn_right, < -turn_angle_deg -> turn_left; else go_straight",
    "trajectory_set": "CoverNet's fixed set: greedy epsilon-cover (trajectory_set_epsilon m, at most trajectory_set_k) of training waypoints at HORIZONS_S with every horizon valid, (K, T, 2)",
    "anchors": "MultiPath's anchors: K-means (K <= trajectory_set_k) of the same waypoints, (K, T, 2), sorted by endpoint distance",
    "points": "read through wild_drive.data.orad3d (lidar_data + calib -> vehicle frame); ring kept until collate",
}


def _progress_factory(enabled: bool):
    if not enabled:
        return lambda total, desc: _NoBar()
    from tqdm import tqdm

    return lambda total, desc: tqdm(total=total, desc=desc, unit="frame", leave=False)


class _NoBar:
    def update(self, n: int = 1) -> None:
        pass

    def close(self) -> None:
        pass


def build_benchmark(
    root: str | Path,
    out_dir: str | Path,
    *,
    poses: str = "kiss_icp",
    annotator: Mapping[str, Any] | str = "auto",
    keyframe_stride: int = 1,
    splits: list[str] | None = None,
    kiss_icp: Mapping[str, Any] | None = None,
    check_image: str = "decode",
    future_step_s: float = 0.5,
    future_s: float = 10.0,
    action_k: int = 16,
    action_rule: Mapping[str, float] | None = None,
    trajectory_set_k: int = 64,
    trajectory_set_epsilon: float = 2.0,
    vocab_from: str | Path | None = None,
    seed: int = 0,
    progress: bool = True,
    workers: int = 1,
    log: Any = print,
    overwrite: bool = False,
) -> dict:
    """Build OR-C2P from ``root`` into ``out_dir``; returns the metadata (also in metadata.json).

    ``out_dir`` carries the build's fingerprint (:mod:`wild_drive.fingerprint`: these options, the code revision, the
    root's own fingerprint): a complete benchmark of the same fingerprint is kept as it is, an interrupted one built
    again; one of another fingerprint is refused with the difference, or replaced with ``overwrite=True`` (its
    manifests, trajectory set and anchors removed first, so none is left stale). ``workers`` processes run the
    sequences' passes (1: this process); it changes nothing in the output, so it is no part of the fingerprint."""
    from wild_drive import fingerprint
    from wild_drive.build import qa
    from wild_drive.data.orad3d import ORAD3D, ORAD3DError
    from wild_drive.registry import build
    from wild_drive.vocab import vocabularies

    if keyframe_stride < 1:
        raise ValueError(f"keyframe_stride must be >= 1, got {keyframe_stride}")
    if int(workers) != workers or workers < 1:
        raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
    root, out_dir = Path(root).resolve(), Path(out_dir)
    dataset = ORAD3D(root)
    made_by = fingerprint.make(
        "build",
        {
            "poses": poses,
            "annotator": annotator if isinstance(annotator, str) else dict(annotator),
            "keyframe_stride": keyframe_stride,
            "splits": splits,
            "kiss_icp": dict(kiss_icp or {}),
            "check_image": check_image,
            "future_step_s": future_step_s,
            "future_s": future_s,
            "action_k": action_k,
            "action_rule": dict(action_rule or {}),
            "trajectory_set_k": trajectory_set_k,
            "trajectory_set_epsilon": trajectory_set_epsilon,
            "seed": seed,
        },
        {"root": fingerprint.input_digest(root), "vocab_from": fingerprint.input_digest(vocab_from)},
    )
    if (
        fingerprint.claim(
            out_dir,
            made_by,
            what="an OR-C2P benchmark",
            overwrite=overwrite,
            clean=clean_benchmark,
            owned=_builder_file,
            hint="pass overwrite=true to rebuild it",
        )
        and (out_dir / "metadata.json").is_file()
    ):
        log(f"{out_dir} is up to date (its fingerprint.json matches): kept")
        return {**json.loads((out_dir / "metadata.json").read_text(encoding="utf-8")), "kept": True}
    splits = list(splits) if splits else dataset.splits
    missing = [s for s in splits if s not in dataset.splits]
    if missing:
        raise ValueError(f"splits {missing} are not in {root} (present: {dataset.splits})")
    out_dir.mkdir(parents=True, exist_ok=True)
    labeler = build("annotator", annotator)
    bar = _progress_factory(progress)
    started = time.perf_counter()

    options = {
        "poses": poses,
        "keyframe_stride": keyframe_stride,
        "kiss_icp": dict(kiss_icp or {}),
        "check_image": check_image,
        "future_step_s": future_step_s,
        "future_s": future_s,
    }
    part_options = {**options, "annotator": annotator if isinstance(annotator, str) else dict(annotator)}
    entries: list = []  # every sequence in split order: a Planned pass, or (reason, message) when it does not read
    for split in splits:
        for seq in dataset.sequences(split):
            try:
                total = len(seq.timestamps)
            except ORAD3DError as error:
                entries.append((f"sequence: {type(error).__name__}", str(error)))
                continue
            entries.append(
                Planned(
                    split,
                    seq.name,
                    total,
                    parts.part_fingerprint(part_options, seq.path),
                    parts.part_path(out_dir, split, seq.name),
                )
            )
    planned = [e for e in entries if isinstance(e, Planned)]
    headers = {p.key: h for p in planned if (h := parts.read_header(p.part, p.fingerprint)) is not None}
    todo = [p for p in planned if p.key not in headers]
    if headers:
        log(f"{len(headers)} of {len(planned)} sequences already built (whole parts of this fingerprint): reused")

    def done(header: dict) -> None:
        key = f"{header['split']}/{header['sequence']}"
        headers[key] = header
        if header["ate"] is not None:
            ate_ = header["ate"]
            log(
                f"{key}: {header['frames']} frames, poses {header['pose_source']}, ATE {ate_['ate_rmse_m']:.3f} m "
                f"(max {ate_['ate_max_m']:.3f} m, drift {ate_['drift_pct']:.2f} %)"
            )

    progress_bar = bar(sum(p.frames for p in todo), "build")
    try:
        run_passes(
            root, todo, options, labeler=labeler, annotator=annotator, workers=workers, bar=progress_bar, done=done
        )
    finally:
        progress_bar.close()

    skipped: Counter = Counter()
    examples: list[str] = []
    ate: dict[str, dict] = {}
    pose_source: dict[str, str] = {}
    annotator_counts: dict = {}
    frames_total = 0
    for entry in entries:
        if not isinstance(entry, Planned):
            skipped[entry[0]] += 1
            examples.append(entry[1])
            continue
        header = headers[entry.key]
        frames_total += header["frames"]
        skipped.update(header["skipped"])
        examples.extend(header["examples"][: max(0, 20 - len(examples))])
        pose_source[entry.key] = header["pose_source"]
        if header["ate"] is not None:
            ate[entry.key] = header["ate"]
        annotator_counts = counts_sum(annotator_counts, header["annotator"])
    by_split = {split: [p for p in planned if p.split == split] for split in splits}

    rule = ActionRule(**dict(action_rule or {}))
    vocab = _action_vocabulary(by_split, vocab_from, future_step_s, future_s, action_k, seed, rule, log)
    traj_set = _trajectory_set(by_split, trajectory_set_k, trajectory_set_epsilon, seed, out_dir)

    spec = qa.default_spec()
    distribution, counts = {}, {}
    for split, split_parts in by_split.items():
        tally = _Tally()
        counts[split] = {
            "samples": write_jsonl(out_dir / f"{split}.jsonl", tally(_records(split_parts, vocab))),
            "sequences": len(split_parts),
            "action_source": dict(tally.sources),
        }
        distribution[split] = tally.distribution()
    shutil.rmtree(out_dir / parts.FOLDER, ignore_errors=True)  # before metadata.json: a complete benchmark has none

    elapsed = time.perf_counter() - started
    metadata = {
        "builder_version": BUILDER_VERSION,
        "created": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "root": str(root),
        "paths_relative_to": "root",
        "manifests": {split: f"{split}.jsonl" for split in by_split},
        "config": {
            "poses": poses,
            "annotator": annotator if isinstance(annotator, str) else dict(annotator),
            "keyframe_stride": keyframe_stride,
            "kiss_icp": dict(kiss_icp or {}),
            "check_image": check_image,
            "future_step_s": future_step_s,
            "future_s": future_s,
            "action_k": action_k,
            "trajectory_set_k": trajectory_set_k,
            "trajectory_set_epsilon": trajectory_set_epsilon,
            "vocab_from": str(vocab_from) if vocab_from else None,
            "seed": seed,
        },
        "conventions": CONVENTIONS,
        "tasks": list(TASKS),
        "slots": list(SLOTS),
        "actions": list(ACTIONS),
        "horizons_s": list(HORIZONS_S),
        "vocab": {k: list(v) for k, v in vocabularies().items()},
        "qa": spec.to_dict(),
        "action_vocabulary": vocab.to_dict(),
        "trajectory_set": traj_set,
        "counts": counts,
        "frames_read": frames_total,
        "skipped": dict(skipped),
        "skipped_total": int(sum(skipped.values())),
        "skipped_examples": examples,
        "annotator": {
            "name": getattr(labeler, "registry_name", str(annotator)),
            **(annotator_counts or labeler.stats()),
        },
        "pose_source": pose_source,
        "ate": ate,
        "label_distribution": distribution,
        "timing": _timing(elapsed, [headers[p.key] for p in todo], len(planned), workers),
    }
    write_json(out_dir / "metadata.json", metadata, indent=1)  # last: its presence marks the benchmark complete
    return metadata


def _builder_file(path: Path) -> bool:
    return (path.is_file() and (path.suffix in (".jsonl", ".npy") or path.name == "metadata.json")) or (
        path.is_dir() and path.name == parts.FOLDER
    )


def clean_benchmark(out_dir: Path) -> None:
    """Remove what the builder writes, metadata.json (the completion mark) first: no manifest of a split that is not
    rebuilt, no trajectory set, anchors or per-sequence part of other data is left behind."""
    from wild_drive.atomic import is_temporary
    from wild_drive.fingerprint import FILE

    (out_dir / "metadata.json").unlink(missing_ok=True)
    shutil.rmtree(out_dir / parts.FOLDER, ignore_errors=True)  # parts of other settings: never trusted
    for path in out_dir.iterdir():
        if path.suffix in (".jsonl", ".npy") or is_temporary(path) or path.name == FILE:
            path.unlink()


def _full_rows(split_parts: list, values: str, mask: str) -> list[np.ndarray]:
    """The rows of each part's dense ``values`` whose ``mask`` is all true (one array per part that has them)."""
    out = []
    for item in split_parts:
        targets = parts.read_targets(item.part)
        if targets[values] is not None:
            out.append(targets[values][targets[mask].all(axis=1)])
    return out


def _records(split_parts: list, vocab: ActionVocabulary):
    """Each part's records with their actions, part after part (one sequence in memory at a time)."""
    for item in split_parts:
        rows, partials = [], []
        for row, partial in parts.read_records(item.part):
            rows.append(row)
            partials.append(partial)
        if not rows:
            continue
        targets = parts.read_targets(item.part)
        mask = targets["future_mask"][rows]
        action, from_centre = vocab.assign(targets["futures"][rows], mask)
        for partial, a, centre, m in zip(partials, action, from_centre, mask):
            yield finish_record(partial, ACTIONS[int(a)], "kmeans" if centre else ("rule" if m.any() else "none"))


class _Tally:
    """Counts of a manifest's labels and action sources, taken as its records stream past."""

    def __init__(self) -> None:
        self.labels: dict[str, Counter] = {slot: Counter() for slot in SLOTS}
        self.sources: Counter = Counter()

    def __call__(self, records):
        for record in records:
            for slot in SLOTS:
                self.labels[slot][record["labels"][slot]] += 1
            self.sources[record["action_source"]] += 1
            yield record

    def distribution(self) -> dict[str, dict[str, int]]:
        from wild_drive.vocab import vocabularies

        vocab = vocabularies()
        return {slot: {value: int(self.labels[slot].get(value, 0)) for value in vocab[slot]} for slot in SLOTS}


def _timing(elapsed: float, built: list[dict], planned: int, workers: int) -> dict:
    """This run's figures: the sequences it built (the others' parts were reused) and its frame rate over them."""
    frames = sum(h["frames"] for h in built)
    return {
        "total_s": round(elapsed, 2),
        "odometry_s": round(sum(h["odometry_s"] for h in built), 2),
        "frames_per_s": round(frames / elapsed, 2) if elapsed > 0 else None,
        "workers": workers,
        "sequences_built": len(built),
        "sequences_reused": planned - len(built),
        "frames_built": frames,
    }


def _action_vocabulary(by_split, vocab_from, step_s, future_s, k, seed, rule, log) -> ActionVocabulary:
    if vocab_from is not None:
        meta = json.loads(Path(vocab_from).read_text(encoding="utf-8"))
        return ActionVocabulary.from_dict(meta["action_vocabulary"])
    if TRAIN_SPLIT not in by_split:
        raise ValueError(
            f"no {TRAIN_SPLIT!r} split to fit the action vocabulary on; pass vocab_from=<metadata.json> of a built benchmark"
        )
    steps = int(round(future_s / step_s))
    futures = _full_rows(by_split[TRAIN_SPLIT], "futures", "future_mask")
    futures = np.concatenate(futures) if futures else np.zeros((0, steps, 2))
    if len(futures) == 0:
        log(
            f"warning: no {TRAIN_SPLIT} frame has a full {future_s:g} s future (sequences shorter than that with "
            "these poses): no K-means centres, every action comes from the geometric rule"
        )
        return ActionVocabulary.rule_only(step_s=step_s, future_steps=steps, rule=rule)
    return ActionVocabulary.fit(futures, step_s=step_s, k=k, seed=seed, rule=rule)


def _trajectory_set(by_split, k, epsilon, seed, out_dir: Path) -> dict:
    waypoints = _full_rows(by_split.get(TRAIN_SPLIT, []), "waypoints", "waypoint_mask")
    waypoints = np.concatenate(waypoints) if waypoints else np.zeros((0, len(HORIZONS_S), 2))
    if len(waypoints) == 0:
        return {"file": None, "reason": f"no {TRAIN_SPLIT} frame with every horizon valid"}
    from wild_drive.models.planners.trajectory_set import epsilon_cover

    cover = epsilon_cover(waypoints, epsilon=epsilon, max_size=k).astype(np.float32)
    anchors = kmeans_anchors(waypoints, k=k, seed=seed)
    save_npy(out_dir / "trajectory_set.npy", cover)
    save_npy(out_dir / "anchors.npy", anchors)
    return {
        "file": "trajectory_set.npy",
        "shape": list(cover.shape),
        "epsilon_m": epsilon,
        "anchors_file": "anchors.npy",
        "anchors_shape": list(anchors.shape),
        "horizons_s": list(HORIZONS_S),
        "fitted_on": int(len(waypoints)),
    }
