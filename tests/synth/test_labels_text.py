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

    labels = {
        "weather": "foggy",
        "illumination": "twilight",
        "availability": "partially_blocked",
        "free_space": "front_left",
        "terrain": "rock",
        "difficulty": "hard",
        "obstacle": "unknown",
        "obstacle_direction": "front_right",
        "obstacle_distance": "near",
        "obstacle_range_m": 7.2,
        "suggested_action": "turn_left",
    }
    texts = {compose(labels, np.random.default_rng(i)) for i in range(20)}
    assert len(texts) > 5
    for text in texts:
        assert {k: v for k, v in parse(text).items() if k in labels} == {
            k: v for k, v in labels.items() if k != "obstacle_range_m"
        }


def test_blocked_track_stops_the_vehicle_and_partial_blockage_swerves(scene_factory):
    seq, _ = scene_factory("cloudy", "daylight", seed=21, block_probability=1.0, duration_s=30.0, frame_stride=10)
    ego = seq.ego
    assert ego.s_stop is not None
    assert ego.v[-1] == 0.0 and ego.s[-1] <= ego.s_stop + 1e-6
    seq2, _ = scene_factory(
        "cloudy",
        "daylight",
        seed=22,
        partial_probability=1.0,
        beside_probability=0.0,
        block_probability=0.0,
        duration_s=30.0,
        frame_stride=10,
    )
    partial = [ob for ob in seq2.obstacles if ob.role == "partial" and ob.s < seq2.ego.s[-1]]
    assert partial
    for ob in partial:
        k = int(np.argmin(np.abs(seq2.ego.s - ob.s)))
        assert np.sign(seq2.ego.d[k]) == -np.sign(ob.d) and abs(seq2.ego.d[k]) > 0.3  # away from the obstacle


def test_cli_help_is_fast_and_names_presets():
    out = subprocess.run(
        [sys.executable, "-m", "wild_drive.synth", "--help"], capture_output=True, text=True, timeout=60
    )
    assert out.returncode == 0
    assert "preset: mini, tiny" in out.stdout or ("mini" in out.stdout and "tiny" in out.stdout)


def test_make_world_is_deterministic(tmp_path):
    from wild_drive.synth import make_world

    kw = dict(
        splits={"training": 1, "validation": 0, "testing": 0},
        duration_s=0.3,
        image_width=64,
        image_height=36,
        lidar={"azimuth_res_deg": 4.0},
    )
    a = make_world(tmp_path / "a", preset="tiny", seed=4, **kw)
    b = make_world(tmp_path / "b", preset="tiny", seed=4, **kw)
    for sub in ("image_data", "lidar_data", "labels"):
        fa = sorted((a / "training").glob(f"*/{sub}/*"))
        fb = sorted((b / "training").glob(f"*/{sub}/*"))
        assert [f.name for f in fa] == [f.name for f in fb] and fa
        assert all(x.read_bytes() == y.read_bytes() for x, y in zip(fa, fb))


PLACEMENT = dict(
    first_event_m=[7.0, 7.0],
    partial_inset_m=[1.0, 1.0],
    beside_offset_m=[2.0, 2.0],
    block_at_m=[12.0, 12.0],
    block_offset_m=[0.6, 0.6],
    partial_probability=0.5,
    beside_probability=0.5,
    duration_s=30.0,
    frame_stride=10,
)


def test_placement_options_put_the_events_where_asked(scene_factory):
    """first_event_m, partial_inset_m and beside_offset_m (world options)."""
    roles = set()
    for seed in (5, 6, 7):
        seq, _ = scene_factory("cloudy", "daylight", seed=seed, block_probability=0.0, **PLACEMENT)
        half = seq.track.width / 2
        events = [ob for ob in seq.obstacles if ob.role in ("partial", "beside")]
        assert events and abs(min(ob.s for ob in events) - 7.0) < 1e-6
        for ob in events:
            clearance = -1.0 if ob.role == "partial" else 3.0 + 2.0 if ob.cls == "building" else 0.6 + 2.0
            assert abs(abs(ob.d) - (half + clearance)) < 1e-6, (ob.role, ob.cls, ob.d, half)
            roles.add(ob.role)
    assert roles == {"partial", "beside"}


def test_placement_options_put_the_block_where_asked(scene_factory):
    """block_at_m and block_offset_m: the block stands there, still spans the track (the label stays 'blocked'), and the
    free space is the side away from its offset."""
    from wild_drive.synth.labels import drivable_labels

    sides = set()
    for seed in (5, 7, 8, 9):
        seq, _ = scene_factory("cloudy", "daylight", seed=seed, block_probability=1.0, **PLACEMENT)
        blocks = [ob for ob in seq.obstacles if ob.role == "block"]
        if seq.impassable_from is not None:  # a terrain block: no obstacle, the same place
            assert seq.impassable_from == 12.0 and not blocks
            continue
        assert len(blocks) == 1 and abs(blocks[0].s - 12.0) < 1e-6 and abs(abs(blocks[0].d) - 0.6) < 1e-6
        k = int(np.argmin(np.abs(seq.ego.s - (seq.ego.s_stop - 1.0))))
        availability, free_space = drivable_labels(seq.obstacles, seq.track, float(seq.ego.s[k]), seq.ego.pose[k], None)
        assert availability == "blocked" and free_space == ("right" if blocks[0].d > 0 else "left")
        sides.add(free_space)
    assert sides == {"left", "right"}
