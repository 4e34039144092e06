"""Corruption contract: a sensor degradation applied to one sample at load time.

A sample is the dict ``ORC2PDataset`` returns: ``image`` (3, H, W) float in [0, 1], ``points``
(N, 5) float x, y, z, intensity, ring (vehicle frame; the ring index stays in the sample so beam
operations can use it, ``collate`` drops it), ``camera_present`` / ``lidar_present`` bools.

Every transform (corruption or augmentation) is called as ``transform(sample, seed=int) -> sample``:
it returns a new dict (the input is not modified), is deterministic for a seed, and touches only
its own modality (``modality`` is "camera" or "lidar"). Severity is 1 (mild) to 5 (severe).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Sequence

if TYPE_CHECKING:
    import torch

SEVERITIES = (1, 2, 3, 4, 5)
# Router order of the availability label (paper section III-D: [l, c, lc]).
AVAILABILITY = ("lidar_only", "camera_only", "both")


def seeded_generator(seed: int) -> "torch.Generator":
    """The CPU generator every transform draws from: a sample's seed folded into torch's 63-bit seed range."""
    import torch

    return torch.Generator().manual_seed(int(seed) & 0x7FFF_FFFF_FFFF_FFFF)


class Corruption:
    """Base class of the ``corruption`` kind; ``modality`` is "camera" or "lidar"."""

    modality: str

    def __init__(self, *, severity: int = 3) -> None:
        if severity not in SEVERITIES:
            raise ValueError(f"{type(self).__name__}: severity must be one of {SEVERITIES}, got {severity!r}")
        self.severity = int(severity)

    def level(self, table: Sequence[Any]) -> Any:
        """The entry of a five-entry per-severity table for this corruption's severity."""
        return table[self.severity - 1]

    def __call__(self, sample: dict, *, seed: int) -> dict:
        out = dict(sample)
        return self.apply(out, seeded_generator(seed))

    def apply(self, sample: dict, generator: "torch.Generator") -> dict:
        raise NotImplementedError

    def __repr__(self) -> str:
        return f"{type(self).__name__}(severity={self.severity})"


def availability_label(camera_present: bool, lidar_present: bool) -> int:
    """Router target: 0 LiDAR-only, 1 camera-only, 2 both (order [l, c, lc]); neither is an error."""
    if camera_present and lidar_present:
        return 2
    if camera_present:
        return 1
    if lidar_present:
        return 0
    raise ValueError("availability_label: neither the camera nor the LiDAR is present; the router has no target")


def build_corruption(name: str, severity: int = 3, **kwargs: Any) -> Corruption:
    """The registered corruption ``name`` at ``severity`` (eval's ``corruption=NAME severity=N``)."""
    from wild_drive.registry import build

    return build("corruption", {"name": name, "severity": severity, **kwargs})
