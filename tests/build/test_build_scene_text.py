"""The scene_text annotator: ORAD-3D-style scene descriptions -> canonical labels."""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest

from wild_drive.data.annotators.base import SCENE_SLOTS, AnnotationFailure
from wild_drive.data.annotators.scene_text import SceneTextAnnotator, parse_scene_text, split_fields
from wild_drive.vocab import vocabularies

# Hand-written in the wording of ORAD-3D's Qwen2.5-VL answers (not the synthetic generator's), with
# the labels a reader would give them.
WRITTEN = [
    (
        "1.Weather: Clear and sunny, daytime with good visibility. 2.Passable Area: A dirt road extends ahead, "
        "slightly uneven but unobstructed, the passable area is in front-left. 3.Obstacles Affecting Vehicle "
        "Movement: A large tree close by on the right side. 4.Recommended Driving Decision: Go straight slowly.",
        {
            "weather": "sunny",
            "illumination": "daylight",
            "availability": "clear",
            "free_space": "front_left",
            "terrain": "dirt",
            "difficulty": "moderate",
            "obstacle": "tree",
            "obstacle_direction": "right",
            "obstacle_distance": "near",
            "action": "go_straight",
        },
    ),
    (
        "1. Weather: Overcast, dusk. 2. Passable Area: Muddy grassland, difficult to drive; partially blocked by "
        "bushes, free space to the right. 3. Obstacles Affecting Vehicle Movement: No obvious obstacles. "
        "4. Recommended Driving Decision: Turn right carefully.",
        {
            "weather": "cloudy",
            "illumination": "twilight",
            "availability": "partially_blocked",
            "free_space": "right",
            "terrain": "mud",
            "difficulty": "hard",
            "obstacle": "none",
            "obstacle_direction": "none",
            "obstacle_distance": "none",
            "action": "turn_right",
        },
    ),
    (
        "1.Weather: Light snow at night. 2.Passable Area: Snow-covered track, smooth, open towards the front. "
        "3.Obstacles Affecting Vehicle Movement: A parked truck in the distance ahead to the left. "
        "4.Recommended Driving Decision: Stop and wait.",
        {
            "weather": "snowy",
            "illumination": "darkness",
            "availability": "clear",
            "free_space": "front",
            "terrain": "snow",
            "difficulty": "easy",
            "obstacle": "vehicle",
            "obstacle_direction": "front_left",
            "obstacle_distance": "far",
            "action": "stop",
        },
    ),
]


@pytest.mark.parametrize("text, expected", WRITTEN)
def test_parses_orad_style_text(text, expected):
    assert parse_scene_text(text) == expected


def test_fields_are_split_by_their_headers():
    fields = split_fields(WRITTEN[0][0])
    assert set(fields) == {"text", "weather", "passable", "obstacles", "decision"}
    assert fields["decision"] == "Go straight slowly."


def random_labels(rng: np.random.Generator) -> dict:
    vocab = vocabularies()
    labels = {s: str(rng.choice(vocab[s])) for s in SCENE_SLOTS}
    if labels["obstacle"] == "none":
        labels["obstacle_direction"] = labels["obstacle_distance"] = "none"
    else:
        labels["obstacle_direction"] = str(rng.choice(vocab["obstacle_direction"][1:]))
        labels["obstacle_distance"] = str(rng.choice(vocab["obstacle_distance"][1:]))
    return labels


def test_recovers_every_value_from_the_synthetic_generator():
    from wild_drive.synth.scene_text import compose

    rng = np.random.default_rng(1)
    annotator = SceneTextAnnotator()
    wrong: Counter = Counter()
    n = 600
    for _ in range(n):
        labels = random_labels(rng)
        text = compose(
            {**labels, "suggested_action": str(rng.choice(vocabularies()["action"])), "obstacle_range_m": 9.0}, rng
        )
        got = annotator.from_text(text)
        wrong.update(s for s in SCENE_SLOTS if got[s] != labels[s])
    print(
        f"scene_text agreement on {n} generated texts: {100 * (1 - sum(wrong.values()) / (n * len(SCENE_SLOTS))):.2f} %"
    )
    assert not wrong, wrong


def test_world_scene_text_matches_oracle_labels(tiny_world):
    from wild_drive.data.orad3d import ORAD3D

    ds = ORAD3D(tiny_world)
    annotator = SceneTextAnnotator()
    agree = total = 0
    for split in ds.splits:
        for seq in ds.sequences(split):
            for ts in seq.timestamps:
                frame = seq.frame(ts)
                if frame.scene_text() is None:
                    continue
                oracle, parsed = frame.labels(), annotator(frame)
                agree += sum(parsed[s] == oracle[s] for s in SCENE_SLOTS)
                total += len(SCENE_SLOTS)
    assert total > 0
    print(f"scene_text vs oracle on the tiny world: {100 * agree / total:.2f} % of {total} slot values")
    assert agree / total >= 0.99


def test_unmapped_slot_is_counted_and_named():
    annotator = SceneTextAnnotator()
    text = WRITTEN[0][0].replace("A large tree close by on the right side.", "Something strange.")
    with pytest.raises(AnnotationFailure) as info:
        annotator.from_text(text)
    assert "obstacle_direction" in str(info.value) and info.value.reason.startswith("scene_text: no ")
    assert annotator.unmapped["obstacle_direction"] == 1 and annotator.unmapped["obstacle_distance"] == 1
    lenient = SceneTextAnnotator(on_unmapped="default").from_text(text)
    assert lenient["obstacle"] == "unknown" and set(SCENE_SLOTS) <= set(lenient)
