"""Panorama geometry and input validation shared by the renderer and the encoders."""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import torch

from neuroant.errors import NeuroantError


class VisionInputError(NeuroantError, ValueError):
    """A vision input is malformed; the message names the bad argument."""


@dataclass(frozen=True)
class PanoramaSpec:
    """Pixel grid of the panorama (the reference: 1 deg/pixel, -15..90 deg, 360 deg azimuth).

    Column c covers relative azimuth ``[-fov/2 + c res, -fov/2 + (c+1) res]`` deg (left of the
    heading is positive); row r covers elevation ``[el_max - (r+1) res, el_max - r res]`` deg
    (row 0 at the top).
    """

    deg_per_px: float = 1.0
    el_min_deg: float = -15.0
    el_max_deg: float = 90.0
    az_fov_deg: float = 360.0

    def __post_init__(self) -> None:
        res = self.deg_per_px
        if not (math.isfinite(res) and res > 0):
            raise VisionInputError(f"deg_per_px must be finite and > 0, got {res}")
        if not (-90.0 <= self.el_min_deg < self.el_max_deg <= 90.0):
            raise VisionInputError(
                f"need -90 <= el_min_deg < el_max_deg <= 90, got el_min_deg={self.el_min_deg}, "
                f"el_max_deg={self.el_max_deg}"
            )
        if not (0.0 < self.az_fov_deg <= 360.0):
            raise VisionInputError(f"az_fov_deg must be in (0, 360], got {self.az_fov_deg}")
        # Whole pixels everywhere, and the horizon on a row boundary (the reference's ground
        # polygon is axis-aligned, so its edge lands on pixel boundaries).
        for name, value in (
            ("360 / deg_per_px", 360.0 / res),
            ("az_fov_deg / deg_per_px", self.az_fov_deg / res),
            ("el_max_deg / deg_per_px", self.el_max_deg / res),
            ("el_min_deg / deg_per_px", self.el_min_deg / res),
        ):
            if abs(value - round(value)) > 1e-9:
                raise VisionInputError(f"{name} must be an integer, got {value}")
        if self.n_circle * (self.n_rows + 1) > 1 << 23:
            raise VisionInputError(f"deg_per_px={res} is too fine (more than 2**23 pixels per view)")

    @property
    def n_rows(self) -> int:
        return round((self.el_max_deg - self.el_min_deg) / self.deg_per_px)

    @property
    def n_cols(self) -> int:
        return round(self.az_fov_deg / self.deg_per_px)

    @property
    def n_circle(self) -> int:
        """Columns in a full turn."""
        return round(360.0 / self.deg_per_px)

    @property
    def n_sky_rows(self) -> int:
        """Rows above the horizon (every row below is ground)."""
        return min(self.n_rows, max(0, round(self.el_max_deg / self.deg_per_px)))


def _all_finite(x: torch.Tensor) -> bool:
    """No NaN or inf in x (1-d or 2-d): small tensors as Python floats (no torch kernel, which
    costs ~50 us at batch 1 when its code is out of cache), others with torch."""
    if x.numel() <= 64:
        values = x.tolist()
        return all(map(math.isfinite, values if x.dim() == 1 else itertools.chain.from_iterable(values)))
    return bool(torch.isfinite(x).all())


def check_positions(xy: torch.Tensor, name: str = "xy") -> None:
    if not isinstance(xy, torch.Tensor):
        raise VisionInputError(f"{name} must be a torch.Tensor of shape (B, 2), got {type(xy).__name__}")
    if xy.dim() != 2 or xy.shape[1] != 2:
        raise VisionInputError(f"{name} must have shape (B, 2), got {tuple(xy.shape)}")
    if not xy.is_floating_point():
        raise VisionInputError(f"{name} must be a floating tensor, got {xy.dtype}")
    if not _all_finite(xy):
        raise VisionInputError(f"{name} contains NaN or inf")


def check_heading(heading_rad: torch.Tensor, batch: int, name: str = "heading_rad") -> None:
    if not isinstance(heading_rad, torch.Tensor):
        raise VisionInputError(f"{name} must be a torch.Tensor of shape (B,), got {type(heading_rad).__name__}")
    if tuple(heading_rad.shape) != (batch,):
        raise VisionInputError(f"{name} must have shape ({batch},) to match xy, got {tuple(heading_rad.shape)}")
    if not heading_rad.is_floating_point():
        raise VisionInputError(f"{name} must be a floating tensor, got {heading_rad.dtype}")
    if not _all_finite(heading_rad):
        raise VisionInputError(f"{name} contains NaN or inf")


def check_eye_height(eye_height_m: float) -> float:
    try:
        z = float(eye_height_m)
    except (TypeError, ValueError):
        raise VisionInputError(f"eye_height_m must be a number, got {eye_height_m!r}") from None
    if not (math.isfinite(z) and z > 0):
        raise VisionInputError(f"eye_height_m must be finite and > 0, got {eye_height_m}")
    return z


def check_world(world) -> torch.Tensor:
    tri = getattr(world, "triangles", None)
    if not isinstance(tri, torch.Tensor) or tri.dim() != 3 or tuple(tri.shape[1:]) != (3, 3):
        shape = tuple(tri.shape) if isinstance(tri, torch.Tensor) else type(tri).__name__
        raise VisionInputError(f"world.triangles must be a (T, 3, 3) tensor, got {shape}")
    if not bool(torch.isfinite(tri).all()):
        raise VisionInputError("world.triangles contains NaN or inf")
    return tri
