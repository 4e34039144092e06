"""``dinov3_vits16``: DINOv3 ViT-S/16 (distilled, 21.6 M parameters) through timm, frozen by default.

Weights are never downloaded and never silently random: ``init="pretrained"`` (the default) loads
``weights`` (a timm ``model.safetensors`` / ``pytorch_model.bin`` file, or a folder holding one) or,
when ``weights`` is not given, the Hugging Face cache entry of ``timm/vit_small_patch16_dinov3.lvd1689m``;
if neither exists it raises :class:`MissingWeightsError` saying where to put the file.
``init="random"`` builds the same network with random weights, for shape tests and benchmarks only.
"""

from __future__ import annotations

from pathlib import Path

import torch
from torch import nn

from wild_drive.models.encoders.base import CameraEncoder, check_image, normalize_imagenet, pad_to_multiple
from wild_drive.registry import register
from wild_drive.weights import MissingWeightsError

TIMM_NAME = "vit_small_patch16_dinov3"
HF_REPO = "timm/vit_small_patch16_dinov3.lvd1689m"
WEIGHT_FILES = ("model.safetensors", "pytorch_model.bin")


def resolve_weights(weights: str | Path | None) -> Path:
    """The weight file to load: ``weights`` (a file, or a folder holding one) or the HF cache."""
    if weights is not None:
        path = Path(weights).expanduser()
        candidates = [path] if path.is_file() else [path / name for name in WEIGHT_FILES]
        for candidate in candidates:
            if candidate.is_file():
                return candidate
        where = f"{path}" if path.suffix else f"{path}/{WEIGHT_FILES[0]}"
    else:
        cached = _hf_cache_file()
        if cached is not None:
            return cached
        where = f"the Hugging Face cache ({HF_REPO})"
    raise MissingWeightsError(
        f"dinov3_vits16: pretrained weights not found at {where}. Put the timm weight file "
        f"'{WEIGHT_FILES[0]}' of {HF_REPO} there (camera_encoder.weights=<file or folder>, by default "
        f"${{paths.weights_dir}}/vit_small_patch16_dinov3.lvd1689m/), or use init=random for shape tests only."
    )


def _hf_cache_file() -> Path | None:
    try:
        from huggingface_hub import try_to_load_from_cache
    except ImportError:
        return None
    for name in WEIGHT_FILES:
        found = try_to_load_from_cache(HF_REPO, name)
        if isinstance(found, str) and Path(found).is_file():
            return Path(found)
    return None


@register("camera_encoder", "dinov3_vits16")
class DINOv3CameraEncoder(CameraEncoder):
    """Patch tokens of DINOv3 ViT-S/16 (class and register tokens removed) as ``(B, H/16, W/16, D)``.

    Any input size works (RoPE positions; inputs are zero-padded up to a multiple of 16). When
    ``out_dim`` differs from the ViT width (384) a trainable linear projects to it.
    """

    stride = 16

    def __init__(
        self,
        *,
        out_dim: int,
        weights: str | None = None,
        init: str = "pretrained",
        frozen: bool = True,
    ) -> None:
        super().__init__()
        import timm

        if init not in ("pretrained", "random"):
            raise ValueError(f"dinov3_vits16: init must be 'pretrained' or 'random', got {init!r}")
        if init == "pretrained":
            file = resolve_weights(weights)
            self.vit = timm.create_model(
                TIMM_NAME, pretrained=True, num_classes=0, pretrained_cfg_overlay=dict(file=str(file))
            )
        else:
            self.vit = timm.create_model(TIMM_NAME, pretrained=False, num_classes=0)
        self.init = init
        self.out_dim = int(out_dim)
        self.frozen = bool(frozen)
        width = int(self.vit.embed_dim)
        self.proj = nn.Identity() if width == self.out_dim else nn.Linear(width, self.out_dim)
        if self.frozen:
            self.vit.requires_grad_(False)
            self.vit.eval()

    def trainable_parameters(self) -> list[nn.Parameter]:
        """Frozen: the projection to ``out_dim`` alone (the ViT keeps its pretrained weights); else everything."""
        return list(self.proj.parameters()) if self.frozen else list(self.parameters())

    def train(self, mode: bool = True) -> "DINOv3CameraEncoder":
        super().train(mode)
        if self.frozen:
            self.vit.eval()  # a frozen backbone stays in inference mode (no dropout / drop-path)
        return self

    def forward(self, image: torch.Tensor) -> torch.Tensor:
        check_image(image, "dinov3_vits16")
        x = pad_to_multiple(normalize_imagenet(image), self.stride)
        grid_h, grid_w = x.shape[-2] // self.stride, x.shape[-1] // self.stride
        with torch.set_grad_enabled(torch.is_grad_enabled() and not self.frozen):
            tokens = self.vit.forward_features(x)  # (B, prefix + H_c*W_c, 384)
        tokens = tokens[:, self.vit.num_prefix_tokens :]  # drop class + register tokens
        tokens = self.proj(tokens)  # (B, H_c*W_c, D)
        return tokens.reshape(tokens.shape[0], grid_h, grid_w, self.out_dim)
