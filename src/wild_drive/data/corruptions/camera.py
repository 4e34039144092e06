"""Camera degradations (image (3, H, W) float in [0, 1]); severity tables are per level 1..5."""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F

from wild_drive.data.corruptions.base import Corruption
from wild_drive.registry import register


class CameraCorruption(Corruption):
    modality = "camera"

    def apply(self, sample: dict, generator: torch.Generator) -> dict:
        sample["image"] = self.corrupt(sample["image"], generator).clamp(0.0, 1.0)
        return sample

    def corrupt(self, image: torch.Tensor, generator: torch.Generator) -> torch.Tensor:
        raise NotImplementedError


def _rand(generator: torch.Generator, *shape: int) -> torch.Tensor:
    return torch.rand(shape, generator=generator)


@register("corruption", "camera_blackout")
class CameraBlackout(CameraCorruption):
    """Camera failure: a black image and ``camera_present`` False (severity has no effect)."""

    def apply(self, sample: dict, generator: torch.Generator) -> dict:
        sample["image"] = torch.zeros_like(sample["image"])
        sample["camera_present"] = False
        return sample


@register("corruption", "overexposure")
class Overexposure(CameraCorruption):
    """Sensor saturation: a gain and an offset, clipped at 1."""

    def corrupt(self, image, generator):
        gain, offset = self.level([(1.4, 0.05), (1.8, 0.1), (2.3, 0.18), (2.9, 0.26), (3.6, 0.35)])
        return image * gain + offset


@register("corruption", "gaussian_noise")
class GaussianNoise(CameraCorruption):
    def corrupt(self, image, generator):
        sigma = self.level([0.04, 0.08, 0.12, 0.18, 0.26])
        return image + sigma * torch.randn(image.shape, generator=generator)


@register("corruption", "motion_blur")
class MotionBlur(CameraCorruption):
    """A line kernel of random direction; its length is a fraction of the image width."""

    def corrupt(self, image, generator):
        length = max(3, int(round(self.level([0.01, 0.02, 0.03, 0.045, 0.06]) * image.shape[-1])) | 1)
        angle = float(_rand(generator, 1)) * math.pi
        steps = torch.linspace(-(length // 2), length // 2, length)
        kernel = torch.zeros(length, length)
        rows = (length // 2 + steps * math.sin(angle)).round().long().clamp(0, length - 1)
        cols = (length // 2 + steps * math.cos(angle)).round().long().clamp(0, length - 1)
        kernel[rows, cols] = 1.0
        kernel = (kernel / kernel.sum()).expand(3, 1, length, length)  # (3, 1, L, L) depthwise
        padded = F.pad(image[None], [length // 2] * 4, mode="replicate")
        return F.conv2d(padded, kernel, groups=3)[0]


@register("corruption", "lens_occlusion")
class LensOcclusion(CameraCorruption):
    """Mud or a leaf on the lens: soft dark discs covering about the level's fraction of the image."""

    def corrupt(self, image, generator):
        coverage, count = self.level([(0.05, 1), (0.1, 2), (0.18, 2), (0.28, 3), (0.42, 4)])
        _, h, w = image.shape
        radius = math.sqrt(coverage * h * w / (count * math.pi))
        centres = _rand(generator, count, 2) * torch.tensor([h, w])
        ys, xs = torch.meshgrid(
            torch.arange(h, dtype=torch.float32), torch.arange(w, dtype=torch.float32), indexing="ij"
        )
        dist = torch.sqrt((ys[None] - centres[:, 0, None, None]) ** 2 + (xs[None] - centres[:, 1, None, None]) ** 2)
        alpha = torch.sigmoid((radius - dist) / max(radius * 0.1, 1.0)).amax(dim=0)  # (H, W)
        smudge = torch.tensor([0.12, 0.10, 0.07])[:, None, None]
        return image * (1 - alpha) + smudge * alpha


@register("corruption", "haze")
class Haze(CameraCorruption):
    """Fog: blend with a bright airlight, thicker towards the top of the image (the far field)."""

    def corrupt(self, image, generator):
        density = self.level([0.25, 0.4, 0.55, 0.7, 0.85])
        _, h, _ = image.shape
        far = torch.linspace(1.0, 0.5, h)[None, :, None]  # top rows see farther
        transmission = 1.0 - density * far
        airlight = 0.8 + 0.1 * float(_rand(generator, 1))
        return image * transmission + airlight * (1 - transmission)
