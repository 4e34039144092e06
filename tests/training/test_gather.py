"""Test records sharded across ranks and gathered once: ``interleave`` inverts torch's DistributedSampler (padding
dropped); a two-process gloo ``trainer.test`` (Lightning's own sampler injection, the module's ``on_test_epoch_end``)
ends on every rank with the one-process records, so the trajectory report is the one-process report."""

from __future__ import annotations

import json
from pathlib import Path

import lightning as L
import pytest
import torch
from torch.utils.data import DataLoader, DistributedSampler

from wild_drive.training.gather import interleave
from wild_drive.training.module import WildDriveModule
from wild_drive.training.records import trajectory_metrics
from wild_drive.training.sampler import EpochSeededSampler

HORIZONS = (1.0, 2.0)
SIZE = 7  # odd: two ranks need one padded sample


@pytest.mark.parametrize("total, world", [(7, 2), (8, 2), (7, 3), (2, 3), (1, 1)])
def test_interleave_inverts_the_distributed_sampler(total, world):
    shards = [list(DistributedSampler(range(total), num_replicas=world, rank=r, shuffle=False)) for r in range(world)]
    assert sum(map(len, shards)) >= total  # padded to equal shards
    assert interleave(shards, total) == list(range(total))


def test_interleave_keeps_what_limited_shards_hold():
    assert interleave([[0, 2], [1, 3]], total=9) == [0, 1, 2, 3]


class _Frames(torch.utils.data.Dataset):
    """Frame ``i``: waypoints and a prediction that differ per frame, so a duplicated or missing frame moves the
    report."""

    def __len__(self) -> int:
        return SIZE

    def __getitem__(self, i: int) -> dict:
        return {"index": i}


def _record(i: int) -> dict:
    return {
        "index": i,
        "trajs": [[[0.5 * i, 1.0 + i], [i, 2.0 + 2 * i]]],
        "mode_logits": [0.0],
        "waypoints": [[0.0, 1.0], [0.0, 2.0 + i]],
        "waypoint_mask": [True, i % 3 != 0],
    }


class _Recorder(L.LightningModule):
    """The test loop of WildDriveModule (its ``test_records`` and ``on_test_epoch_end``) on stand-in frames."""

    on_test_epoch_start = WildDriveModule.on_test_epoch_start
    on_test_epoch_end = WildDriveModule.on_test_epoch_end

    def __init__(self, out_dir: str) -> None:
        super().__init__()
        self.out_dir = out_dir
        self.test_records: list[dict] = []
        self.seen: list[int] = []  # the frames this rank ran

    def test_step(self, batch, batch_idx):
        self.seen.extend(int(i) for i in batch["index"])
        self.test_records.extend(_record(int(i)) for i in batch["index"])

    def on_test_end(self) -> None:
        Path(self.out_dir, f"rank{self.global_rank}.json").write_text(json.dumps([self.seen, self.test_records]))

    def test_dataloader(self):
        data = _Frames()
        return DataLoader(
            data, batch_size=2, sampler=EpochSeededSampler(len(data), seed=0, shuffle=False, dataset=data)
        )


@pytest.mark.slow
def test_two_gloo_ranks_gather_the_one_process_report(tmp_path):
    want = [_record(i) for i in range(SIZE)]
    trainer = L.Trainer(
        accelerator="cpu",
        devices=2,
        strategy="ddp_fork",
        logger=False,
        enable_checkpointing=False,
        enable_progress_bar=False,
        enable_model_summary=False,
    )
    trainer.test(_Recorder(str(tmp_path)))
    seen = []
    for rank in range(2):
        ran, got = json.loads((tmp_path / f"rank{rank}.json").read_text())
        seen.append(ran)
        assert got == want
    assert seen == [[0, 2, 4, 6], [1, 3, 5, 0]]  # sharded by Lightning's sampler, frame 0 padding rank 1
    assert trajectory_metrics(got, HORIZONS) == trajectory_metrics(want, HORIZONS)
    shard = [_record(i) for i in DistributedSampler(range(SIZE), num_replicas=2, rank=0, shuffle=False)]
    assert trajectory_metrics(shard, HORIZONS) != trajectory_metrics(
        want, HORIZONS
    )  # rank 0's shard alone would not do
