"""``tiny_cnn``: a small trainable camera encoder for the CPU default (stride 16, like ViT-S/16)."""

from __future__ import annotations

import torch
from torch import nn

from wild_drive.models.encoders.base import CameraEncoder, check_image, normalize_imagenet, pad_to_multiple
from wild_drive.registry import register


def _conv_bn_relu(c_in: int, c_out: int, stride: int) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv2d(c_in, c_out, 3, stride=stride, padding=1, bias=False),
        nn.BatchNorm2d(c_out),
        nn.ReLU(inplace=True),
    )


@register("camera_encoder", "tiny_cnn")
class TinyCNNCameraEncoder(CameraEncoder):
    """Four stride-2 conv stages (16x downsampling) and a 1x1 projection to ``out_dim``.

    ~0.1 M parameters at the default widths; a few ms per 256x144 image on a CPU core.
    """

    stride = 16

    def __init__(self, *, out_dim: int, widths: tuple[int, ...] | list[int] = (16, 32, 64, 96)) -> None:
        super().__init__()
        if len(widths) != 4:
            raise ValueError(f"tiny_cnn: widths must have 4 entries (one per stride-2 stage), got {widths}")
        self.out_dim = int(out_dim)
        stages, c_in = [], 3
        for width in widths:
            stages.append(_conv_bn_relu(c_in, int(width), stride=2))
            c_in = int(width)
        self.stages = nn.Sequential(*stages, _conv_bn_relu(c_in, c_in, stride=1))
        self.proj = nn.Conv2d(c_in, self.out_dim, 1)

    def forward(self, image: torch.Tensor) -> torch.Tensor:
        check_image(image, "tiny_cnn")
        x = pad_to_multiple(normalize_imagenet(image), self.stride)
        x = self.proj(self.stages(x))  # (B, D, H_c, W_c)
        return x.permute(0, 2, 3, 1).contiguous()  # (B, H_c, W_c, D)
