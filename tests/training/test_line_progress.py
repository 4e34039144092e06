"""The plain progress line's pieces (``training/callbacks.py``); the line itself: ``test_train_e2e.py``."""

from __future__ import annotations

import re

import lightning as L
import pytest
import torch

from wild_drive.training.callbacks import LineProgress, duration


def test_durations_read_as_a_person_says_them():
    assert [duration(s) for s in (0, 44.6, 60, 725, 3600, 3725.0)] == [
        "0 s",
        "45 s",
        "1 min 00 s",
        "12 min 05 s",
        "1 h 00 min",
        "1 h 02 min",
    ]


def test_a_negative_step_interval_is_refused():
    with pytest.raises(ValueError, match="every_n_steps"):
        LineProgress(every_n_steps=-1)


class _Line(L.LightningModule):
    def __init__(self) -> None:
        super().__init__()
        self.layer = torch.nn.Linear(2, 1)

    def training_step(self, batch, _):
        return self.layer(batch[0]).pow(2).mean()

    def configure_optimizers(self):
        return torch.optim.SGD(self.parameters(), lr=0.1)


def test_a_fit_into_a_pipe_prints_each_epoch_and_every_n_steps(tmp_path, capsys):
    """capsys's stdout is no terminal: two epochs of three steps, a line every two steps and at each epoch's end."""
    data = torch.utils.data.DataLoader(torch.utils.data.TensorDataset(torch.randn(6, 2)), batch_size=2)
    trainer = L.Trainer(
        max_epochs=2,
        callbacks=[LineProgress(every_n_steps=2)],
        logger=False,
        enable_checkpointing=False,
        enable_progress_bar=False,
        enable_model_summary=False,
        default_root_dir=str(tmp_path / "phase1"),
    )
    trainer.fit(_Line(), data)
    lines = [line for line in capsys.readouterr().out.splitlines() if line.startswith("phase1 ")]
    steps = [
        re.match(r"phase1 epoch (\d)/2: step (\d)/6, \d+\.\d\d steps/s, \d+ s so far, ETA \d+ s$", line)
        for line in lines
    ]
    assert all(steps), lines
    assert [(int(m[1]), int(m[2])) for m in steps] == [(1, 2), (1, 3), (2, 4), (2, 6), (2, 6)]
    assert lines[-1].endswith("ETA 0 s")
