"""The plain progress line's pieces (``training/callbacks.py``); the line itself: ``test_train_e2e.py``."""

from __future__ import annotations

import pytest

from wild_drive.training.callbacks import LineProgress, duration


def test_durations_read_as_a_person_says_them():
    assert [duration(s) for s in (0, 44.6, 60, 725, 3600, 3725.0)] == ["0 s", "45 s", "1 min 00 s", "12 min 05 s",
                                                                       "1 h 00 min", "1 h 02 min"]


def test_a_negative_step_interval_is_refused():
    with pytest.raises(ValueError, match="every_n_steps"):
        LineProgress(every_n_steps=-1)
