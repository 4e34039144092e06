"""VoxelNet's Conv3D middle layers (``conf/lidar_encoder/voxelnet.yaml``), dense against spconv, on the CPU: seconds per
forward and, per run, the output sites where spconv's result differs from the dense one.

    .venv/bin/python benchmarks/bench_conv3d_middle.py [--threads 1 2] [--runs 4] [--voxels 30000] [--grid NX NY NZ]

spconv is optional (``pip install spconv``: its CPU-only build); without it only the dense path is timed.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import torch
from omegaconf import OmegaConf

from wild_drive.config import config_dir
from wild_drive.models.encoders.conv3d_middle import Conv3dMiddle, spconv_module
from wild_drive.models.encoders.voxelize import grid_size


def random_voxels(grid: tuple[int, int, int], count: int, dim: int, seed: int = 0):
    """``count`` distinct occupied voxels of one sample: features ``(V, dim)``, coords ``(V, 4)`` [batch, z, y, x]."""
    g = torch.Generator().manual_seed(seed)
    nx, ny, nz = grid
    flat = torch.randperm(nx * ny * nz, generator=g)[:count]
    coords = torch.stack((torch.zeros_like(flat), flat // (ny * nx), (flat // nx) % ny, flat % nx), dim=1)
    return torch.randn(count, dim, generator=g), coords


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--threads", type=int, nargs="+", default=[1, 2], help="torch intra-op thread counts to try")
    parser.add_argument("--runs", type=int, default=4, help="sparse forwards per thread count")
    parser.add_argument("--voxels", type=int, default=30000, help="occupied voxels")
    parser.add_argument("--grid", type=int, nargs=3, default=None, help="NX NY NZ (default: voxelnet.yaml's)")
    args = parser.parse_args()
    cfg = OmegaConf.load(Path(config_dir()) / "lidar_encoder" / "voxelnet.yaml")
    grid = tuple(args.grid) if args.grid else grid_size(cfg.point_cloud_range, cfg.voxel_size)
    torch.manual_seed(0)
    middle = Conv3dMiddle(in_dim=int(cfg.fc_width), layers=list(cfg.middle_layers), sparse=False).eval()
    features, coords = random_voxels(grid, args.voxels, int(cfg.fc_width))
    has_spconv = spconv_module() is not None
    print(f"grid={grid} voxels={args.voxels} spconv={'yes' if has_spconv else 'not installed'}")
    for threads in args.threads:
        torch.set_num_threads(threads)
        with torch.no_grad():
            start = time.perf_counter()
            dense = middle.forward_dense(features, coords, 1, grid)
            line = f"threads={threads} dense {time.perf_counter() - start:6.2f} s"
            if has_spconv:
                sites = int((dense.abs().amax(1) > 0).sum())
                seconds, wrong = [], []
                for _ in range(args.runs):
                    start = time.perf_counter()
                    sparse = middle.forward_sparse(features, coords, 1, grid)
                    seconds.append(time.perf_counter() - start)
                    wrong.append(int(((sparse - dense).abs().amax(1) > 1e-4).sum()))
                line += f" | spconv {min(seconds):6.2f} s, sites differing per run {wrong} of {sites}"
        print(line, flush=True)


if __name__ == "__main__":
    main()
