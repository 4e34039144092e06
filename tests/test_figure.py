"""The prediction figure's trajectories: the truth under the prediction, the chosen mode on top; ``make figures``'
checkpoint lookup."""

from __future__ import annotations

import json

import matplotlib.pyplot as plt
import pytest
import torch

from wild_drive.figures import main as figures_main
from wild_drive.inference.figure import prediction_figure

CX = 32.0  # the test camera's principal point (pixels): a path straight ahead ends on this column
# three modes (x right, y forward, metres): left, straight ahead, right; the middle one scores highest
TRAJS = [
    [[-1.0, 5.0], [-3.0, 10.0], [-6.0, 15.0]],
    [[0.0, 5.0], [0.0, 10.0], [0.0, 15.0]],
    [[1.0, 5.0], [3.0, 10.0], [6.0, 15.0]],
]
SCORES = [0.2, 0.7, 0.1]


def record(known: bool) -> dict:
    rec = {
        "trajs": TRAJS,
        "mode_scores": SCORES,
        "known": known,
        "camera_present": True,
        "lidar_present": False,
        "sequence": "seq",
        "timestamp": 1,
        "slots": {},
        "routing": {},
        "seconds": {},
    }
    if known:  # the truth is the chosen mode's path: where they agree, both must stay visible
        rec.update(waypoints=TRAJS[1], waypoint_mask=[True, True, True], labels={})
    return rec


def sample() -> dict:
    # vehicle (X right, Y forward, Z up) -> camera (x right, y down, z forward), the camera 1.7 m above the ground
    rt = torch.tensor([[1.0, 0, 0, 0], [0, 0, -1, 0], [0, 1, 0, 0], [0, 0, 0, 1]])
    k = torch.tensor([[40.0, 0, CX], [0, 40.0, 18.0], [0, 0, 1]])
    return {"image": torch.zeros(3, 36, 64), "points": torch.zeros(0, 4), "cam_K": k, "cam_RT": rt}


def path_lines(ax) -> list:
    return [line for line in ax.lines if line.get_color() in ("red", "lime")]  # not the vehicle's marker


@pytest.mark.parametrize("panel", [0, 1], ids=["camera", "bev"])
def test_the_truth_is_drawn_first_and_widest_the_chosen_mode_last(panel):
    fig = prediction_figure(record(known=True), sample())
    try:
        lines = path_lines(fig.axes[panel])
        assert [line.get_color() for line in lines] == ["lime", "red", "red", "red"]
        truth, *others, chosen = lines
        if panel == 1:  # BEV: the last line ends where the top-scored mode ends
            assert chosen.get_xydata()[-1].tolist() == TRAJS[1][-1]
        else:  # camera: the straight-ahead mode ends on the principal column, the others off it
            assert chosen.get_xdata()[-1] == pytest.approx(CX)
            assert all(abs(line.get_xdata()[-1] - CX) > 1 for line in others)
        assert truth.get_linewidth() > chosen.get_linewidth() > max(line.get_linewidth() for line in others)
        assert chosen.get_alpha() in (None, 1.0) and all(line.get_alpha() < 1 for line in others)
    finally:
        plt.close(fig)


def test_without_truth_the_chosen_mode_is_still_drawn_last():
    fig = prediction_figure(record(known=False), sample())
    try:
        lines = path_lines(fig.axes[1])
        assert [line.get_color() for line in lines] == ["red"] * 3
        assert lines[-1].get_xydata()[-1].tolist() == TRAJS[1][-1]
    finally:
        plt.close(fig)


@pytest.mark.parametrize("make_ckpt", ["nothing", "run without done.json", "done.json naming a missing file"])
def test_figures_without_a_checkpoint_says_so_and_how_to_get_one(make_ckpt, tmp_path, capsys):
    run = tmp_path / "train"
    if make_ckpt != "nothing":
        (run / "phase2").mkdir(parents=True)
    if make_ckpt == "done.json naming a missing file":
        (run / "phase2" / "done.json").write_text(json.dumps({"best": str(run / "phase2" / "gone.ckpt")}))
    with pytest.raises(SystemExit) as exit_:
        figures_main(["--ckpt", str(run), "--out", str(tmp_path / "images")])
    err = capsys.readouterr().err
    assert exit_.value.code == 2 and "no checkpoint" in err and str(run) in err and "make demo" in err
    assert not (tmp_path / "images").exists()
