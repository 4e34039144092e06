"""Labels use the closed vocabularies; the scene text recovers them; motion is caused by the scene."""

from __future__ import annotations

import subprocess
import sys

import numpy as np

from wild_drive.batch import SLOTS
from wild_drive.data.orad3d import ORAD3D
from wild_drive.vocab import vocabularies


def test_labels_in_vocabulary_and_text_parses_back(world_root):
    from wild_drive.synth.scene_text import parse

    vocab = vocabularies()
    ds = ORAD3D(world_root)
    n = 0
    for split in ds.splits:
        for seq in ds.sequences(split):
            for ts in seq.timestamps:
                frame = seq.frame(ts)
                labels = frame.labels()
                for slot in SLOTS:
                    if slot == "action":
                        assert slot not in labels
                        continue
                    assert labels[slot] in vocab[slot], (slot, labels[slot])
                parsed = parse(frame.scene_text())
                for slot in SLOTS:
                    if slot != "action":
                        assert parsed[slot] == labels[slot], (slot, frame.scene_text())
                assert parsed["suggested_action"] == labels["suggested_action"]
                n += 1
    assert n > 20


def test_text_wording_varies():
    from wild_drive.synth.scene_text import compose, parse

    labels = {"weather": "foggy", "illumination": "twilight", "availability": "partially_blocked", "free_space": "front_left",
              "terrain": "rock", "difficulty": "hard", "obstacle": "unknown", "obstacle_direction": "front_right",
              "obstacle_distance": "near", "obstacle_range_m": 7.2, "suggested_action": "turn_left"}
    texts = {compose(labels, np.random.default_rng(i)) for i in range(20)}
    assert len(texts) > 5
    for text in texts:
        assert {k: v for k, v in parse(text).items() if k in labels} == {k: v for k, v in labels.items() if k != "obstacle_range_m"}


def test_blocked_track_stops_the_vehicle_and_partial_blockage_swerves(scene_factory):
    seq, _ = scene_factory("cloudy", "daylight", seed=21, block_probability=1.0, duration_s=30.0, frame_stride=10)
    ego = seq.ego
    assert ego.s_stop is not None
    assert ego.v[-1] == 0.0 and ego.s[-1] <= ego.s_stop + 1e-6
    seq2, _ = scene_factory("cloudy", "daylight", seed=22, partial_probability=1.0, beside_probability=0.0,
                            block_probability=0.0, duration_s=30.0, frame_stride=10)
    partial = [ob for ob in seq2.obstacles if ob.role == "partial" and ob.s < seq2.ego.s[-1]]
    assert partial
    for ob in partial:
        k = int(np.argmin(np.abs(seq2.ego.s - ob.s)))
        assert np.sign(seq2.ego.d[k]) == -np.sign(ob.d) and abs(seq2.ego.d[k]) > 0.3  # away from the obstacle


def test_cli_help_is_fast_and_names_presets():
    out = subprocess.run([sys.executable, "-m", "wild_drive.synth", "--help"], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0
    assert "preset: mini, tiny" in out.stdout or ("mini" in out.stdout and "tiny" in out.stdout)


def test_make_world_is_deterministic(tmp_path):
    from wild_drive.synth import make_world

    kw = dict(splits={"training": 1, "validation": 0, "testing": 0}, duration_s=0.3, image_width=64, image_height=36,
              lidar={"azimuth_res_deg": 4.0})
    a = make_world(tmp_path / "a", preset="tiny", seed=4, **kw)
    b = make_world(tmp_path / "b", preset="tiny", seed=4, **kw)
    for sub in ("image_data", "lidar_data", "labels"):
        fa = sorted((a / "training").glob(f"*/{sub}/*"))
        fb = sorted((b / "training").glob(f"*/{sub}/*"))
        assert [f.name for f in fa] == [f.name for f in fb] and fa
        assert all(x.read_bytes() == y.read_bytes() for x, y in zip(fa, fb))
