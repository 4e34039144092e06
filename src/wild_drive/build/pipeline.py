"""The OR-C2P builder: ORAD-3D root -> manifests, metadata, trajectory set (paper section IV).

Order: every split's sequences are processed (poses, keyframes, labels, planning targets); the
action vocabulary is fitted on the training split's full 10 s futures (or loaded from an earlier
benchmark's metadata with ``vocab_from``) and applied to every split; the captions are rendered and
the files written. Frames that fail to read are skipped and counted by reason.
"""

from __future__ import annotations

import json
import time
from collections import Counter
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from wild_drive.atomic import save_npy, write_json
from wild_drive.batch import ACTIONS, HORIZONS_S, SLOTS, TASKS
from wild_drive.build.actions import ActionRule, ActionVocabulary
from wild_drive.build.manifest import BUILDER_VERSION, action_sources, label_distribution, make_record, write_jsonl
from wild_drive.build.sequence import process_sequence
from wild_drive.build.trajectory_set import kmeans_anchors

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
    log: Any = print,
    overwrite: bool = False,
) -> dict:
    """Build OR-C2P from ``root`` into ``out_dir``; returns the metadata (also in metadata.json).

    ``out_dir`` carries the build's fingerprint (:mod:`wild_drive.fingerprint`: these options, the code revision, the
    root's own fingerprint): a complete benchmark of the same fingerprint is kept as it is, an interrupted one built
    again; one of another fingerprint is refused with the difference, or replaced with ``overwrite=True`` (its
    manifests, trajectory set and anchors removed first, so none is left stale)."""
    from wild_drive import fingerprint
    from wild_drive.build import qa
    from wild_drive.data.orad3d import ORAD3D, ORAD3DError
    from wild_drive.registry import build
    from wild_drive.vocab import vocabularies

    if keyframe_stride < 1:
        raise ValueError(f"keyframe_stride must be >= 1, got {keyframe_stride}")
    root, out_dir = Path(root).resolve(), Path(out_dir)
    dataset = ORAD3D(root)
    made_by = fingerprint.make("build", {
        "poses": poses, "annotator": annotator if isinstance(annotator, str) else dict(annotator),
        "keyframe_stride": keyframe_stride, "splits": splits, "kiss_icp": dict(kiss_icp or {}), "check_image": check_image,
        "future_step_s": future_step_s, "future_s": future_s, "action_k": action_k, "action_rule": dict(action_rule or {}),
        "trajectory_set_k": trajectory_set_k, "trajectory_set_epsilon": trajectory_set_epsilon, "seed": seed,
    }, {"root": fingerprint.input_digest(root), "vocab_from": fingerprint.input_digest(vocab_from)})
    if fingerprint.claim(out_dir, made_by, what="an OR-C2P benchmark", overwrite=overwrite, clean=clean_benchmark,
                         owned=_builder_file, hint="pass overwrite=true to rebuild it") and (out_dir / "metadata.json").is_file():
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

    skipped: Counter = Counter()
    examples: list[str] = []
    results: dict[str, list] = {}
    ate: dict[str, dict] = {}
    pose_source: dict[str, str] = {}
    frames_total, odometry_s = 0, 0.0
    for split in splits:
        results[split] = []
        for seq in dataset.sequences(split):
            key = f"{split}/{seq.name}"
            try:
                total = len(seq.timestamps)
            except ORAD3DError as error:
                skipped[f"sequence: {type(error).__name__}"] += 1
                examples.append(str(error))
                continue
            progress_bar = bar(total, key)
            try:
                result = process_sequence(
                    seq, annotator=labeler, poses=poses, keyframe_stride=keyframe_stride, kiss_icp=dict(kiss_icp or {}),
                    check_image=check_image, future_step_s=future_step_s, future_s=future_s, progress=progress_bar.update,
                )
            finally:
                progress_bar.close()
            frames_total += result.frames
            odometry_s += result.odometry_s
            skipped.update(result.skipped)
            examples.extend(result.examples[: max(0, 20 - len(examples))])
            pose_source[key] = result.pose_source
            if result.ate is not None:
                ate[key] = result.ate
                log(f"{key}: {result.frames} frames, poses {result.pose_source}, ATE {result.ate['ate_rmse_m']:.3f} m "
                    f"(max {result.ate['ate_max_m']:.3f} m, drift {result.ate['drift_pct']:.2f} %)")
            results[split].append(result)

    rule = ActionRule(**dict(action_rule or {}))
    vocab = _action_vocabulary(results, vocab_from, future_step_s, future_s, action_k, seed, rule, log)
    traj_set = _trajectory_set(results, trajectory_set_k, trajectory_set_epsilon, seed, out_dir)

    spec = qa.default_spec()
    distribution, counts = {}, {}
    for split, seq_results in results.items():
        records = []
        for result in seq_results:
            if not result.samples:
                continue
            future = np.stack([s["future"] for s in result.samples])
            mask = np.stack([s["future_mask"] for s in result.samples])
            action, from_centre = vocab.assign(future, mask)
            for sample, a, centre, m in zip(result.samples, action, from_centre, mask):
                src = "kmeans" if centre else ("rule" if m.any() else "none")
                records.append(make_record(split, result.name, sample, ACTIONS[int(a)], src, root))
        counts[split] = {"samples": write_jsonl(out_dir / f"{split}.jsonl", records), "sequences": len(seq_results),
                         "action_source": action_sources(records)}
        distribution[split] = label_distribution(records)

    elapsed = time.perf_counter() - started
    metadata = {
        "builder_version": BUILDER_VERSION,
        "created": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "root": str(root),
        "paths_relative_to": "root",
        "manifests": {split: f"{split}.jsonl" for split in results},
        "config": {"poses": poses, "annotator": annotator if isinstance(annotator, str) else dict(annotator),
                   "keyframe_stride": keyframe_stride, "kiss_icp": dict(kiss_icp or {}), "check_image": check_image,
                   "future_step_s": future_step_s, "future_s": future_s, "action_k": action_k,
                   "trajectory_set_k": trajectory_set_k, "trajectory_set_epsilon": trajectory_set_epsilon, "vocab_from": str(vocab_from) if vocab_from else None, "seed": seed},
        "conventions": CONVENTIONS,
        "tasks": list(TASKS), "slots": list(SLOTS), "actions": list(ACTIONS), "horizons_s": list(HORIZONS_S),
        "vocab": {k: list(v) for k, v in vocabularies().items()},
        "qa": spec.to_dict(),
        "action_vocabulary": vocab.to_dict(),
        "trajectory_set": traj_set,
        "counts": counts,
        "frames_read": frames_total,
        "skipped": dict(skipped),
        "skipped_total": int(sum(skipped.values())),
        "skipped_examples": examples,
        "annotator": {"name": getattr(labeler, "registry_name", str(annotator)), **labeler.stats()},
        "pose_source": pose_source,
        "ate": ate,
        "label_distribution": distribution,
        "timing": {"total_s": round(elapsed, 2), "odometry_s": round(odometry_s, 2),
                   "frames_per_s": round(frames_total / elapsed, 2) if elapsed > 0 else None},
    }
    write_json(out_dir / "metadata.json", metadata, indent=1)  # last: its presence marks the benchmark complete
    return metadata


def _builder_file(path: Path) -> bool:
    return path.is_file() and (path.suffix in (".jsonl", ".npy") or path.name == "metadata.json")


def clean_benchmark(out_dir: Path) -> None:
    """Remove what the builder writes, metadata.json (the completion mark) first: no manifest of a split that is not
    rebuilt, no trajectory set or anchors of other data is left behind."""
    from wild_drive.atomic import is_temporary
    from wild_drive.fingerprint import FILE

    (out_dir / "metadata.json").unlink(missing_ok=True)
    for path in out_dir.iterdir():
        if path.suffix in (".jsonl", ".npy") or is_temporary(path) or path.name == FILE:
            path.unlink()


def _action_vocabulary(results, vocab_from, step_s, future_s, k, seed, rule, log) -> ActionVocabulary:
    if vocab_from is not None:
        meta = json.loads(Path(vocab_from).read_text(encoding="utf-8"))
        return ActionVocabulary.from_dict(meta["action_vocabulary"])
    if TRAIN_SPLIT not in results:
        raise ValueError(f"no {TRAIN_SPLIT!r} split to fit the action vocabulary on; pass vocab_from=<metadata.json> of a built benchmark")
    steps = int(round(future_s / step_s))
    futures = [r.futures[r.future_mask.all(axis=1)] for r in results[TRAIN_SPLIT] if r.futures is not None]
    futures = np.concatenate(futures) if futures else np.zeros((0, steps, 2))
    if len(futures) == 0:
        log(f"warning: no {TRAIN_SPLIT} frame has a full {future_s:g} s future (sequences shorter than that with "
            "these poses): no K-means centres, every action comes from the geometric rule")
        return ActionVocabulary.rule_only(step_s=step_s, future_steps=steps, rule=rule)
    return ActionVocabulary.fit(futures, step_s=step_s, k=k, seed=seed, rule=rule)


def _trajectory_set(results, k, epsilon, seed, out_dir: Path) -> dict:
    waypoints = [r.waypoints[r.waypoint_mask.all(axis=1)] for r in results.get(TRAIN_SPLIT, []) if r.waypoints is not None]
    waypoints = np.concatenate(waypoints) if waypoints else np.zeros((0, len(HORIZONS_S), 2))
    if len(waypoints) == 0:
        return {"file": None, "reason": f"no {TRAIN_SPLIT} frame with every horizon valid"}
    from wild_drive.models.planners.trajectory_set import epsilon_cover

    cover = epsilon_cover(waypoints, epsilon=epsilon, max_size=k).astype(np.float32)
    anchors = kmeans_anchors(waypoints, k=k, seed=seed)
    save_npy(out_dir / "trajectory_set.npy", cover)
    save_npy(out_dir / "anchors.npy", anchors)
    return {"file": "trajectory_set.npy", "shape": list(cover.shape), "epsilon_m": epsilon, "anchors_file": "anchors.npy",
            "anchors_shape": list(anchors.shape), "horizons_s": list(HORIZONS_S), "fitted_on": int(len(waypoints))}
