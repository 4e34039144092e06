"""VoxelNet's Conv3D middle layers (``conf/lidar_encoder/voxelnet.yaml``) on the CPU, every path against the dense
reference: seconds per forward (the best run's wall clock and CPU time: on a shared machine the CPU time is what an
idle core would take) and the largest difference from dense; per layer, the active sites and the rulebook's
pairs as a fraction of the dense grid's products (what ``sparse_conv3d.DENSE_ABOVE`` compares).

    .venv/bin/python benchmarks/bench_conv3d_middle.py [--threads 1 2] [--runs 3] [--voxels 30000] [--grid NX NY NZ]
        [--cloud POINTS]

``--cloud N``: the voxels of ``bench_voxelnet.py``'s synthetic sweep of N points (with the encoder's VFE features)
instead of ``--voxels`` random sites. spconv is optional (``pip install spconv``: its CPU-only build); without it,
dense and gather_scatter are timed.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import torch
from omegaconf import OmegaConf

from wild_drive.config import config_dir
from wild_drive.models.encoders.conv3d_middle import Conv3dMiddle, spconv_module
from wild_drive.models.encoders.sparse_conv3d import window_counts
from wild_drive.models.encoders.voxelize import grid_size


def random_voxels(grid: tuple[int, int, int], count: int, dim: int, seed: int = 0):
    """``count`` distinct occupied voxels of one sample: features ``(V, dim)``, coords ``(V, 4)`` [batch, z, y, x]."""
    g = torch.Generator().manual_seed(seed)
    nx, ny, nz = grid
    flat = torch.randperm(nx * ny * nz, generator=g)[:count]
    coords = torch.stack((torch.zeros_like(flat), flat // (ny * nx), (flat // nx) % ny, flat % nx), dim=1)
    return torch.randn(count, dim, generator=g), coords


def cloud_voxels(points: int):
    """The VFE features and coords of ``bench_voxelnet.synthetic_cloud(points)`` through the voxelnet config."""
    sys.path.insert(0, str(Path(__file__).parent))
    from bench_voxelnet import encoder_from_config, synthetic_cloud

    encoder = encoder_from_config("voxelnet", 128)
    with torch.no_grad():
        voxels = encoder.voxelize(*synthetic_cloud(points))
        return encoder.voxel_features(voxels), voxels.coords.long()


def layer_report(middle: Conv3dMiddle, coords: torch.Tensor, grid: tuple[int, int, int]) -> str:
    nx, ny, nz = grid
    shape, parts = (nz, ny, nx), []
    for stride, padding in zip(middle.strides, middle.paddings):
        counts = window_counts(coords, shape, 1, kernel=(3, 3, 3), stride=stride, padding=padding)
        parts.append(f"{int((counts > 0).sum())} sites, pairs {float(counts.sum()) / (counts.numel() * 27):.0%}")
        coords, shape = (counts > 0).nonzero(), tuple(counts.shape[1:])
    return "; ".join(parts)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--threads", type=int, nargs="+", default=[1, 2], help="torch intra-op thread counts to try")
    parser.add_argument("--runs", type=int, default=3, help="forwards per path and thread count (the best is printed)")
    parser.add_argument("--voxels", type=int, default=30000, help="occupied voxels at random sites")
    parser.add_argument("--cloud", type=int, default=0, help="the voxels of a synthetic sweep of this many points")
    parser.add_argument("--grid", type=int, nargs=3, default=None, help="NX NY NZ (default: voxelnet.yaml's)")
    args = parser.parse_args()
    cfg = OmegaConf.load(Path(config_dir()) / "lidar_encoder" / "voxelnet.yaml")
    grid = tuple(args.grid) if args.grid else grid_size(cfg.point_cloud_range, cfg.voxel_size)
    torch.manual_seed(0)
    middle = Conv3dMiddle(in_dim=int(cfg.fc_width), layers=list(cfg.middle_layers), sparse="dense").eval()
    if args.cloud:
        features, coords = cloud_voxels(args.cloud)
    else:
        features, coords = random_voxels(grid, args.voxels, int(cfg.fc_width))
    paths = {"dense": middle.forward_dense, "gather_scatter": middle.forward_gather_scatter}
    if spconv_module() is not None:
        paths["spconv"] = middle.forward_sparse
    source = f"a {args.cloud}-point sweep" if args.cloud else "random sites"
    print(f"grid={grid} voxels={len(coords)} ({source}); paths {list(paths)}")
    print(f"layers: {layer_report(middle, coords, grid)}")
    for threads in args.threads:
        torch.set_num_threads(threads)
        wall: dict[str, list[float]] = {name: [] for name in paths}
        cpu: dict[str, list[float]] = {name: [] for name in paths}
        outs: dict[str, torch.Tensor] = {}
        with torch.no_grad():
            for _ in range(args.runs):  # the paths interleaved, so a shared machine's load falls on each alike
                for name, forward in paths.items():
                    start, start_cpu = time.perf_counter(), time.process_time()
                    outs[name] = forward(features, coords, 1, grid)
                    wall[name].append(time.perf_counter() - start)
                    cpu[name].append(time.process_time() - start_cpu)
        line = f"threads={threads}"
        for name in paths:
            diff = float((outs[name] - outs["dense"]).abs().max())
            line += f" | {name} {min(wall[name]):6.2f} s ({min(cpu[name]):6.2f} s CPU), max |diff| {diff:.1e}"
        print(line, flush=True)


if __name__ == "__main__":
    main()
