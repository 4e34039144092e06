"""Action vocabulary: K-means on 10 s futures, clusters mapped to actions by geometry."""

from __future__ import annotations

import numpy as np
import pytest

from _build_motion import arc_ego_offset
from wild_drive.batch import ACTIONS
from wild_drive.build.actions import ActionRule, ActionVocabulary, geometric_action

STEPS = np.arange(1, 21) * 0.5  # the builder's dense future: 0.5 s .. 10 s


def future(speed: float, yaw_rate: float) -> np.ndarray:
    return np.stack([arc_ego_offset(h, speed, yaw_rate) for h in STEPS])  # (20, 2)


def training_futures(rng: np.random.Generator) -> np.ndarray:
    out = []
    for _ in range(60):
        out.append(future(rng.uniform(2, 6), rng.normal(0, 0.01)))  # straight
        out.append(future(rng.uniform(2, 5), rng.uniform(0.08, 0.2)))  # left (yaw rate > 0)
        out.append(future(rng.uniform(2, 5), -rng.uniform(0.08, 0.2)))  # right
        out.append(future(rng.uniform(0, 0.1), rng.normal(0, 0.05)))  # stopped
    return np.stack(out) + rng.normal(0, 0.05, (240, 20, 2))


@pytest.fixture(scope="module")
def vocab() -> ActionVocabulary:
    return ActionVocabulary.fit(training_futures(np.random.default_rng(0)), step_s=0.5, k=12, seed=0)


@pytest.mark.parametrize(
    "speed, yaw_rate, expected",
    [(4.0, 0.0, "go_straight"), (3.5, 0.14, "turn_left"), (3.5, -0.14, "turn_right"), (0.02, 0.0, "stop")],
)
def test_trajectories_land_in_their_class(vocab, speed, yaw_rate, expected):
    action, from_centre = vocab.assign(future(speed, yaw_rate)[None], np.ones((1, 20), bool))
    assert from_centre[0]
    assert ACTIONS[action[0]] == expected


def test_every_action_has_a_centre(vocab):
    assert set(ACTIONS[i] for i in vocab.centre_actions) == set(ACTIONS)


def test_partial_future_uses_rule_on_longest_horizon(vocab):
    f = future(3.0, -0.3)  # sharp right
    mask = np.zeros((1, 20), bool)
    mask[0, :6] = True  # only 3 s of future
    action, from_centre = vocab.assign(np.where(mask[..., None], f[None], 0.0), mask)
    assert not from_centre[0] and ACTIONS[action[0]] == "turn_right"
    empty, _ = vocab.assign(np.zeros((1, 20, 2)), np.zeros((1, 20), bool))
    assert ACTIONS[empty[0]] == "stop"


def test_rule_thresholds():
    rule = ActionRule(stop_speed=0.5, turn_angle_deg=10.0)
    ends = np.array([[0.0, 30.0], [-8.0, 20.0], [8.0, 20.0], [1.0, 2.0]])
    assert [ACTIONS[a] for a in rule(ends, np.full(4, 10.0))] == ["go_straight", "turn_left", "turn_right", "stop"]
    assert [ACTIONS[a] for a in geometric_action(ends[:, None], np.ones((4, 1), bool), 10.0, rule)] == [
        "go_straight",
        "turn_left",
        "turn_right",
        "stop",
    ]


def test_round_trip_through_metadata(vocab):
    again = ActionVocabulary.from_dict(vocab.to_dict())
    probes = np.stack([future(4, 0), future(3, 0.15), future(3, -0.15), future(0.01, 0)])
    np.testing.assert_array_equal(
        again.assign(probes, np.ones((4, 20), bool))[0], vocab.assign(probes, np.ones((4, 20), bool))[0]
    )
