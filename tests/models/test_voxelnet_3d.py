"""``voxelnet_3d``, VoxelNet as its paper builds it: the paper-size config, VFE by hand, padding, dense == sparse."""

from __future__ import annotations

import copy
import functools

import pytest
import torch
from hydra import compose, initialize_config_dir

from wild_drive import registry
from wild_drive.config import config_dir
from wild_drive.models.encoders import conv3d_middle
from wild_drive.models.encoders.voxelnet_3d import point_inputs

# The paper's widths on a 6.4 x 6.4 m patch (32 x 32 x 10 voxels): the full 320 x 240 x 10 grid is too slow for a unit
# test on a CPU (docs/voxelnet.md).
SMALL_RANGE = [-3.2, 0.0, -3.0, 3.2, 6.4, 1.0]


@functools.cache
def _paper_lidar_encoder() -> dict:
    from omegaconf import OmegaConf

    with initialize_config_dir(config_dir=config_dir(), version_base="1.3"):
        cfg = compose(config_name="train", overrides=["+experiment=wild_drive_0_5b", "logger=csv"])
    return OmegaConf.to_container(cfg.lidar_encoder, resolve=True)


def paper_config(**override) -> dict:
    return {**copy.deepcopy(_paper_lidar_encoder()), **override}


def cloud(batch: int, num: int, seed: int = 0) -> tuple[torch.Tensor, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    points = torch.rand(batch, num, 4, generator=g) * torch.tensor([6.4, 6.4, 3.6, 1.0]) + torch.tensor([-3.2, 0.0, -2.8, 0.0])
    return points, torch.ones(batch, num, dtype=torch.bool)


def test_the_paper_config_is_voxelnets_car_setting_on_our_range():
    cfg = paper_config()
    encoder = registry.build("lidar_encoder", cfg)
    assert cfg["name"] == "voxelnet_3d" and encoder.grid == (320, 240, 10)
    assert encoder.max_points_per_voxel == 35
    # VFE-1(7, 32), VFE-2(32, 128): each a 7 -> 16 and 32 -> 64 FC (half point-wise, half pooled), then FC 128
    assert [tuple(layer.linear.weight.shape) for layer in encoder.vfe] == [(16, 7), (64, 32)]
    assert tuple(encoder.fc.linear.weight.shape) == (128, 128)
    # middle: Conv3D(128, 64, 3, (2,1,1), (1,1,1)), Conv3D(64, 64, 3, (1,1,1), (0,1,1)), Conv3D(64, 64, 3, (2,1,1), (1,1,1))
    assert [tuple(c.weight.shape) for c in encoder.middle.convs] == [(64, 128, 3, 3, 3), (64, 64, 3, 3, 3), (64, 64, 3, 3, 3)]
    assert encoder.middle.out_depth(10) == 2  # 10 -> 5 -> 3 -> 2: 64 x 2 = 128 BEV channels, as in VoxelNet
    assert [len(block) for block in encoder.rpn] == [4, 6, 6]
    assert encoder.bev_shape == (30, 40) and encoder.bev_cell == pytest.approx(1.6)


@pytest.mark.parametrize("point_range, bev_shape", [(SMALL_RANGE, (4, 4)), ([-3.2, 0.0, -3.0, 3.2, 4.0, 1.0], (3, 4))])
def test_output_shape_and_every_parameter_trains(point_range, bev_shape, one_thread):
    torch.manual_seed(0)
    encoder = registry.build("lidar_encoder", paper_config(point_cloud_range=point_range, out_dim=32, sparse=False))
    assert encoder.bev_shape == bev_shape  # 32 x 20 voxels pad up to 32 x 24 -> 4 x 3 cells
    points, mask = cloud(2, 1500)
    out = encoder(points, mask)
    assert out.shape == (2, *bev_shape, 32) and torch.isfinite(out).all()
    out.square().mean().backward()
    assert all(p.grad is not None and p.grad.abs().sum() > 0 for p in encoder.parameters())


def test_vfe_layer_matches_a_hand_computation():
    encoder = registry.build("lidar_encoder", {
        **paper_config(), "point_cloud_range": [0.0, 0.0, 0.0, 2.0, 2.0, 2.0], "voxel_size": [1.0, 1.0, 1.0],
        "vfe_widths": [4], "fc_width": 4, "out_dim": 8,
        "middle_layers": [{"width": 4, "stride": [1, 1, 1], "padding": [1, 1, 1]}], "rpn_blocks": [{"width": 4, "layers": 1}],
    }).eval()
    vfe = encoder.vfe[0]
    with torch.no_grad():  # unit 0: x + (x - centroid_x); unit 1: reflectance - x; BN the identity
        vfe.linear.weight.copy_(torch.tensor([[1.0, 0, 0, 0, 1, 0, 0], [-1, 0, 0, 1, 0, 0, 0]]))
    vfe.norm.eps = 0.0
    points = torch.tensor([[[0.2, 0.4, 0.6, 1.0], [0.4, 0.2, 0.2, 0.0], [0.6, 0.6, 0.4, 0.5],  # voxel (0, 0, 0)
                            [1.5, 0.5, 0.5, 0.2],  # voxel (x=1, 0, 0), alone
                            [0.9, 0.9, 0.9, 9.0]]])  # padding in voxel (0, 0, 0): it would move the centroid and the max
    mask = torch.tensor([[True, True, True, True, False]])
    voxels = encoder.voxelize(points, mask)
    inputs = point_inputs(voxels)
    first = voxels.coords[:, 3] == 0  # the voxel at x = 0
    # centroid (0.4, 0.4, 0.4); offsets (-0.2, 0, 0.2), (0, -0.2, -0.2), (0.2, 0.2, 0)
    torch.testing.assert_close(inputs[first[voxels.point_voxel]], torch.tensor(
        [[0.2, 0.4, 0.6, 1.0, -0.2, 0.0, 0.2], [0.4, 0.2, 0.2, 0.0, 0.0, -0.2, -0.2], [0.6, 0.6, 0.4, 0.5, 0.2, 0.2, 0.0]]))
    out = vfe(inputs, voxels.point_voxel, voxels.num_voxels)
    # point-wise relu: (0.0, 0.8), (0.4, relu(-0.4)=0), (0.8, relu(-0.1)=0); voxel max (0.8, 0.8); concatenated
    torch.testing.assert_close(out[first[voxels.point_voxel]], torch.tensor(
        [[0.0, 0.8, 0.8, 0.8], [0.4, 0.0, 0.8, 0.8], [0.8, 0.0, 0.8, 0.8]]))
    # the lone point: its own centroid (offsets 0): (1.5, relu(-1.3)=0), max the same
    torch.testing.assert_close(out[~first[voxels.point_voxel]], torch.tensor([[1.5, 0.0, 1.5, 0.0]]))


def test_padding_points_do_not_change_the_output(one_thread):
    torch.manual_seed(0)
    encoder = registry.build("lidar_encoder", paper_config(point_cloud_range=SMALL_RANGE, out_dim=16, sparse=False)).eval()
    points, mask = cloud(2, 1000)
    padded = torch.cat((points, cloud(2, 500, seed=1)[0]), dim=1)  # in range: they would land in voxels if not masked
    padded_mask = torch.cat((mask, torch.zeros(2, 500, dtype=torch.bool)), dim=1)
    with torch.no_grad():
        reference = encoder(points, mask)
        torch.testing.assert_close(encoder(padded, padded_mask), reference)
        assert not torch.allclose(encoder(padded, torch.ones_like(padded_mask)), reference)


def _random_voxels(batch: int, grid: tuple[int, int, int], count: int, dim: int, seed: int = 0):
    g = torch.Generator().manual_seed(seed)
    nx, ny, nz = grid
    flat = torch.randperm(batch * nz * ny * nx, generator=g)[:count]
    b, rest = flat // (nz * ny * nx), flat % (nz * ny * nx)
    coords = torch.stack((b, rest // (ny * nx), (rest // nx) % ny, rest % nx), dim=1)
    return torch.randn(count, dim, generator=g), coords


LAYERS = [{"width": 8, "stride": [2, 1, 1], "padding": [1, 1, 1]}, {"width": 8, "stride": [1, 1, 1], "padding": [0, 1, 1]},
          {"width": 6, "stride": [2, 1, 1], "padding": [1, 1, 1]}]


def test_dense_middle_layers_are_zero_off_the_sparse_sites_and_convolve_on_them():
    torch.manual_seed(0)
    middle = conv3d_middle.Conv3dMiddle(in_dim=5, layers=LAYERS[:1], sparse=False).eval()
    features, coords = _random_voxels(1, (7, 6, 4), 3, 5)
    out = middle(features, coords, 1, (7, 6, 4))  # (1, 8, 2, 6, 7)
    volume = torch.zeros(1, 5, 4, 6, 7)
    volume[0, :, coords[:, 1], coords[:, 2], coords[:, 3]] = features.T
    conv = torch.nn.functional.conv3d(volume, middle.convs[0].weight, stride=(2, 1, 1), padding=1)
    norm = middle.norms[0]
    expected = torch.relu((conv - norm.running_mean[:, None, None, None]) / torch.sqrt(norm.running_var + norm.eps)[:, None, None, None]
                          * norm.weight[:, None, None, None] + norm.bias[:, None, None, None])
    reached = torch.zeros(2, 6, 7, dtype=torch.bool)  # output sites with an input voxel inside their 3x3x3 window
    for _, z, y, x in coords.tolist():
        for oz in range(2):
            if abs(2 * oz - z) <= 1:
                reached[oz, max(y - 1, 0):y + 2, max(x - 1, 0):x + 2] = True
    torch.testing.assert_close(out[0][:, reached], expected[0][:, reached])
    assert torch.equal(out[0][:, ~reached], torch.zeros_like(out[0][:, ~reached]))


@pytest.mark.skipif(conv3d_middle.spconv_module() is None, reason="spconv does not import here (an optional package)")
@pytest.mark.parametrize("training", [True, False])
def test_dense_and_sparse_middle_layers_agree(training, one_thread):  # spconv's CPU path races with more threads
    torch.manual_seed(0)
    middle = conv3d_middle.Conv3dMiddle(in_dim=5, layers=LAYERS, sparse=True).train(training)
    features, coords = _random_voxels(2, (40, 32, 10), 800, 5)
    dense = middle.forward_dense(features, coords, 2, (40, 32, 10))
    sparse = middle.forward_sparse(features, coords, 2, (40, 32, 10))
    assert dense.shape == sparse.shape == (2, 6, 2, 32, 40)
    torch.testing.assert_close(sparse, dense, rtol=1e-4, atol=1e-5)


def test_sparse_option_chooses_and_fails_clearly(monkeypatch):
    monkeypatch.setattr(conv3d_middle, "spconv_module", lambda: None)
    with pytest.raises(ImportError, match="sparse=true needs the 'spconv' package"):
        conv3d_middle.Conv3dMiddle(in_dim=4, layers=LAYERS, sparse=True)
    with pytest.raises(ValueError, match="auto, true or false"):
        conv3d_middle.Conv3dMiddle(in_dim=4, layers=LAYERS, sparse="maybe")
    auto = conv3d_middle.Conv3dMiddle(in_dim=4, layers=LAYERS, sparse="auto")
    assert not auto.uses_spconv(torch.device("cpu")) and not auto.uses_spconv(torch.device("cuda"))
    monkeypatch.setattr(conv3d_middle, "spconv_module", lambda: object())
    monkeypatch.setattr(conv3d_middle, "spconv_runs_on_cuda", lambda: False)  # PyPI's plain spconv: CPU only
    assert not auto.uses_spconv(torch.device("cuda"))
    monkeypatch.setattr(conv3d_middle, "spconv_runs_on_cuda", lambda: True)
    assert auto.uses_spconv(torch.device("cuda")) and not auto.uses_spconv(torch.device("cpu"))
    assert not conv3d_middle.Conv3dMiddle(in_dim=4, layers=LAYERS, sparse="false").uses_spconv(torch.device("cuda"))
    forced = conv3d_middle.Conv3dMiddle(in_dim=5, layers=LAYERS, sparse=True)
    with pytest.raises(RuntimeError, match="sparse=true on a CPU input"):
        forced(*_random_voxels(1, (12, 10, 10), 20, 5), 1, (12, 10, 10))
