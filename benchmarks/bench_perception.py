"""Parameter counts and CPU forward times (batch 1, no grad) of every encoder and bridge, both sizes.

    .venv/bin/python benchmarks/bench_perception.py [--threads N] [--repeats R]

CPU default: 256x144 image, voxelnet_small, model_dim 128, d_llm 128, tiny bridges.
Paper: 1280x720 image (DINOv3, random weights: same cost), voxelnet, model_dim 256, d_llm 896 (Qwen2.5-0.5B).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import torch
from omegaconf import OmegaConf

from bench_voxelnet import synthetic_cloud, time_ms
from wild_drive import registry
from wild_drive.config import config_dir
from wild_drive.models.scene import scene_features

SIZES = {
    "cpu": dict(
        image=(144, 256),
        camera=("tiny", "dinov3_vits16"),
        lidar="voxelnet_small",
        bridges=("mlp", "qformer_tiny", "moroformer_tiny"),
        model_dim=128,
        d_llm=128,
    ),
    "paper": dict(
        image=(720, 1280),
        camera=("dinov3_vits16",),
        lidar="voxelnet",
        bridges=("mlp", "qformer", "moroformer"),
        model_dim=256,
        d_llm=896,
    ),
}


def load(group: str, option: str, **values):
    cfg = OmegaConf.load(Path(config_dir()) / group / f"{option}.yaml")
    for key, value in values.items():
        cfg[key] = value
    return cfg


def count(module) -> str:
    total = sum(p.numel() for p in module.parameters())
    trainable = sum(p.numel() for p in module.parameters() if p.requires_grad)
    return f"params={total / 1e6:7.3f}M trainable={trainable / 1e6:7.3f}M"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument(
        "--threads",
        type=int,
        default=1,
        help="torch intra-op threads (1: stable on a shared machine; 0: torch's default)",
    )
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    print(f"threads={torch.get_num_threads()} batch=1 median of {args.repeats}")
    for size, spec in SIZES.items():
        dim = spec["model_dim"]
        height, width = spec["image"]
        image = torch.rand(1, 3, height, width)
        camera_out = None
        for option in spec["camera"]:
            extra = {"init": "random", "weights": None} if option == "dinov3_vits16" else {}
            encoder = registry.build("camera_encoder", load("camera_encoder", option, out_dim=dim, **extra)).eval()
            with torch.no_grad():
                ms = time_ms(lambda: encoder(image), args.repeats)
                camera_out = encoder(image)
            print(
                f"[{size}] camera_encoder {option:16s} {count(encoder)} input={width}x{height} "
                f"tokens={tuple(camera_out.shape[1:3])} {ms:8.1f} ms"
            )
        lidar = registry.build("lidar_encoder", load("lidar_encoder", spec["lidar"], out_dim=dim)).eval()
        points, mask = synthetic_cloud(120_000)
        with torch.no_grad():
            ms = time_ms(lambda: lidar(points, mask), args.repeats)
            bev = lidar(points, mask)
        print(
            f"[{size}] lidar_encoder  {spec['lidar']:16s} {count(lidar)} points=120000 tokens={lidar.bev_shape} {ms:8.1f} ms"
        )

        k = torch.tensor(
            [
                [
                    [1487.75 * width / 1280, 0, 625.0 * width / 1280],
                    [0, 1471.06 * height / 720, 376.5 * height / 720],
                    [0, 0, 1],
                ]
            ]
        )
        rt = torch.tensor([[[1.0, 0, 0, 0], [0, 0, -1, 0], [0, 1, 0, 0], [0, 0, 0, 1]]])  # forward camera at the origin
        present = torch.ones(1, dtype=torch.bool)
        scene = scene_features(
            lidar_bev=bev,
            camera_features=camera_out,
            cam_K=k,
            cam_RT=rt,
            lidar_present=present,
            camera_present=present,
            camera_stride=16,
            point_cloud_range=lidar.point_cloud_range,
            bev_cell=lidar.bev_cell,
        )
        for option in spec["bridges"]:
            bridge = registry.build("bridge", load("bridge", option), in_dim=dim, d_llm=spec["d_llm"]).eval()
            modes = ("all", "hard") if hasattr(bridge, "routing") else (None,)
            for mode in modes:
                if mode:
                    bridge.routing = mode
                with torch.no_grad():
                    ms = time_ms(lambda: bridge(scene), args.repeats)
                    out = bridge(scene)
                label = option + (f"[{mode}]" if mode else "")
                print(
                    f"[{size}] bridge         {label:16s} {count(bridge)} in_tokens={scene.fused_tokens.shape[1]} "
                    f"out={tuple(out.tokens.shape[1:])} {ms:8.1f} ms"
                )


if __name__ == "__main__":
    main()
