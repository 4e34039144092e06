"""``lr_factor``: the learning-rate schedule of phase 1, once or started again after the encoder warm-up."""

from __future__ import annotations

import math

import pytest

from wild_drive.training.schedule import lr_factor


def test_one_segment_rises_then_falls_to_a_tenth():
    factors = [lr_factor(step, 100, 10) for step in range(100)]
    assert factors[:10] == pytest.approx([(k + 1) / 10 for k in range(10)])
    assert factors[10] == pytest.approx(1.0)
    assert all(a >= b for a, b in zip(factors[10:], factors[11:]))
    assert factors[-1] == pytest.approx(0.1 + 0.45 * (1 + math.cos(math.pi * 89 / 90)))
    assert lr_factor(100, 100, 10) == pytest.approx(0.1)
    assert lr_factor(0, 100, 50) == pytest.approx(0.1)  # the warm-up is at most a tenth of the run: 10 steps


def test_a_restart_runs_the_same_schedule_over_what_is_left():
    total, restart = 100, 40
    first = [lr_factor(step, total, 20, restart) for step in range(restart)]
    assert first == pytest.approx([lr_factor(step, restart, 20) for step in range(restart)])
    second = [lr_factor(step, total, 20, restart) for step in range(restart, total)]
    assert second == pytest.approx([lr_factor(step, total - restart, 20) for step in range(total - restart)])
    assert lr_factor(restart - 1, total, 20, restart) < 0.2 and lr_factor(
        restart + 5, total, 20, restart
    ) == pytest.approx(1.0)
    assert [lr_factor(s, total, 20, 0) for s in range(total)] == [lr_factor(s, total, 20) for s in range(total)]
