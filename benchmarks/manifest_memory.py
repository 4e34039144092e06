"""Resident memory of an OR-C2P manifest opened for training: the records as a parsed list against the dataset's
streaming index, for a manifest of N synthetic records in the builder's layout (ORAD-3D: 57k frame pairs).

Each way is measured in a fresh interpreter (``--measure``): its resident set (VmRSS) after the imports, then after
opening the manifest and reading every record once; the difference is what the records cost.

    python benchmarks/manifest_memory.py --records 57000
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

WAYS = {
    "list": "read_manifest(path): every record parsed and held (the dataset before streaming)",
    "dataset": "ORC2PDataset(path): records read from the file when asked (ManifestRecords)",
}


def synthetic_record(index: int, sequences: int) -> dict:
    """A record as the builder writes it (fields, sizes), for frame ``index`` of one of ``sequences`` sequences."""
    import numpy as np

    from wild_drive.batch import ACTIONS, HORIZONS_S, SLOTS
    from wild_drive.build.manifest import finish_record
    from wild_drive.vocab import vocabularies

    vocab = vocabularies()
    rng = np.random.default_rng(index)
    sequence, timestamp = f"seq{index % sequences:04d}", 1_600_000_000_000 + 100 * index
    paths = {
        kind: f"training/{sequence}/{folder}/{timestamp}{suffix}"
        for kind, folder, suffix in (
            ("calib", "calib", ".txt"),
            ("image", "image_data", ".png"),
            ("lidar", "lidar_data", ".bin"),
            ("scene", "scene_data", ".txt"),
            ("freespace", "gt_image", "_fillcolor.png"),
        )
    }
    partial = {
        "split": "training",
        "sequence": sequence,
        "timestamp": timestamp,
        "frame_index": index // sequences,
        "time_s": round(0.1 * (index // sequences), 3),
        "paths": paths,
        "calib": {
            "cam_K": rng.normal(size=(3, 3)).round(6).tolist(),
            "cam_RT": rng.normal(size=(4, 4)).round(6).tolist(),
            "lidar_R": rng.normal(size=(3, 3)).round(6).tolist(),
            "lidar_T": rng.normal(size=3).round(6).tolist(),
        },
        "labels": {slot: vocab[slot][index % len(vocab[slot])] for slot in SLOTS if slot != "action"},
        "annotator_action": None,
        "waypoints": rng.normal(0, 10, (len(HORIZONS_S), 2)).round(4).tolist(),
        "waypoint_mask": [True] * len(HORIZONS_S),
        "velocity": rng.normal(size=2).round(4).tolist(),
        "pose": rng.normal(size=(4, 4)).round(5).tolist(),
    }
    return finish_record(partial, ACTIONS[index % len(ACTIONS)], "kmeans")


def write_world(folder: Path, records: int, sequences: int) -> Path:
    """``folder/orc2p/training.jsonl`` of ``records`` records, its metadata.json, and the empty sequence folders."""
    from wild_drive.atomic import write_json, write_jsonl

    root = folder / "root"
    for k in range(min(records, sequences)):
        (root / "training" / f"seq{k:04d}").mkdir(parents=True, exist_ok=True)
    manifest = folder / "orc2p" / "training.jsonl"
    write_jsonl(manifest, (synthetic_record(i, sequences) for i in range(records)))
    write_json(manifest.parent / "metadata.json", {"root": str(root)})
    return manifest


def rss_mb() -> float:
    status = Path("/proc/self/status")
    if status.is_file():
        line = next(x for x in status.read_text().splitlines() if x.startswith("VmRSS:"))
        return int(line.split()[1]) / 1024
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / (1024 * 1024 if sys.platform == "darwin" else 1024)


def measure(way: str, manifest: Path) -> dict:
    import gc

    from wild_drive.data.dataset import ORC2PDataset, read_manifest

    gc.collect()
    before = rss_mb()
    records = read_manifest(manifest) if way == "list" else ORC2PDataset(manifest).records
    read = sum(1 for _ in records)  # every record read once
    gc.collect()
    return {"way": way, "records": read, "rss_before_mb": round(before, 1), "rss_after_mb": round(rss_mb(), 1)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--records", type=int, default=57000, help="records in the synthetic manifest (ORAD-3D: 57k)")
    parser.add_argument("--sequences", type=int, default=150, help="sequences the records are spread over")
    parser.add_argument("--measure", nargs=2, metavar=("WAY", "MANIFEST"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.measure:
        print(json.dumps(measure(args.measure[0], Path(args.measure[1]))))
        return
    with tempfile.TemporaryDirectory() as tmp:
        manifest = write_world(Path(tmp), args.records, args.sequences)
        size_mb = manifest.stat().st_size / 2**20
        print(f"manifest: {args.records} synthetic records, {size_mb:.1f} MB on disk")
        for way, what in WAYS.items():
            run = subprocess.run(
                [sys.executable, __file__, "--measure", way, str(manifest)], capture_output=True, text=True, check=True
            )
            m = json.loads(run.stdout.strip().splitlines()[-1])
            grown = m["rss_after_mb"] - m["rss_before_mb"]
            print(f"{way:8s} resident {m['rss_after_mb']:.1f} MB, +{grown:.1f} MB for {m['records']} records: {what}")


if __name__ == "__main__":
    main()
