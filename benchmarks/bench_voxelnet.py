"""Milliseconds per cloud of the VoxelNet encoder on the CPU, both config sizes, ~30k and ~120k points; the
paper-size ``voxelnet`` once per middle-layer path (``--sparse``, dense the reference).

    .venv/bin/python benchmarks/bench_voxelnet.py [--threads N] [--repeats R] [--sparse gather_scatter dense]
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import torch
from omegaconf import OmegaConf

from wild_drive import registry
from wild_drive.config import config_dir


def synthetic_cloud(num: int, seed: int = 0) -> tuple[torch.Tensor, torch.Tensor]:
    """A ground-like cloud with clutter: dense near the vehicle, like a spinning LiDAR."""
    g = torch.Generator().manual_seed(seed)
    radius = torch.rand(num, generator=g).pow(2) * 45 + 1.0
    angle = torch.rand(num, generator=g) * 2 * torch.pi
    z = -1.7 + torch.randn(num, generator=g).abs() * 0.6
    points = torch.stack((radius * angle.cos(), radius * angle.sin(), z, torch.rand(num, generator=g)), dim=1)
    return points[None], torch.ones(1, num, dtype=torch.bool)


def encoder_from_config(option: str, model_dim: int, **overrides):
    cfg = OmegaConf.load(Path(config_dir()) / "lidar_encoder" / f"{option}.yaml")
    cfg.out_dim = model_dim
    for key, value in overrides.items():
        cfg[key] = value
    return registry.build("lidar_encoder", cfg).eval()


def time_ms(fn, repeats: int) -> tuple[float, float]:
    """Median wall-clock and CPU milliseconds of ``fn()`` after a warm-up (the CPU time: what an idle machine's
    threads would spend, the load of a shared machine left out)."""
    fn()  # warm-up
    wall, cpu = [], []
    for _ in range(repeats):
        start, start_cpu = time.perf_counter(), time.process_time()
        fn()
        wall.append((time.perf_counter() - start) * 1000)
        cpu.append((time.process_time() - start_cpu) * 1000)
    return statistics.median(wall), statistics.median(cpu)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument(
        "--threads",
        type=int,
        default=1,
        help="torch intra-op threads (1: stable on a shared machine; 0: torch's default)",
    )
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--model-dim", type=int, default=128)
    parser.add_argument(
        "--sparse",
        nargs="+",
        default=["gather_scatter", "dense"],
        help="voxelnet's middle-layer paths to time (conv3d_middle.BACKENDS)",
    )
    parser.add_argument("--points", type=int, nargs="+", default=[30_000, 120_000])
    args = parser.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    print(f"threads={torch.get_num_threads()} model_dim={args.model_dim} (median of {args.repeats})")
    runs = [("voxelnet_small", None)] + [("voxelnet", path) for path in args.sparse]
    for option, path in runs:
        encoder = encoder_from_config(option, args.model_dim, **({"sparse": path} if path else {}))
        params = sum(p.numel() for p in encoder.parameters())
        for num in args.points:
            points, mask = synthetic_cloud(num)
            with torch.no_grad():
                voxels = encoder.voxelize(points, mask).num_voxels
                ms, cpu_ms = time_ms(lambda: encoder(points, mask), args.repeats)
            print(
                f"{option:15s} {path or '':14s} params={params / 1e6:.3f}M bev={encoder.bev_shape} points={num:>7d} "
                f"voxels={voxels:>6d} {ms:8.1f} ms/cloud ({cpu_ms:8.1f} ms CPU)",
                flush=True,
            )


if __name__ == "__main__":
    main()
