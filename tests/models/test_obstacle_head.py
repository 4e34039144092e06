"""``obstacle_head`` ``cells``: the BEV-cell target of the labelled obstacle, its decoding, and the head's loss."""

from __future__ import annotations

import math

import pytest
import torch

from wild_drive import registry
from wild_drive.batch import Batch
from wild_drive.models.heads.obstacle_targets import decode_locations, location_targets
from wild_drive.models.scene import scene_features
from wild_drive.plugins import discover

RANGE, CELL, GRID = (-8.0, -4.0, -3.0, 8.0, 12.0, 1.0), 2.0, (8, 8)  # rows along y from -4 m, cols along x from -8 m
NOWHERE = (math.nan, math.nan)


@pytest.fixture(autouse=True)
def _builtins():
    discover(None)


def test_the_target_peaks_at_the_obstacles_cell_and_sums_to_one():
    xy = torch.tensor(
        [[-2.9, 7.2], [5.0, -3.0], NOWHERE, [0.0, 30.0], [-9.0, 2.0]]
    )  # cells (5, 2), (0, 6), -, out, out
    target = location_targets(xy, RANGE, CELL, GRID, sigma=1.0)
    assert target.shape == (5, 8 * 8 + 1)
    torch.testing.assert_close(target.sum(1), torch.ones(5))
    assert target[0].argmax().item() == 5 * 8 + 2 and target[1].argmax().item() == 0 * 8 + 6
    assert target[0, -1] == 0 and target[1, -1] == 0
    assert target[2:, -1].tolist() == [1.0, 1.0, 1.0]  # no obstacle, beyond the grid ahead, beside it
    wide = location_targets(xy[:1], RANGE, CELL, GRID, sigma=3.0)
    assert wide[0].max() < target[0].max()  # a larger sigma spreads the same mass over more cells


def test_decoding_a_target_gives_the_cell_centre_of_the_obstacle():
    xy = torch.tensor([[-2.9, 7.2], [5.0, -3.0], NOWHERE])
    decoded = decode_locations(location_targets(xy, RANGE, CELL, GRID, sigma=0.5).log(), RANGE, CELL, GRID)
    torch.testing.assert_close(decoded[:2], torch.tensor([[-3.0, 7.0], [5.0, -3.0]]))
    assert torch.isnan(decoded[2]).all()


def lidar_scene(marked: list[int | None]) -> "object":
    """BEV tokens (B, 8, 8, 2): channel 0 is 1 at each sample's marked cell (None: nowhere), channel 1 is 1 elsewhere."""
    tokens = torch.zeros(len(marked), *GRID, 2)
    tokens[..., 1] = 1.0
    for b, cell in enumerate(marked):
        if cell is not None:
            tokens[b, cell // 8, cell % 8] = torch.tensor([1.0, 0.0])
    b = len(marked)
    return scene_features(
        lidar_bev=tokens,
        camera_features=None,
        cam_K=torch.eye(3).expand(b, 3, 3),
        cam_RT=torch.eye(4).expand(b, 4, 4),
        lidar_present=torch.ones(b, dtype=torch.bool),
        camera_present=torch.zeros(b, dtype=torch.bool),
        point_cloud_range=RANGE,
        bev_cell=CELL,
    )


def batch_with(xy: torch.Tensor | None, present: torch.Tensor | None = None) -> Batch:
    b = 2
    extras = (
        {}
        if xy is None
        else {"obstacle_xy": xy, "obstacle_present": torch.ones(b, dtype=torch.bool) if present is None else present}
    )
    return Batch(
        image=torch.zeros(b, 3, 4, 4),
        points=torch.zeros(b, 1, 4),
        points_mask=torch.zeros(b, 1, dtype=torch.bool),
        cam_K=torch.eye(3).expand(b, 3, 3),
        cam_RT=torch.eye(4).expand(b, 4, 4),
        camera_present=torch.zeros(b, dtype=torch.bool),
        lidar_present=torch.ones(b, dtype=torch.bool),
        waypoints=torch.zeros(b, 4, 2),
        waypoint_mask=torch.ones(b, 4, dtype=torch.bool),
        velocity=torch.zeros(b, 2),
        action=torch.zeros(b, dtype=torch.long),
        caption=[""] * b,
        labels=[{}] * b,
        sequence=["s"] * b,
        timestamp=[0] * b,
        weather=["sunny"] * b,
        illumination=["daylight"] * b,
        extras=extras,
    )


def test_a_head_that_reads_the_marked_cell_locates_the_obstacle_and_has_a_low_loss():
    head = registry.build("obstacle_head", {"name": "cells", "sigma": 0.3}, in_dim=2)
    with torch.no_grad():  # LayerNorm keeps (+-1, -+1): the marked cell +20, the others -20; "nothing" reads the mean
        head.cells[1].weight.copy_(torch.tensor([[10.0, -10.0]]))
        head.cells[1].bias.zero_()
        head.nothing[1].weight.copy_(torch.tensor([[-10.0, 10.0]]))
        head.nothing[1].bias.fill_(-25.0)
    scene = lidar_scene([5 * 8 + 2, None])
    decoded = head.locate(scene)
    torch.testing.assert_close(decoded[0], torch.tensor([-3.0, 7.0]))
    assert torch.isnan(decoded[1]).all()  # no marked cell: every cell at -20, "nothing" (~ -5) wins

    # the soft target's neighbour cells (~0.4 % each at sigma 0.3) cost ~40 nats apiece, so compare
    # with a head that finds the obstacle in the wrong cell rather than with zero
    right = head.loss(scene, batch_with(torch.tensor([[-3.0, 7.0], NOWHERE])))
    wrong = head.loss(scene, batch_with(torch.tensor([[5.0, 9.0], [-3.0, 7.0]])))
    assert right.item() < 1.0 and wrong.item() > 20.0
    only_second = head.loss(scene, batch_with(torch.tensor([[5.0, 9.0], NOWHERE]), present=torch.tensor([False, True])))
    assert only_second.item() < 1e-3  # the first sample has no target, so its wrong location does not count


def test_the_loss_is_none_without_targets_and_the_head_needs_lidar():
    head = registry.build("obstacle_head", {"name": "cells"}, in_dim=2)
    scene = lidar_scene([3, None])
    assert head.loss(scene, batch_with(None)) is None
    assert (
        head.loss(scene, batch_with(torch.tensor([NOWHERE, NOWHERE]), present=torch.zeros(2, dtype=torch.bool))) is None
    )
    camera_only = scene_features(
        lidar_bev=None,
        camera_features=torch.zeros(1, 2, 2, 2),
        cam_K=torch.eye(3)[None],
        cam_RT=torch.eye(4)[None],
        lidar_present=torch.zeros(1, dtype=torch.bool),
        camera_present=torch.ones(1, dtype=torch.bool),
        camera_stride=16,
    )
    with pytest.raises(ValueError, match="no LiDAR encoder"):
        head(camera_only)
    with pytest.raises(ValueError, match="sigma must be > 0"):
        registry.build("obstacle_head", {"name": "cells", "sigma": 0.0}, in_dim=2)


def test_each_cell_takes_the_role_of_the_obstacle_centred_in_it():
    from wild_drive.models.heads.obstacle_targets import role_targets

    # (x, y, code): cell (5, 2) holds an "off" and a "corridor" one, (0, 6) a "beside" one; then one beyond the grid
    # ahead, one beside it, and a padding row
    roles = torch.tensor(
        [[[-2.9, 7.2, 3.0], [-3.4, 6.6, 1.0], [5.0, -3.0, 2.0], [0.0, 30.0, 1.0], [-9.0, 2.0, 2.0], [0.0, 0.0, 0.0]]]
    )
    target = role_targets(roles, RANGE, CELL, GRID)
    assert target.shape == (1, 64) and target.dtype == torch.long
    assert {i: int(target[0, i]) for i in target[0].nonzero().flatten().tolist()} == {5 * 8 + 2: 1, 0 * 8 + 6: 2}
    only_off = role_targets(roles[:, :1], RANGE, CELL, GRID)
    assert int(only_off[0, 5 * 8 + 2]) == 3 and int(only_off.count_nonzero()) == 1


def role_batch(roles: torch.Tensor, present: list[bool]) -> Batch:
    batch = batch_with(None)
    batch.extras.update(obstacle_roles=roles, obstacle_roles_present=torch.tensor(present))
    return batch


def test_cells_roles_learns_the_roles_and_skips_samples_without_a_list():
    torch.manual_seed(0)
    head = registry.build("obstacle_head", {"name": "cells_roles", "role_weight": 1.0, "empty_weight": 0.5}, in_dim=3)
    tokens = torch.zeros(2, *GRID, 3)  # channel 0 marks an obstacle on the corridor, 1 one beside it, 2 an empty cell
    tokens[..., 2] = 1.0
    tokens[0, 5, 2], tokens[1, 0, 6] = torch.tensor([1.0, 0.0, 0.0]), torch.tensor([0.0, 1.0, 0.0])
    scene = scene_features(
        lidar_bev=tokens,
        camera_features=None,
        cam_K=torch.eye(3).expand(2, 3, 3),
        cam_RT=torch.eye(4).expand(2, 4, 4),
        lidar_present=torch.ones(2, dtype=torch.bool),
        camera_present=torch.zeros(2, dtype=torch.bool),
        point_cloud_range=RANGE,
        bev_cell=CELL,
    )
    roles = torch.tensor([[[-3.0, 7.0, 1.0]], [[5.0, -3.0, 2.0]]])  # cell (5, 2): corridor; cell (0, 6): beside
    batch = role_batch(roles, [True, True])
    assert head.loss(scene, batch_with(None)) is None  # neither target: no loss
    optimiser = torch.optim.Adam(head.parameters(), lr=0.05)
    first = head.role_loss(scene, batch).item()
    for _ in range(100):
        optimiser.zero_grad()
        head.loss(scene, batch).backward()
        optimiser.step()
    assert head.role_loss(scene, batch).item() < 0.1 * first
    predicted = head.role_logits(scene).argmax(-1)  # (2, 64)
    assert {(b, i, int(predicted[b, i])) for b, i in predicted.nonzero().tolist()} == {
        (0, 5 * 8 + 2, 1),
        (1, 0 * 8 + 6, 2),
    }
    # a sample without a list adds nothing: with only sample 1 listed, sample 0's (now wrong) code does not count
    wrong = role_batch(torch.tensor([[[-3.0, 7.0, 3.0]], [[5.0, -3.0, 2.0]]]), [False, True])
    right = role_batch(roles, [False, True])
    torch.testing.assert_close(head.role_loss(scene, wrong), head.role_loss(scene, right))
    assert head.role_loss(scene, wrong) < head.role_loss(
        scene, role_batch(wrong.extras["obstacle_roles"], [True, True])
    )
    assert head.role_loss(scene, role_batch(roles, [False, False])) is None
    with pytest.raises(ValueError, match="empty_weight in"):
        registry.build("obstacle_head", {"name": "cells_roles", "empty_weight": 0.0}, in_dim=2)
