"""The free-space head: its targets on the camera and BEV grids (hand-built camera and masks), its masked
loss, and that it learns the road state its tokens carry."""

from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F

from wild_drive import registry
from wild_drive.batch import Batch
from wild_drive.models.heads.freespace import FreespaceCells
from wild_drive.models.heads.freespace_targets import bev_cell_targets, camera_cell_targets
from wild_drive.models.scene import scene_features
from wild_drive.plugins import discover

# The vehicle frame is X right, Y forward, Z up; the camera's x right, y down, z forward, at the vehicle origin.
VEHICLE_TO_CAMERA = torch.tensor([[1.0, 0, 0, 0], [0, 0, -1, 0], [0, 1, 0, 0], [0, 0, 0, 1]])


@pytest.fixture(autouse=True)
def _builtins():
    discover(None)


pytestmark = pytest.mark.usefixtures("one_thread")  # tests/conftest.py


def pinhole(batch: int, height: int, width: int, focal: float):
    """(B, 3, 3) K with the principal point at the image centre, (B, 4, 4) RT looking along +Y."""
    k = torch.tensor([[focal, 0, width / 2], [0, focal, height / 2], [0, 0, 1.0]])
    return k.expand(batch, 3, 3).clone(), VEHICLE_TO_CAMERA.expand(batch, 4, 4).clone()


def make_batch(
    points: torch.Tensor,
    points_mask: torch.Tensor,
    cam_K,
    cam_RT,
    height: int,
    width: int,
    freespace: torch.Tensor | None = None,
    present: torch.Tensor | None = None,
) -> Batch:
    b = points.shape[0]
    extras = {}
    if freespace is not None:
        extras = {
            "freespace": freespace,
            "freespace_present": torch.ones(b, dtype=torch.bool) if present is None else present,
        }
    return Batch(
        image=torch.zeros(b, 3, height, width),
        points=points,
        points_mask=points_mask,
        cam_K=cam_K,
        cam_RT=cam_RT,
        camera_present=torch.ones(b, dtype=torch.bool),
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


# ------------------------------------------------------------------------------------ camera cells
def test_camera_cells_average_the_mask_over_their_pixels():
    mask = torch.zeros(2, 32, 64)
    mask[0, :, :32] = 1  # left half road
    mask[1, :16] = 1  # top half road
    mask[1, :8, :16] = 0.5
    targets = camera_cell_targets(mask, (2, 4), 16)
    assert targets.shape == (2, 2, 4)
    assert targets[0].tolist() == [[1, 1, 0, 0], [1, 1, 0, 0]]
    assert targets[1].tolist() == [[0.75, 1, 1, 1], [0, 0, 0, 0]]
    # 24 rows: the second cell row covers pixel rows 16..31 of the image zero-padded to 32 rows (as the encoders pad)
    assert camera_cell_targets(mask[:, :24], (2, 4), 16)[0].tolist() == [[1, 1, 0, 0], [0.5, 0.5, 0, 0]]


@pytest.mark.parametrize(
    "height",
    [
        64,
        72,  # the tiny world: the encoders zero-pad 72 rows to 80
    ],
)
def test_a_head_that_knows_each_encoder_cell_scores_no_loss(height):
    """Road in pixel rows 48..63, i.e. exactly the tiny_cnn cells of row 3; tokens say so; the head reads them."""
    width, stride = 128, 16
    grid = registry.build("camera_encoder", {"name": "tiny_cnn"}, out_dim=8).grid_shape(height, width)
    assert grid == (-(-height // stride), width // stride)
    road_rows = torch.zeros(grid[0], dtype=torch.bool)
    road_rows[3] = True
    freespace = torch.zeros(1, height, width)
    freespace[:, 48:64] = 1
    sign = road_rows.float()[:, None].expand(grid) * 2 - 1  # (H_c, W_c) +1 road, -1 not
    tokens = torch.stack((sign, -sign), dim=-1)[None]  # (1, H_c, W_c, 2): LayerNorm keeps (+-1, -+1)
    cam_K, cam_RT = pinhole(1, height, width, 64.0)
    scene = scene_features(
        lidar_bev=None,
        camera_features=tokens,
        cam_K=cam_K,
        cam_RT=cam_RT,
        lidar_present=torch.zeros(1, dtype=torch.bool),
        camera_present=torch.ones(1, dtype=torch.bool),
        camera_stride=stride,
    )
    cells = registry.build("freespace_head", {"name": "cells", "lidar": False}, in_dim=2)
    with torch.no_grad():
        cells.camera[1].weight.copy_(torch.tensor([[10.0, -10.0]]))  # logit +-20
        cells.camera[1].bias.zero_()
    batch = make_batch(
        torch.zeros(1, 1, 4), torch.zeros(1, 1, dtype=torch.bool), cam_K, cam_RT, height, width, freespace
    )
    assert cells(scene)["camera"][0, :, 0].sign().tolist() == sign[:, 0].tolist()
    assert cells.loss(scene, batch).item() < 1e-3


# --------------------------------------------------------------------------------------- BEV cells
H, W, FOCAL = 32, 64, 32.0
RANGE, CELL, GRID = (-8.0, -4.0, -3.0, 8.0, 12.0, 1.0), 2.0, (8, 8)  # rows along y from -4 m, cols along x from -8 m


def lower_half_road(batch: int = 1) -> torch.Tensor:
    mask = torch.zeros(batch, H, W)
    mask[:, H // 2 :] = 1  # below the horizon (Z < 0 in front of the camera)
    return mask


# (x, y, z) vehicle frame, the pixel each projects to with the pinhole above, and the BEV cell (row, col)
POINTS = [
    (-2.5, 3.5, -1.0),  # u 9.1,  v 25.1: road      -> cell (3, 2)
    (3.0, 7.0, 1.0),  # u 45.7, v 11.4: non-road  -> cell (5, 5)
    (-1.0, 9.0, -1.0),  # u 28.4, v 19.6: road      -> cell (6, 3)
    (-0.5, 9.5, 1.0),  # u 30.3, v 12.6: non-road  -> cell (6, 3) too
    (1.0, -3.0, -1.0),  # behind the camera          (cell (0, 4))
    (0.0, 0.05, 0.0),  # 5 cm ahead, under min_depth: its clamped projection (16, 8) is inside the image (cell (2, 4))
    (7.0, 3.0, -1.0),  # u 106.7: right of the image (cell (3, 7))
    (-2.5, 5.5, -1.0),  # road pixel, but padding (mask False) (cell (4, 2))
    (0.5, 20.0, -1.0),  # road pixel, beyond the BEV range (would clamp to cell (7, 4))
]
PADDED = 7


def bev_problem(freespace: torch.Tensor):
    b = freespace.shape[0]
    xyz = torch.tensor(POINTS)
    points = torch.cat((xyz, torch.full((len(POINTS), 1), 0.3)), dim=1).expand(b, -1, -1).clone()  # (B, N, 4)
    points_mask = torch.ones(b, len(POINTS), dtype=torch.bool)
    points_mask[:, PADDED] = False
    cam_K, cam_RT = pinhole(b, H, W, FOCAL)
    return bev_cell_targets(points, points_mask, freespace, cam_K, cam_RT, RANGE, CELL, GRID)


def test_bev_cells_take_the_mask_at_their_points_pixels():
    mask = lower_half_road(2)
    mask[1] = 1 - mask[1]  # the second sample's sky is "road": each sample reads its own mask
    fraction, counted = bev_problem(mask)
    assert fraction.shape == counted.shape == (2, *GRID) and counted.dtype == torch.bool
    cells = [(3, 2), (5, 5), (6, 3)]
    for b in range(2):
        assert sorted(map(tuple, counted[b].nonzero().tolist())) == sorted(cells), f"sample {b}"
    assert [fraction[0][c].item() for c in cells] == [1.0, 0.0, 0.5]  # road, non-road, one of each
    assert [fraction[1][c].item() for c in cells] == [0.0, 1.0, 0.5]
    assert not fraction[~counted].any()


def test_bev_cells_average_fractional_masks():
    mask = torch.full((1, H, W), 0.25)
    mask[0, 19, 28] = 0.75  # the pixel of the third point
    fraction, counted = bev_problem(mask)
    assert fraction[0, 3, 2].item() == pytest.approx(0.25) and fraction[0, 6, 3].item() == pytest.approx(0.5)


def test_bev_cells_follow_the_encoder_grid_convention():
    """Row from y, column from x, cell (i, j) spanning [i, i + 1) * bev_cell from the range's corner (the voxel grid's floor)."""
    mask = torch.ones(1, H, W)
    xyz = torch.tensor([[-6.9, 11.9, -1.0], [-7.9, 1.1, -1.0], [7.9, 11.9, -1.0]])
    points = torch.cat((xyz, torch.zeros(3, 1)), dim=1)[None]
    cam_K, cam_RT = pinhole(1, H, W, 4.0)  # a wide lens: all three in view
    _, counted = bev_cell_targets(points, torch.ones(1, 3, dtype=torch.bool), mask, cam_K, cam_RT, RANGE, CELL, GRID)
    expected = {(7, 0), (2, 0), (7, 7)}
    assert set(map(tuple, counted[0].nonzero().tolist())) == expected
    voxel_cells = torch.stack(((xyz[:, 1] - RANGE[1]) // CELL, (xyz[:, 0] - RANGE[0]) // CELL), dim=1).long()
    assert set(map(tuple, voxel_cells.tolist())) == expected


# ------------------------------------------------------------------------------------------- head
DIM, CAM_GRID, LIDAR_GRID = 16, (2, 4), GRID


def scene_and_batch(*, camera_present=None, lidar_present=None, present=None, generator=None, freespace=None):
    """Two samples on the hand-built camera: random tokens, the fixed points above (plus a spread of ground)."""
    g = generator or torch.Generator().manual_seed(0)
    b = 2
    cam_K, cam_RT = pinhole(b, H, W, FOCAL)
    ground = torch.stack(
        (
            torch.rand(200, generator=g) * 16 - 8,
            torch.rand(200, generator=g) * 12 + 0.5,
            torch.rand(200, generator=g) * 3 - 2,
        ),
        dim=1,
    )  # (200, 3) in front of the camera
    xyz = torch.cat((torch.tensor(POINTS), ground))
    points = torch.cat((xyz, torch.zeros(len(xyz), 1)), dim=1).expand(b, -1, -1).clone()
    points_mask = torch.ones(b, len(xyz), dtype=torch.bool)
    lidar = torch.randn(b, *LIDAR_GRID, DIM, generator=g).requires_grad_()
    camera = torch.randn(b, *CAM_GRID, DIM, generator=g).requires_grad_()
    scene = scene_features(
        lidar_bev=lidar,
        camera_features=camera,
        cam_K=cam_K,
        cam_RT=cam_RT,
        lidar_present=torch.ones(b, dtype=torch.bool) if lidar_present is None else lidar_present,
        camera_present=torch.ones(b, dtype=torch.bool) if camera_present is None else camera_present,
        camera_stride=16,
        point_cloud_range=RANGE,
        bev_cell=CELL,
    )
    if freespace is None:
        freespace = (torch.rand(b, H, W, generator=g) > 0.5).float()
    batch = make_batch(points, points_mask, cam_K, cam_RT, H, W, freespace, present)
    return scene, batch, lidar, camera


def head(camera=True, lidar=True, seed=0) -> FreespaceCells:
    torch.manual_seed(seed)
    return registry.build("freespace_head", {"name": "cells", "camera": camera, "lidar": lidar}, in_dim=DIM)


def test_registry_builds_cells_with_a_logit_per_cell():
    scene, _, _, _ = scene_and_batch()
    logits = head()(scene)
    assert isinstance(head(), FreespaceCells) and "cells" in registry.names("freespace_head")
    assert logits["camera"].shape == (2, *CAM_GRID) and logits["lidar"].shape == (2, *LIDAR_GRID)
    assert set(head(lidar=False)(scene)) == {"camera"} and set(head(camera=False)(scene)) == {"lidar"}
    with pytest.raises(ValueError, match="at least one of camera / lidar"):
        head(camera=False, lidar=False)


def test_no_mask_in_the_batch_no_loss():
    scene, batch, _, _ = scene_and_batch()
    batch.extras = {"availability": torch.tensor([2, 2])}
    assert head().loss(scene, batch) is None


def test_loss_reaches_exactly_the_cells_with_a_target():
    scene, batch, lidar, camera = scene_and_batch()
    loss = head().loss(scene, batch)
    assert loss.ndim == 0 and torch.isfinite(loss)
    loss.backward()
    assert camera.grad.abs().sum((-1)).gt(0).all()  # every camera cell has a target
    _, counted = bev_cell_targets(
        batch.points, batch.points_mask, batch.extras["freespace"], batch.cam_K, batch.cam_RT, RANGE, CELL, LIDAR_GRID
    )
    assert counted.any() and not counted.all()
    assert torch.equal(lidar.grad.abs().sum(-1) > 0, counted)  # the BEV cells without a target get no gradient


def test_loss_is_the_mean_of_the_two_modalities_bce():
    scene, batch, _, _ = scene_and_batch()
    cells = head()
    logits = cells(scene)
    freespace = batch.extras["freespace"]
    camera_term = F.binary_cross_entropy_with_logits(logits["camera"], camera_cell_targets(freespace, CAM_GRID, 16))
    target, counted = bev_cell_targets(
        batch.points, batch.points_mask, freespace, batch.cam_K, batch.cam_RT, RANGE, CELL, LIDAR_GRID
    )
    lidar_term = F.binary_cross_entropy_with_logits(logits["lidar"][counted], target[counted])
    assert cells.loss(scene, batch).item() == pytest.approx(0.5 * (camera_term + lidar_term).item(), rel=1e-5)


def test_samples_without_a_mask_do_not_count():
    scene, batch, lidar, camera = scene_and_batch(present=torch.tensor([True, False]))
    cells = head()
    loss = cells.loss(scene, batch)
    loss.backward()
    assert lidar.grad[1].abs().sum() == 0 and camera.grad[1].abs().sum() == 0
    assert lidar.grad[0].abs().sum() > 0 and camera.grad[0].abs().sum() > 0
    batch.extras["freespace"] = batch.extras["freespace"].clone()
    batch.extras["freespace"][1] = 1 - batch.extras["freespace"][1]  # whatever the absent mask holds
    assert cells.loss(scene, batch).item() == pytest.approx(loss.item())
    batch.extras["freespace_present"] = torch.tensor([False, False])
    assert cells.loss(scene, batch) is None


def test_absent_modalities_do_not_count():
    none = torch.tensor([False, False])
    scene, batch, _, _ = scene_and_batch(camera_present=none)
    assert head(lidar=False).loss(scene, batch) is None
    both = head()
    logits = both(scene)
    target, counted = bev_cell_targets(
        batch.points, batch.points_mask, batch.extras["freespace"], batch.cam_K, batch.cam_RT, RANGE, CELL, LIDAR_GRID
    )
    lidar_only = F.binary_cross_entropy_with_logits(logits["lidar"][counted], target[counted])
    assert both.loss(scene, batch).item() == pytest.approx(lidar_only.item(), rel=1e-5)

    scene, batch, _, camera = scene_and_batch(lidar_present=none)
    assert head(camera=False).loss(scene, batch) is None
    camera_only = F.binary_cross_entropy_with_logits(
        head()(scene)["camera"], camera_cell_targets(batch.extras["freespace"], CAM_GRID, 16)
    )
    assert head().loss(scene, batch).item() == pytest.approx(camera_only.item(), rel=1e-5)

    scene, batch, lidar, camera = scene_and_batch(
        camera_present=torch.tensor([True, False]), lidar_present=torch.tensor([False, True])
    )
    head().loss(scene, batch).backward()
    assert camera.grad[1].abs().sum() == 0 and lidar.grad[0].abs().sum() == 0
    assert camera.grad[0].abs().sum() > 0 and lidar.grad[1].abs().sum() > 0


# --------------------------------------------------------------------------------------- learning
def encoded_problem(seed: int, batch_size: int = 4, cam_grid=(4, 8)):
    """Masks made of 16 x 16 road / non-road blocks (one per camera cell) and points at every BEV cell's centre on
    the ground; the tokens carry each cell's road state, computed here from the geometry, not by the head's code.
    More cells than token dimensions, so the head cannot fit targets the tokens do not carry."""
    g = torch.Generator().manual_seed(seed)
    b, height, width = batch_size, 16 * cam_grid[0], 16 * cam_grid[1]
    cam_road = torch.rand(b, *cam_grid, generator=g) > 0.5  # (B, H_c, W_c)
    freespace = cam_road.float().repeat_interleave(16, 1).repeat_interleave(16, 2)  # (B, H, W)
    rows, cols = torch.meshgrid(torch.arange(LIDAR_GRID[0]), torch.arange(LIDAR_GRID[1]), indexing="ij")
    x = RANGE[0] + (cols.flatten() + 0.5) * CELL
    y = RANGE[1] + (rows.flatten() + 0.5) * CELL
    xyz = torch.stack((x, y, torch.full_like(x, -1.5)), dim=1)  # (64, 3) one point per BEV cell, row-major
    focal = 32.0
    u = focal * xyz[:, 0] / xyz[:, 1] + width / 2  # the pinhole, by hand
    v = -focal * xyz[:, 2] / xyz[:, 1] + height / 2
    seen = (xyz[:, 1] > 0.1) & (u >= 0) & (u < width) & (v >= 0) & (v < height)
    cell_of_pixel = (v.clamp(0, height - 1) // 16).long(), (u.clamp(0, width - 1) // 16).long()
    lidar_road = cam_road[:, cell_of_pixel[0], cell_of_pixel[1]]  # (B, 64)
    assert seen.sum() > 10 and lidar_road[:, seen].float().mean().item() not in (0.0, 1.0)

    def tokens(road, shape):
        noise = torch.randn(*shape, DIM, generator=g)
        noise[..., 0] += 3.0 * (road.reshape(shape).float() * 2 - 1)
        return noise

    cam_K, cam_RT = pinhole(b, height, width, focal)
    scene = scene_features(
        lidar_bev=tokens(lidar_road, (b, *LIDAR_GRID)),
        camera_features=tokens(cam_road, (b, *cam_grid)),
        cam_K=cam_K,
        cam_RT=cam_RT,
        lidar_present=torch.ones(b, dtype=torch.bool),
        camera_present=torch.ones(b, dtype=torch.bool),
        camera_stride=16,
        point_cloud_range=RANGE,
        bev_cell=CELL,
    )
    points = torch.cat((xyz, torch.zeros(len(xyz), 1)), dim=1).expand(b, -1, -1).clone()
    batch = make_batch(points, torch.ones(b, len(xyz), dtype=torch.bool), cam_K, cam_RT, height, width, freespace)
    return scene, batch


def test_learns_the_road_state_the_tokens_carry():
    """100 Adam steps on fixed tokens: the loss falls well below chance, and only for the aligned targets."""
    scene, batch = encoded_problem(0)
    _, other = encoded_problem(1)  # the same points, another mask: targets that the tokens do not carry
    shuffled = make_batch(
        batch.points, batch.points_mask, batch.cam_K, batch.cam_RT, *batch.image.shape[-2:], other.extras["freespace"]
    )
    cells = head()
    optimiser = torch.optim.Adam(cells.parameters(), lr=1e-2)
    first = cells.loss(scene, batch).item()
    for _ in range(100):
        loss = cells.loss(scene, batch)
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
    with torch.no_grad():
        trained, mismatched = cells.loss(scene, batch).item(), cells.loss(scene, shuffled).item()
    assert first > 0.5 and trained < 0.1 * first
    assert mismatched > 5 * trained
