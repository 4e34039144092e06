"""VoxelNet's convolutional middle layers: Conv3D-BN-ReLU over the 4D voxel tensor, sparse or dense.

Both paths hold the same parameters (``nn.Conv3d`` weights in torch's layout, ``nn.BatchNorm1d`` norms) and compute
the same function: a voxel grid whose empty cells are zero, each layer a 3D convolution whose output exists where any
input voxel falls in its kernel window (spconv's ``SparseConv3d`` semantics), batch-normalised over those sites only
and zero elsewhere. The sparse path runs that through ``spconv`` (an optional package, never a dependency); the dense
path runs ``torch.nn.functional.conv3d`` on the full grid and masks with the propagated occupancy.

``sparse``: ``auto`` uses spconv when the input is on a GPU and a CUDA build of spconv imports (``spconv-cu12x``),
``true`` always (an error if spconv does not import, on a CPU input, or with the CPU-only build and a GPU input),
``false`` never. On the CPU, spconv 2.3.8 (PyPI's ``spconv``) runs forward only (its backward asks for a CUDA stream)
and with two torch threads gave wrong values at some sites (``docs/voxelnet.md``, ``benchmarks/bench_conv3d_middle.py``).
"""

from __future__ import annotations

import importlib
from collections.abc import Mapping, Sequence
from typing import Any

import torch
from torch import nn

def spconv_module() -> Any | None:
    """``spconv.pytorch`` if it imports, else None."""
    try:
        return importlib.import_module("spconv.pytorch")
    except Exception:  # a missing package and a broken build are the same fault here
        return None


def spconv_runs_on_cuda() -> bool:
    """Whether the installed spconv has CUDA kernels (PyPI's plain ``spconv`` is its CPU-only build)."""
    try:
        return not importlib.import_module("spconv.cppconstants").CPU_ONLY_BUILD
    except Exception:
        return False


def _parse_sparse(sparse: Any) -> Any:
    if isinstance(sparse, str) and sparse.lower() in ("true", "false"):
        sparse = sparse.lower() == "true"
    if not (isinstance(sparse, bool) or sparse == "auto"):
        raise ValueError(f"lidar_encoder.sparse must be auto, true or false, got {sparse!r}")
    return sparse


class Conv3dMiddle(nn.Module):
    """``(V, C_in)`` voxel features at ``coords (V, 4)`` [batch, z, y, x] -> dense ``(B, C_out, D', ny, nx)``."""

    def __init__(self, *, in_dim: int, layers: Sequence[Mapping[str, Any]], sparse: Any = "auto") -> None:
        super().__init__()
        self.sparse = _parse_sparse(sparse)
        if self.sparse is True and spconv_module() is None:
            raise ImportError(
                "lidar_encoder.sparse=true needs the 'spconv' package (pip install spconv, or spconv-cu12x for CUDA), "
                "which does not import here; use sparse=auto or false for the dense torch path"
            )
        if not layers:
            raise ValueError("lidar_encoder.middle_layers needs at least one Conv3D layer")
        convs, norms, c_in = [], [], int(in_dim)
        self.strides, self.paddings = [], []
        for i, layer in enumerate(layers):
            stride, padding = tuple(int(s) for s in layer["stride"]), tuple(int(p) for p in layer["padding"])
            if len(stride) != 3 or len(padding) != 3:
                raise ValueError(f"lidar_encoder.middle_layers[{i}]: stride and padding need 3 values (z, y, x), got {layer}")
            convs.append(nn.Conv3d(c_in, int(layer["width"]), 3, stride=stride, padding=padding, bias=False))
            norms.append(nn.BatchNorm1d(int(layer["width"])))
            self.strides.append(stride)
            self.paddings.append(padding)
            c_in = int(layer["width"])
        self.convs, self.norms = nn.ModuleList(convs), nn.ModuleList(norms)
        self.out_dim = c_in

    def out_depth(self, depth: int) -> int:
        """D' for an input grid ``depth`` voxels high."""
        for stride, padding in zip(self.strides, self.paddings):
            depth = (depth + 2 * padding[0] - 3) // stride[0] + 1
        if depth <= 0:
            raise ValueError(f"lidar_encoder.middle_layers shrink the height to {depth} voxels; the grid is too low")
        return depth

    def uses_spconv(self, device: torch.device) -> bool:
        if self.sparse == "auto":
            return device.type == "cuda" and spconv_module() is not None and spconv_runs_on_cuda()
        return bool(self.sparse)

    def forward(self, features: torch.Tensor, coords: torch.Tensor, batch: int, grid: tuple[int, int, int]) -> torch.Tensor:
        if self.uses_spconv(features.device):
            if not features.is_cuda:
                raise RuntimeError(
                    "lidar_encoder.sparse=true on a CPU input: spconv 2.3's CPU path cannot train (its backward asks "
                    "for a CUDA stream) and gives wrong sites with more than one torch thread; use sparse=auto or false")
            return self.forward_sparse(features, coords, batch, grid)
        return self.forward_dense(features, coords, batch, grid)

    def forward_dense(self, features, coords, batch: int, grid: tuple[int, int, int]) -> torch.Tensor:
        nx, ny, nz = grid
        b, z, y, x = coords.unbind(1)
        volume = features.new_zeros(batch, nz, ny, nx, features.shape[1])
        volume[b, z, y, x] = features
        volume = volume.permute(0, 4, 1, 2, 3)  # (B, C, nz, ny, nx)
        occupied = features.new_zeros(batch, 1, nz, ny, nx)
        occupied[b, 0, z, y, x] = 1.0
        for conv, norm, stride, padding in zip(self.convs, self.norms, self.strides, self.paddings):
            volume = conv(volume)  # (B, C', D', ny', nx')
            occupied = nn.functional.max_pool3d(occupied, 3, stride=stride, padding=padding)  # sites any input reaches
            sites = occupied[:, 0] > 0  # (B, D', ny', nx')
            channels_last = volume.permute(0, 2, 3, 4, 1)
            normed = torch.relu(norm(channels_last[sites]))  # (S, C') the sites spconv would hold
            out = channels_last.new_zeros(channels_last.shape)
            out[sites] = normed.to(out.dtype)
            volume = out.permute(0, 4, 1, 2, 3)
        return volume.contiguous()

    def forward_sparse(self, features, coords, batch: int, grid: tuple[int, int, int]) -> torch.Tensor:
        spconv = spconv_module()
        if spconv is None:
            raise ImportError("lidar_encoder.sparse: the 'spconv' package does not import")
        if features.is_cuda and not spconv_runs_on_cuda():
            raise RuntimeError("lidar_encoder.sparse=true with a GPU input needs a CUDA build of spconv (spconv-cu12x); "
                               "the installed one is the CPU-only 'spconv'")
        nx, ny, nz = grid
        tensor = spconv.SparseConvTensor(features, coords.int(), [nz, ny, nx], batch)
        for conv, norm, sparse_conv in zip(self.convs, self.norms, self._spconv_layers(spconv)):
            weight = conv.weight.permute(0, 2, 3, 4, 1)  # torch (out, in, kz, ky, kx) -> spconv's KRSC (out, kz, ky, kx, in)
            tensor = torch.func.functional_call(sparse_conv, {"weight": weight}, (tensor,))
            tensor = tensor.replace_feature(torch.relu(norm(tensor.features)))
        return tensor.dense()  # (B, C, D', ny', nx')

    def _spconv_layers(self, spconv: Any) -> list[nn.Module]:
        """spconv modules holding only each layer's geometry: their weights are this module's, passed per call."""
        cached = self.__dict__.get("_spconv_cache")
        if cached is None:
            cached = [
                spconv.SparseConv3d(conv.in_channels, conv.out_channels, 3, stride=stride, padding=padding, bias=False)
                for conv, stride, padding in zip(self.convs, self.strides, self.paddings)
            ]
            self.__dict__["_spconv_cache"] = cached  # outside the module tree: not in state_dict, not moved by .to()
        return cached
