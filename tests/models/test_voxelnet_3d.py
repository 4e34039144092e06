"""``voxelnet_3d``, VoxelNet as its paper builds it: the paper-size config, VFE by hand, padding, dense == sparse
(our gather-scatter convolution, and spconv where it imports)."""

from __future__ import annotations

import copy
import functools
import itertools

import pytest
import torch
from hydra import compose, initialize_config_dir

from wild_drive import registry
from wild_drive.config import config_dir
from wild_drive.models.encoders import conv3d_middle, sparse_conv3d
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
    points = torch.rand(batch, num, 4, generator=g) * torch.tensor([6.4, 6.4, 3.6, 1.0]) + torch.tensor(
        [-3.2, 0.0, -2.8, 0.0]
    )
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
    assert [tuple(c.weight.shape) for c in encoder.middle.convs] == [
        (64, 128, 3, 3, 3),
        (64, 64, 3, 3, 3),
        (64, 64, 3, 3, 3),
    ]
    assert encoder.middle.out_depth(10) == 2  # 10 -> 5 -> 3 -> 2: 64 x 2 = 128 BEV channels, as in VoxelNet
    assert [len(block) for block in encoder.rpn] == [4, 6, 6]
    assert encoder.bev_shape == (30, 40) and encoder.bev_cell == pytest.approx(1.6)


@pytest.mark.parametrize("backend", ["gather_scatter", "dense"])
@pytest.mark.parametrize("point_range, bev_shape", [(SMALL_RANGE, (4, 4)), ([-3.2, 0.0, -3.0, 3.2, 4.0, 1.0], (3, 4))])
def test_output_shape_and_every_parameter_trains(point_range, bev_shape, backend, one_thread):
    torch.manual_seed(0)
    encoder = registry.build("lidar_encoder", paper_config(point_cloud_range=point_range, out_dim=32, sparse=backend))
    assert encoder.bev_shape == bev_shape  # 32 x 20 voxels pad up to 32 x 24 -> 4 x 3 cells
    points, mask = cloud(2, 1500)
    out = encoder(points, mask)
    assert out.shape == (2, *bev_shape, 32) and torch.isfinite(out).all()
    out.square().mean().backward()
    assert all(p.grad is not None and p.grad.abs().sum() > 0 for p in encoder.parameters())


def test_vfe_layer_matches_a_hand_computation():
    encoder = registry.build(
        "lidar_encoder",
        {
            **paper_config(),
            "point_cloud_range": [0.0, 0.0, 0.0, 2.0, 2.0, 2.0],
            "voxel_size": [1.0, 1.0, 1.0],
            "vfe_widths": [4],
            "fc_width": 4,
            "out_dim": 8,
            "middle_layers": [{"width": 4, "stride": [1, 1, 1], "padding": [1, 1, 1]}],
            "rpn_blocks": [{"width": 4, "layers": 1}],
        },
    ).eval()
    vfe = encoder.vfe[0]
    with torch.no_grad():  # unit 0: x + (x - centroid_x); unit 1: reflectance - x; BN the identity
        vfe.linear.weight.copy_(torch.tensor([[1.0, 0, 0, 0, 1, 0, 0], [-1, 0, 0, 1, 0, 0, 0]]))
    vfe.norm.eps = 0.0
    points = torch.tensor(
        [
            [
                [0.2, 0.4, 0.6, 1.0],
                [0.4, 0.2, 0.2, 0.0],
                [0.6, 0.6, 0.4, 0.5],  # voxel (0, 0, 0)
                [1.5, 0.5, 0.5, 0.2],  # voxel (x=1, 0, 0), alone
                [0.9, 0.9, 0.9, 9.0],
            ]
        ]
    )  # padding in voxel (0, 0, 0): it would move the centroid and the max
    mask = torch.tensor([[True, True, True, True, False]])
    voxels = encoder.voxelize(points, mask)
    inputs = point_inputs(voxels)
    first = voxels.coords[:, 3] == 0  # the voxel at x = 0
    # centroid (0.4, 0.4, 0.4); offsets (-0.2, 0, 0.2), (0, -0.2, -0.2), (0.2, 0.2, 0)
    torch.testing.assert_close(
        inputs[first[voxels.point_voxel]],
        torch.tensor(
            [
                [0.2, 0.4, 0.6, 1.0, -0.2, 0.0, 0.2],
                [0.4, 0.2, 0.2, 0.0, 0.0, -0.2, -0.2],
                [0.6, 0.6, 0.4, 0.5, 0.2, 0.2, 0.0],
            ]
        ),
    )
    out = vfe(inputs, voxels.point_voxel, voxels.num_voxels)
    # point-wise relu: (0.0, 0.8), (0.4, relu(-0.4)=0), (0.8, relu(-0.1)=0); voxel max (0.8, 0.8); concatenated
    torch.testing.assert_close(
        out[first[voxels.point_voxel]], torch.tensor([[0.0, 0.8, 0.8, 0.8], [0.4, 0.0, 0.8, 0.8], [0.8, 0.0, 0.8, 0.8]])
    )
    # the lone point: its own centroid (offsets 0): (1.5, relu(-1.3)=0), max the same
    torch.testing.assert_close(out[~first[voxels.point_voxel]], torch.tensor([[1.5, 0.0, 1.5, 0.0]]))


def test_padding_points_do_not_change_the_output(one_thread):
    torch.manual_seed(0)
    encoder = registry.build("lidar_encoder", paper_config(point_cloud_range=SMALL_RANGE, out_dim=16)).eval()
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


LAYERS = [
    {"width": 8, "stride": [2, 1, 1], "padding": [1, 1, 1]},
    {"width": 8, "stride": [1, 1, 1], "padding": [0, 1, 1]},
    {"width": 6, "stride": [2, 1, 1], "padding": [1, 1, 1]},
]


def test_dense_middle_layers_are_zero_off_the_sparse_sites_and_convolve_on_them():
    torch.manual_seed(0)
    middle = conv3d_middle.Conv3dMiddle(in_dim=5, layers=LAYERS[:1], sparse="dense").eval()
    features, coords = _random_voxels(1, (7, 6, 4), 3, 5)
    out = middle(features, coords, 1, (7, 6, 4))  # (1, 8, 2, 6, 7)
    volume = torch.zeros(1, 5, 4, 6, 7)
    volume[0, :, coords[:, 1], coords[:, 2], coords[:, 3]] = features.T
    conv = torch.nn.functional.conv3d(volume, middle.convs[0].weight, stride=(2, 1, 1), padding=1)
    norm = middle.norms[0]
    expected = torch.relu(
        (conv - norm.running_mean[:, None, None, None])
        / torch.sqrt(norm.running_var + norm.eps)[:, None, None, None]
        * norm.weight[:, None, None, None]
        + norm.bias[:, None, None, None]
    )
    reached = torch.zeros(2, 6, 7, dtype=torch.bool)  # output sites with an input voxel inside their 3x3x3 window
    for _, z, y, x in coords.tolist():
        for oz in range(2):
            if abs(2 * oz - z) <= 1:
                reached[oz, max(y - 1, 0) : y + 2, max(x - 1, 0) : x + 2] = True
    torch.testing.assert_close(out[0][:, reached], expected[0][:, reached])
    assert torch.equal(out[0][:, ~reached], torch.zeros_like(out[0][:, ~reached]))


@pytest.mark.skipif(conv3d_middle.spconv_module() is None, reason="spconv does not import here (an optional package)")
@pytest.mark.parametrize("training", [True, False])
def test_dense_and_sparse_middle_layers_agree(training, one_thread):  # spconv's CPU path races with more threads
    torch.manual_seed(0)
    middle = conv3d_middle.Conv3dMiddle(in_dim=5, layers=LAYERS, sparse="spconv").train(training)
    features, coords = _random_voxels(2, (40, 32, 10), 800, 5)
    dense = middle.forward_dense(features, coords, 2, (40, 32, 10))
    sparse = middle.forward_sparse(features, coords, 2, (40, 32, 10))
    assert dense.shape == sparse.shape == (2, 6, 2, 32, 40)
    torch.testing.assert_close(sparse, dense, rtol=1e-4, atol=1e-5)


def _brute_force_pairs(coords, shape, stride, padding):
    """{offset (kz, ky, kx): {(input row, output site)}} by trying every output site of the grid and every offset."""
    out_shape = [(n + 2 * p - 3) // s + 1 for n, s, p in zip(shape, stride, padding)]
    where = {tuple(c): row for row, c in enumerate(coords.tolist())}
    pairs = {}
    for b in sorted({c[0] for c in coords.tolist()}):
        for site in itertools.product(*(range(n) for n in out_shape)):
            for offset in itertools.product(range(3), repeat=3):
                source = tuple(o * s - p + k for o, s, p, k in zip(site, stride, padding, offset))
                if (b, *source) in where:
                    pairs.setdefault(offset, set()).add((where[(b, *source)], (b, *site)))
    return pairs


@pytest.mark.parametrize("layer", LAYERS)
def test_the_rulebook_lists_every_input_output_pair_of_each_offset(layer):
    features, coords = _random_voxels(2, (6, 5, 7), 12, 1, seed=3)  # grid (nx, ny, nz); coords [b, z, y, x]
    shape, stride, padding = (7, 5, 6), tuple(layer["stride"]), tuple(layer["padding"])
    book = sparse_conv3d.build_rulebook(coords, shape, 2, kernel=(3, 3, 3), stride=stride, padding=padding)
    expected = _brute_force_pairs(coords, shape, stride, padding)
    sites = [tuple(c) for c in book.out_coords.tolist()]
    assert set(sites) == {site for pairs in expected.values() for _, site in pairs}  # reached by some input
    assert sites == sorted(sites)  # raster order, as a dense grid's nonzero()
    for k, offset in enumerate(itertools.product(range(3), repeat=3)):
        rows_in, rows_out = book.pairs[k]
        assert {(i, sites[o]) for i, o in zip(rows_in.tolist(), rows_out.tolist())} == expected.get(offset, set())


@pytest.mark.parametrize("dense_above", [0.0, 2.0], ids=["every-layer-dense", "every-layer-gathered"])
@pytest.mark.parametrize("training", [True, False])
def test_gather_scatter_equals_the_dense_reference_values_sites_and_gradients(dense_above, training, monkeypatch):
    monkeypatch.setattr(sparse_conv3d, "DENSE_ABOVE", dense_above)
    torch.manual_seed(0)
    middle = conv3d_middle.Conv3dMiddle(in_dim=5, layers=LAYERS, sparse="dense").train(training)
    for norm in middle.norms:  # eval: statistics that are not the identity
        norm.running_mean.uniform_(-0.5, 0.5), norm.running_var.uniform_(0.5, 2.0)
    features, coords = _random_voxels(2, (24, 20, 10), 150, 5)
    features.requires_grad_(True)
    dense = middle.forward_dense(features, coords, 2, (24, 20, 10))
    (dense_grad,) = torch.autograd.grad(dense.square().sum(), features)
    gathered = middle.forward_gather_scatter(features, coords, 2, (24, 20, 10))
    (gathered_grad,) = torch.autograd.grad(gathered.square().sum(), features)
    assert gathered.shape == dense.shape == (2, 6, 2, 20, 24)
    torch.testing.assert_close(gathered, dense, rtol=1e-4, atol=1e-5)
    torch.testing.assert_close(gathered_grad, dense_grad, rtol=1e-4, atol=1e-5)
    # the active set: sites of the last layer reached from an input through the three windows (max-pooled occupancy)
    occupied = torch.zeros(2, 1, 10, 20, 24)
    occupied[coords[:, 0], 0, coords[:, 1], coords[:, 2], coords[:, 3]] = 1.0
    for layer in LAYERS:
        occupied = torch.nn.functional.max_pool3d(occupied, 3, stride=layer["stride"], padding=layer["padding"])
    assert torch.equal(gathered.detach().abs().amax(1) > 0, (dense.detach().abs().amax(1) > 0))
    assert not ((gathered.detach().abs().amax(1) > 0) & (occupied[:, 0] == 0)).any()  # nothing off the active set


def test_the_middle_layers_with_no_voxel_give_zeros():
    middle = conv3d_middle.Conv3dMiddle(in_dim=5, layers=LAYERS, sparse="gather_scatter").eval()
    out = middle(torch.zeros(0, 5), torch.zeros(0, 4, dtype=torch.long), 2, (12, 10, 10))
    assert out.shape == (2, 6, 2, 10, 12) and not out.any()


def test_sparse_option_chooses_and_fails_clearly(monkeypatch):
    monkeypatch.setattr(conv3d_middle, "spconv_module", lambda: None)
    with pytest.raises(ImportError, match="sparse=spconv needs the 'spconv' package"):
        conv3d_middle.Conv3dMiddle(in_dim=4, layers=LAYERS, sparse="spconv")
    for bad in ("maybe", True, False):
        with pytest.raises(ValueError, match="auto, gather_scatter, spconv, dense"):
            conv3d_middle.Conv3dMiddle(in_dim=4, layers=LAYERS, sparse=bad)
    auto = conv3d_middle.Conv3dMiddle(in_dim=4, layers=LAYERS, sparse="auto")
    assert auto.backend(torch.device("cpu")) == auto.backend(torch.device("cuda")) == "gather_scatter"
    monkeypatch.setattr(conv3d_middle, "spconv_module", lambda: object())
    monkeypatch.setattr(conv3d_middle, "spconv_runs_on_cuda", lambda: False)  # PyPI's plain spconv: CPU only
    assert auto.backend(torch.device("cuda")) == "gather_scatter"
    monkeypatch.setattr(conv3d_middle, "spconv_runs_on_cuda", lambda: True)
    assert auto.backend(torch.device("cuda")) == "spconv" and auto.backend(torch.device("cpu")) == "gather_scatter"
    assert conv3d_middle.Conv3dMiddle(in_dim=4, layers=LAYERS, sparse="dense").backend(torch.device("cuda")) == "dense"
    forced = conv3d_middle.Conv3dMiddle(in_dim=5, layers=LAYERS, sparse="spconv")
    with pytest.raises(RuntimeError, match="sparse=spconv on a CPU input"):
        forced(*_random_voxels(1, (12, 10, 10), 20, 5), 1, (12, 10, 10))
