"""Camera and LiDAR encoders: shapes at the CPU-default and paper sizes, weights, voxelisation."""

from __future__ import annotations

import pytest
import torch

from wild_drive import registry
from wild_drive.models.encoders.base import bev_to_metric
from wild_drive.models.encoders.dinov3 import MissingWeightsError
from wild_drive.models.encoders.voxelize import voxelize

SMALL = dict(
    point_cloud_range=[-24.0, -8.0, -3.0, 24.0, 40.0, 1.0],
    voxel_size=[0.5, 0.5, 0.5],
    max_points_per_voxel=16,
    max_voxels=20000,
    vfe_widths=[16, 32],
    bev_widths=[32, 64, 64],
)
PAPER = dict(
    point_cloud_range=[-32.0, -16.0, -3.0, 32.0, 32.0, 1.0],
    voxel_size=[0.16, 0.16, 0.4],
    max_points_per_voxel=32,
    max_voxels=60000,
    vfe_widths=[32, 64],
    bev_widths=[64, 64, 128, 128],
)


def cloud(batch: int, num: int, seed: int = 0) -> tuple[torch.Tensor, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    points = torch.randn(batch, num, 4, generator=g) * torch.tensor([12.0, 12.0, 0.8, 0.3]) + torch.tensor(
        [0.0, 12.0, -1.0, 0.5]
    )
    return points, torch.ones(batch, num, dtype=torch.bool)


@pytest.mark.parametrize("height, width, grid", [(144, 256, (9, 16)), (140, 250, (9, 16))])
def test_tiny_cnn_shape(height, width, grid):
    encoder = registry.build("camera_encoder", {"name": "tiny_cnn"}, out_dim=32)
    out = encoder(torch.rand(2, 3, height, width))
    assert out.shape == (2, *grid, 32)
    assert encoder.grid_shape(height, width) == grid
    assert any(p.requires_grad for p in encoder.parameters())


def test_pixel_to_grid_puts_cell_centres_on_integers():
    encoder = registry.build("camera_encoder", {"name": "tiny_cnn"}, out_dim=8)
    uv = torch.tensor([[8.0, 8.0], [24.0, 40.0]])  # centres of cells (0, 0) and (2, 1)
    assert torch.equal(encoder.pixel_to_grid(uv), torch.tensor([[0.0, 0.0], [2.0, 1.0]]))


@pytest.mark.parametrize("height, width, out_dim", [(144, 256, 128), (352, 640, 384)])
def test_dinov3_random_init_shapes(height, width, out_dim):
    encoder = registry.build("camera_encoder", {"name": "dinov3_vits16", "init": "random"}, out_dim=out_dim)
    assert sum(p.numel() for p in encoder.vit.parameters()) == pytest.approx(21.6e6, rel=0.01)
    with torch.no_grad():
        out = encoder(torch.rand(1, 3, height, width))
    assert out.shape == (1, height // 16, width // 16, out_dim)
    assert not any(p.requires_grad for p in encoder.vit.parameters())  # frozen by default
    assert isinstance(encoder.proj, torch.nn.Identity) == (out_dim == 384)
    encoder.train()
    assert not encoder.vit.training  # a frozen backbone stays in eval mode


def test_dinov3_pretrained_without_weights_raises(tmp_path):
    with pytest.raises(MissingWeightsError, match=str(tmp_path / "nowhere")):
        registry.build("camera_encoder", {"name": "dinov3_vits16", "weights": str(tmp_path / "nowhere")}, out_dim=64)


def test_dinov3_loads_a_local_weight_file(tmp_path):
    import timm
    from safetensors.torch import save_file

    source = timm.create_model("vit_small_patch16_dinov3", pretrained=False, num_classes=0)
    save_file({k: v.contiguous() for k, v in source.state_dict().items()}, str(tmp_path / "model.safetensors"))
    encoder = registry.build("camera_encoder", {"name": "dinov3_vits16", "weights": str(tmp_path)}, out_dim=64)
    for name, tensor in source.state_dict().items():
        assert torch.equal(encoder.vit.state_dict()[name], tensor), name


@pytest.mark.parametrize("size, bev_shape, cell", [(SMALL, (24, 24), 2.0), (PAPER, (38, 50), 1.28)])
def test_voxelnet_shapes(size, bev_shape, cell):
    encoder = registry.build("lidar_encoder", {"name": "voxelnet", **size}, out_dim=32).eval()
    assert encoder.bev_shape == bev_shape and encoder.bev_cell == pytest.approx(cell)
    points, mask = cloud(2, 3000)
    with torch.no_grad():
        out = encoder(points, mask)
    assert out.shape == (2, *bev_shape, 32)
    assert torch.isfinite(out).all()


def test_voxelnet_ignores_padding_out_of_range_points_and_other_samples():
    torch.manual_seed(0)
    encoder = registry.build("lidar_encoder", {"name": "voxelnet", **SMALL}, out_dim=16).eval()
    points, mask = cloud(2, 2000)
    with torch.no_grad():
        reference = encoder(points, mask)
        padded = torch.cat((points, torch.randn(2, 500, 4) * 5), dim=1)
        padded_mask = torch.cat((mask, torch.zeros(2, 500, dtype=torch.bool)), dim=1)
        far = torch.cat((points, torch.full((2, 50, 4), 100.0)), dim=1)
        other = points.clone()
        other[1] = torch.randn(2000, 4) * 3
        torch.testing.assert_close(encoder(padded, padded_mask), reference)
        torch.testing.assert_close(encoder(far, torch.ones(2, 2050, dtype=torch.bool)), reference)
        changed = encoder(other, mask)
    torch.testing.assert_close(changed[0], reference[0])
    assert not torch.allclose(changed[1], reference[1])


def brute_force_voxels(points, mask, low, size, grid):
    voxels = {}
    for b in range(points.shape[0]):
        for n in range(points.shape[1]):
            if not mask[b, n]:
                continue
            index = [int(((points[b, n, a] - low[a]) / size[a]).floor()) for a in range(3)]
            if all(0 <= index[a] < grid[a] for a in range(3)):
                voxels.setdefault((b, index[2], index[1], index[0]), []).append(n)
    return voxels


def test_voxelize_matches_brute_force_and_caps():
    g = torch.Generator().manual_seed(1)
    points = torch.rand(2, 300, 4, generator=g) * torch.tensor([4.0, 4.0, 2.0, 1.0]) - torch.tensor(
        [0.5, 0.5, 0.5, 0.0]
    )
    mask = torch.rand(2, 300, generator=g) > 0.2
    low, size, grid = (0.0, 0.0, 0.0), (1.0, 1.0, 1.0), (3, 3, 1)
    expected = brute_force_voxels(points, mask, low, size, grid)
    v = voxelize(
        points,
        mask,
        point_cloud_range=(*low, 3.0, 3.0, 1.0),
        voxel_size=size,
        max_points_per_voxel=1000,
        max_voxels=1000,
    )
    assert {tuple(c) for c in v.coords.tolist()} == set(expected)
    for i, c in enumerate(v.coords.tolist()):
        assert v.num_points[i] == len(expected[tuple(c)])
        kept = v.point_features[v.point_voxel == i]
        assert torch.equal(kept, points[c[0], expected[tuple(c)]])
    capped = voxelize(
        points, mask, point_cloud_range=(*low, 3.0, 3.0, 1.0), voxel_size=size, max_points_per_voxel=3, max_voxels=2
    )
    per_sample = torch.bincount(capped.coords[:, 0], minlength=2)
    assert per_sample.tolist() == [2, 2]
    assert (torch.bincount(capped.point_voxel) == 3).all()
    for b in range(2):  # the most populated voxels are the ones kept
        counts = sorted((len(n) for c, n in expected.items() if c[0] == b), reverse=True)
        kept = {tuple(c) for c in capped.coords.tolist() if c[0] == b}
        assert sorted(len(expected[c]) for c in kept) == sorted(counts[:2])


def test_metric_to_bev_agrees_with_voxel_cells():
    encoder = registry.build("lidar_encoder", {"name": "voxelnet", **SMALL}, out_dim=8)
    xy = torch.tensor([[-23.9, -7.9], [0.3, 10.2], [23.9, 39.9]])
    rows_cols = encoder.metric_to_bev(xy)
    expected = torch.stack(((xy[:, 1] + 8) // 2, (xy[:, 0] + 24) // 2), dim=1)  # 2 m cells
    assert torch.equal(rows_cols.round(), expected)
    torch.testing.assert_close(bev_to_metric(rows_cols, encoder.point_cloud_range, encoder.bev_cell), xy)


def test_scatter_max_matches_scatter_reduce_and_gives_ties_the_whole_gradient():
    from wild_drive.models.encoders.voxelnet import scatter_max

    g = torch.Generator().manual_seed(0)
    values = torch.rand(50, 4, generator=g).requires_grad_()  # distinct values: no ties
    index = torch.randint(0, 7, (50,), generator=g)
    index[:2] = 8  # group 8 is hit, groups 9 and up stay empty
    upstream = torch.randn(12, 4, generator=g)
    reference = values.new_zeros(12, 4).scatter_reduce(
        0, index[:, None].expand(-1, 4), values, reduce="amax", include_self=True
    )
    expected = torch.autograd.grad(reference, values, upstream)[0]
    out = scatter_max(values, index, 12)
    torch.testing.assert_close(out, reference)
    assert torch.equal(out[9:], torch.zeros(3, 4))
    torch.testing.assert_close(torch.autograd.grad(out, values, upstream)[0], expected)
    # a tie (a duplicated point): both copies get the group's whole gradient
    tied = torch.tensor([[0.5], [0.5], [0.2]], requires_grad=True)
    grad = torch.autograd.grad(scatter_max(tied, torch.tensor([0, 0, 0]), 1), tied, torch.tensor([[3.0]]))[0]
    assert grad.flatten().tolist() == [3.0, 3.0, 0.0]


def test_voxelnet_bev_dtype_bf16_runs_the_bev_cnn_in_bf16_close_to_float32():
    torch.manual_seed(0)
    exact = registry.build("lidar_encoder", {"name": "voxelnet", **SMALL, "bev_dtype": "float32"}, out_dim=16).eval()
    fast = registry.build("lidar_encoder", {"name": "voxelnet", **SMALL, "bev_dtype": "bfloat16"}, out_dim=16).eval()
    fast.load_state_dict(exact.state_dict())
    seen = {}
    for name, encoder in (("float32", exact), ("bfloat16", fast)):
        encoder.bev[0][0].register_forward_hook(lambda m, i, o, n=name: seen.__setitem__(n, o.dtype))
    points, mask = cloud(2, 3000)
    with torch.no_grad():
        reference, out = exact(points, mask), fast(points, mask)
    assert seen == {"float32": torch.float32, "bfloat16": torch.bfloat16}
    assert out.dtype == torch.float32
    assert float((out - reference).norm() / reference.norm()) < 2e-2
    with pytest.raises(ValueError, match="lidar_encoder.bev_dtype"):
        registry.build("lidar_encoder", {"name": "voxelnet", **SMALL, "bev_dtype": "half"}, out_dim=16)


@pytest.mark.parametrize("bev_dtype", ["float32", "bfloat16"])
def test_voxelnet_bev_dtype_holds_inside_a_mixed_precision_autocast(bev_dtype):
    # a bf16-mixed trainer wraps the step in autocast; bev_dtype=float32 (what auto gives without fast bf16) once
    # switched autocast off around the CNN and met its fp32 weights with the pillar net's bf16 output
    torch.manual_seed(0)
    encoder = registry.build("lidar_encoder", {"name": "voxelnet", **SMALL, "bev_dtype": bev_dtype}, out_dim=16)
    seen = {}
    encoder.bev[0][0].register_forward_hook(lambda m, i, o: seen.__setitem__("conv", o.dtype))
    points, mask = cloud(2, 3000)
    with torch.autocast(device_type="cpu", dtype=torch.bfloat16):
        out = encoder(points, mask)
    out.float().sum().backward()
    assert seen["conv"] == getattr(torch, bev_dtype)
    assert torch.isfinite(out.float()).all()
    assert all(p.grad is not None for p in encoder.bev.parameters())
