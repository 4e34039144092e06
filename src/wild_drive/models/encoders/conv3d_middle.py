"""VoxelNet's convolutional middle layers: Conv3D-BN-ReLU over the 4D voxel tensor, sparse or dense.

Every path holds the same parameters (``nn.Conv3d`` weights in torch's layout, ``nn.BatchNorm1d`` norms) and computes
the same function: a voxel grid whose empty cells are zero, each layer a 3D convolution whose output exists where any
input voxel falls in its kernel window (spconv's ``SparseConv3d`` semantics), batch-normalised over those sites only
and zero elsewhere. The paths (``sparse``):

* ``gather_scatter``: our own sparse convolution (``sparse_conv3d.py``: a rulebook per layer, a gather, a matmul and
  a scatter-add per kernel offset), plain torch, forward and backward on any device;
* ``spconv``: the ``spconv`` package (optional, never a dependency), CUDA builds only (``spconv-cu12x``): on the CPU,
  spconv 2.3.8 (PyPI's ``spconv``) runs forward only (its backward asks for a CUDA stream) and with two torch threads
  gave wrong values at some sites (``docs/voxelnet.md``, ``benchmarks/bench_conv3d_middle.py``);
* ``dense``: ``torch.nn.functional.conv3d`` on the full grid, masked with the propagated occupancy: the reference;
* ``auto``: spconv for a GPU input where a CUDA build imports, ``gather_scatter`` otherwise.
"""

from __future__ import annotations

import importlib
from collections.abc import Mapping, Sequence
from typing import Any

import torch
from torch import nn

from wild_drive.models.encoders.sparse_conv3d import conv3d_sites

BACKENDS = ("auto", "gather_scatter", "spconv", "dense")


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


def _parse_sparse(sparse: Any) -> str:
    if sparse not in BACKENDS or isinstance(sparse, bool):
        raise ValueError(
            f"lidar_encoder.sparse must be one of {', '.join(BACKENDS)} (the old false is dense, true "
            f"spconv), got {sparse!r}"
        )
    return sparse


class Conv3dMiddle(nn.Module):
    """``(V, C_in)`` voxel features at ``coords (V, 4)`` [batch, z, y, x] -> dense ``(B, C_out, D', ny, nx)``."""

    def __init__(self, *, in_dim: int, layers: Sequence[Mapping[str, Any]], sparse: str = "auto") -> None:
        super().__init__()
        self.sparse = _parse_sparse(sparse)
        if self.sparse == "spconv" and spconv_module() is None:
            raise ImportError(
                "lidar_encoder.sparse=spconv needs the 'spconv' package (spconv-cu12x for CUDA), which does not import "
                "here; use sparse=auto or gather_scatter (or dense, the reference)"
            )
        if not layers:
            raise ValueError("lidar_encoder.middle_layers needs at least one Conv3D layer")
        convs, norms, c_in = [], [], int(in_dim)
        self.strides, self.paddings = [], []
        for i, layer in enumerate(layers):
            stride, padding = tuple(int(s) for s in layer["stride"]), tuple(int(p) for p in layer["padding"])
            if len(stride) != 3 or len(padding) != 3:
                raise ValueError(
                    f"lidar_encoder.middle_layers[{i}]: stride and padding need 3 values (z, y, x), got {layer}"
                )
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

    def backend(self, device: torch.device) -> str:
        """The path a ``device`` input takes: ``sparse`` with ``auto`` resolved."""
        if self.sparse != "auto":
            return self.sparse
        cuda_spconv = device.type == "cuda" and spconv_module() is not None and spconv_runs_on_cuda()
        return "spconv" if cuda_spconv else "gather_scatter"

    def uses_spconv(self, device: torch.device) -> bool:
        return self.backend(device) == "spconv"

    def forward(
        self, features: torch.Tensor, coords: torch.Tensor, batch: int, grid: tuple[int, int, int]
    ) -> torch.Tensor:
        backend = self.backend(features.device)
        if backend == "spconv" and not features.is_cuda:
            raise RuntimeError(
                "lidar_encoder.sparse=spconv on a CPU input: spconv 2.3's CPU path cannot train (its backward asks "
                "for a CUDA stream) and gives wrong sites with more than one torch thread; use sparse=auto or "
                "gather_scatter"
            )
        return {
            "gather_scatter": self.forward_gather_scatter,
            "spconv": self.forward_sparse,
            "dense": self.forward_dense,
        }[backend](features, coords, batch, grid)

    def forward_gather_scatter(self, features, coords, batch: int, grid: tuple[int, int, int]) -> torch.Tensor:
        nx, ny, nz = grid
        coords, shape = coords.long(), (nz, ny, nx)
        for conv, norm, stride, padding in zip(self.convs, self.norms, self.strides, self.paddings):
            features, coords, shape = conv3d_sites(
                features, coords, shape, batch, conv.weight, stride=stride, padding=padding
            )  # (V', C') at the new active sites
            features = torch.relu(norm(features))
        b, z, y, x = coords.unbind(1)
        volume = features.new_zeros(batch, *shape, features.shape[1])
        volume[b, z, y, x] = features
        return volume.permute(0, 4, 1, 2, 3).contiguous()  # (B, C, D', ny', nx')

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
            raise RuntimeError(
                "lidar_encoder.sparse=true with a GPU input needs a CUDA build of spconv (spconv-cu12x); "
                "the installed one is the CPU-only 'spconv'"
            )
        nx, ny, nz = grid
        tensor = spconv.SparseConvTensor(features, coords.int(), [nz, ny, nx], batch)
        for conv, norm, sparse_conv in zip(self.convs, self.norms, self._spconv_layers(spconv)):
            weight = conv.weight.permute(
                0, 2, 3, 4, 1
            )  # torch (out, in, kz, ky, kx) -> spconv's KRSC (out, kz, ky, kx, in)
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
