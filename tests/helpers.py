"""Helpers shared by the test modules: a synthetic eye (no world, no rendering), a small landmark world's
view, and error measures."""

from __future__ import annotations

import math
import os

import pytest
import torch


class SyntheticEye:
    """A smooth, position-dependent ZM-like field, rotatable about the nest like ``neuroant.vision.WorldView``.

    ``amplitudes(xy (..., 2)) -> (..., 81)`` float64; differentiable in xy (no in-place writes).
    """

    def __init__(self, rotation_rad: float = 0.0) -> None:
        k = torch.arange(81, dtype=torch.float64)
        self.fx = 1.0 + k / 10.0
        self.fy = (k % 7) * 2.0
        self.rotation_rad = rotation_rad

    def rotated(self, rotation_rad: float) -> SyntheticEye:
        return SyntheticEye(self.rotation_rad + rotation_rad)

    def amplitudes(self, xy: torch.Tensor) -> torch.Tensor:
        xy = xy.to(torch.float64)
        if self.rotation_rad:
            c, s = math.cos(-self.rotation_rad), math.sin(-self.rotation_rad)
            xy = torch.stack([c * xy[..., 0] - s * xy[..., 1], s * xy[..., 0] + c * xy[..., 1]], dim=-1)
        a = 0.05 * (1 + torch.sin(xy[..., :1] * self.fx * 3 + xy[..., 1:2] * self.fy))
        return torch.cat([torch.full_like(a[..., :1], 0.65), a[..., 1:]], dim=-1)


def rel_l1(a: torch.Tensor, ref: torch.Tensor) -> torch.Tensor:
    """Per-view relative L1 error of ``a`` against ``ref``, both (B, K): (B,) float64."""
    return (a.double() - ref.double()).abs().sum(1) / ref.double().abs().sum(1)


def same(a, b) -> bool:
    """Bit-for-bit equality of two tensors (NaN equals NaN: records hold NaN where no value exists),
    or of two equal non-tensors."""
    if not isinstance(a, torch.Tensor):
        return a == b
    if a.shape != b.shape or a.dtype != b.dtype:
        return False
    if a.is_floating_point():
        both_nan = torch.isnan(a) & torch.isnan(b)
        return bool((both_nan | (a == b)).all())
    return torch.equal(a, b)


def pillar(x: float, y: float, w: float, h: float) -> list:
    """Two upright triangles: a flat 'tree' of width ``w`` and height ``h`` facing the nest."""
    ux, uy = -y / math.hypot(x, y) * w / 2, x / math.hypot(x, y) * w / 2
    a, b = (x - ux, y - uy), (x + ux, y + uy)
    return [
        [[a[0], a[1], 0.0], [b[0], b[1], 0.0], [b[0], b[1], h]],
        [[a[0], a[1], 0.0], [b[0], b[1], h], [a[0], a[1], h]],
    ]


def pillars_view():
    """A ``WorldView`` (eye 1 cm high, exact renders) of six landmarks of different sizes around the
    nest, 2.5-6 m away: every direction looks different."""
    from neuroant.vision import WorldView
    from neuroant.world import World

    tris = []
    for i, (r, h) in enumerate([(3.0, 1.5), (4.0, 0.6), (2.5, 2.5), (5.0, 1.0), (3.5, 0.3), (6.0, 3.0)]):
        ang = 2 * math.pi * i / 6 + 0.3
        tris += pillar(r * math.cos(ang), r * math.sin(ang), 0.4 + 0.3 * i, h)
    return WorldView(World(torch.tensor(tris, dtype=torch.float64)), 0.01, 0.0)


def require_c_kernel() -> None:
    """Skip the test when this machine cannot build the vision C kernel; fail instead under CI=true."""
    from neuroant.vision.kernel import KernelUnavailableError, load_kernel

    try:
        load_kernel()
    except KernelUnavailableError as err:
        if os.environ.get("CI") == "true":
            pytest.fail(f"CI=true but the C kernel is unavailable: {err}")
        pytest.skip(f"no C kernel on this machine: {err}")
