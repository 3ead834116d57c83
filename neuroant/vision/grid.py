"""Zernike amplitudes cached on a regular xy grid: lazily computed, bilinearly interpolated.

Amplitudes depend on position only (not heading), so a simulation can look them up instead
of rendering every step. Lookups are differentiable w.r.t. xy (bilinear weights; the grid
values are constants).
"""

from __future__ import annotations

import math
from collections import OrderedDict

import torch

from neuroant.vision.eye import Eye
from neuroant.vision.geometry import VisionInputError, check_positions


class AmplitudeGrid:
    """Amplitudes on nodes ``(i, j) * spacing_m``, computed per square tile on demand.

    Interpolation error vs direct :meth:`Eye.amplitudes` (relative L1 over the 81
    coefficients; World.mat, 300 random points within 3 m of the nest; reproduce with
    ``python -m neuroant.bench vision --grid-error``):

    ==========  ======  =====
    spacing m   median  max
    ==========  ======  =====
    0.005       0.19%   0.35%
    0.01        0.28%   0.51%
    0.02        0.39%   0.65%
    0.05        0.62%   0.96%
    0.1         0.90%   1.45%
    ==========  ======  =====

    Bound (tested): spacing 0.02 m -> every point <= 2%. For scale: the direct amplitudes
    change by ~0.2% over a 1 mm move (pixel quantisation), ~0.7% over 1 cm, and the
    reference pipeline's by ~7% with heading.

    Args:
        world: a :class:`neuroant.world.World` (anything with ``.triangles``), or an
            :class:`Eye` to tabulate (then ``eye_height_m`` must be left unset).
        spacing_m: node spacing, metres.
        eye_height_m: eye height when ``world`` is a world (default 0.01 m).
        tile_nodes: nodes per tile side (a tile is computed in one batch of tile_nodes**2 views).
        max_tiles: tiles kept (least recently used evicted); memory is
            ``max_tiles * tile_nodes**2 * 81 * 4`` bytes (42 MB for the defaults).
        compile: build the Eye with ``compile=True`` (torch backend only: ``torch.compile`` of
            the renderer's per-piece stage, see :class:`~neuroant.vision.render.Stages`).
        backend: the Eye's renderer, ``"auto"`` (default: the C kernel if it builds), ``"c"``
            or ``"torch"`` (see :class:`Eye`).
    """

    def __init__(
        self,
        world,
        spacing_m: float = 0.02,
        *,
        eye_height_m: float | None = None,
        tile_nodes: int = 8,
        max_tiles: int = 2048,
        compile: bool = False,
        backend: str = "auto",
    ) -> None:
        if isinstance(world, Eye) or hasattr(world, "n_coefficients"):  # an eye, or any per-position features
            if eye_height_m is not None or compile or backend != "auto":
                raise VisionInputError(
                    "eye_height_m, compile and backend must be unset when an Eye is given (the Eye has its own)"
                )
            eye = world
        else:
            eye = Eye(world, 0.01 if eye_height_m is None else eye_height_m, compile=compile, backend=backend)
        if not (math.isfinite(spacing_m) and spacing_m > 0):
            raise VisionInputError(f"spacing_m must be finite and > 0, got {spacing_m}")
        if not (isinstance(tile_nodes, int) and tile_nodes >= 2):
            raise VisionInputError(f"tile_nodes must be an int >= 2, got {tile_nodes!r}")
        if not (isinstance(max_tiles, int) and max_tiles >= 1):
            raise VisionInputError(f"max_tiles must be an int >= 1, got {max_tiles!r}")
        self.eye = eye
        self.spacing_m = float(spacing_m)
        self.tile_nodes = tile_nodes
        self.max_tiles = max_tiles
        self._values = torch.empty(0, tile_nodes, tile_nodes, eye.n_coefficients)  # grown on demand
        self._slots: OrderedDict[tuple[int, int], int] = OrderedDict()  # tile key -> slot, LRU order

    @property
    def n_tiles(self) -> int:
        """Tiles currently cached."""
        return len(self._slots)

    def clear(self) -> None:
        self._slots.clear()
        self._values = self._values[:0]

    def __call__(self, xy: torch.Tensor, features: slice | None = None) -> torch.Tensor:
        """Interpolated amplitudes (B, K) float32 at xy ``(B, 2)`` m; differentiable in xy.
        ``features``: only these columns of the tabulated features (gathered alone)."""
        check_positions(xy)
        u = xy / self.spacing_m
        base = torch.floor(u.detach())
        frac = (u - base).to(torch.float32)
        node = base.to(torch.int64)
        k = self.tile_nodes
        # Corner nodes (B, 4, 2): (0,0), (1,0), (0,1), (1,1).
        offs = torch.tensor([[0, 0], [1, 0], [0, 1], [1, 1]])
        corner = node[:, None, :] + offs[None]
        tile = torch.div(corner, k, rounding_mode="floor")
        local = corner - tile * k
        # Unique tiles via one int64 code per corner (flat unique is fast); any member of a
        # group gives its tile indices.
        flat = tile.view(-1, 2)
        codes, inverse = torch.unique((flat[:, 0] << 32) + flat[:, 1], return_inverse=True)
        member = torch.empty(codes.numel(), dtype=torch.int64).scatter_(0, inverse, torch.arange(flat.shape[0]))
        keys = flat[member]
        if keys.shape[0] > self.max_tiles:
            raise VisionInputError(
                f"xy spans {keys.shape[0]} tiles but max_tiles={self.max_tiles}; raise max_tiles or spacing_m"
            )
        slot_of_key = self._ensure(keys)
        slot = slot_of_key[inverse].view(-1, 4)
        # one flat row index per corner: index_select on rows is far faster than 3-d indexing
        row = (slot * k + local[..., 0]) * k + local[..., 1]
        table = self._values.view(-1, self._values.shape[-1])
        if features is not None:
            table = table[:, features]
        vals = table.index_select(0, row.view(-1)).view(-1, 4, table.shape[1])
        fx, fy = frac[:, 0:1], frac[:, 1:2]
        out = vals[:, 0] * ((1 - fx) * (1 - fy))
        out = out.addcmul(vals[:, 1], fx * (1 - fy))
        out = out.addcmul(vals[:, 2], (1 - fx) * fy)
        return out.addcmul(vals[:, 3], fx * fy)

    def _ensure(self, keys: torch.Tensor) -> torch.Tensor:
        """Slots (U,) of the tiles ``keys`` (U, 2), computing the missing ones in one batch."""
        key_list = [tuple(t) for t in keys.tolist()]
        missing = [t for t in key_list if t not in self._slots]
        for t in key_list:
            if t in self._slots:
                self._slots.move_to_end(t)
        if missing:
            self._fill(missing, protect=set(key_list))
        return torch.tensor([self._slots[t] for t in key_list], dtype=torch.int64)

    def _fill(self, missing: list[tuple[int, int]], protect: set) -> None:
        k = self.tile_nodes
        free = self._free_slots(len(missing), protect)
        a = torch.arange(k)
        ii, jj = torch.meshgrid(a, a, indexing="ij")
        t = torch.tensor(missing, dtype=torch.int64)  # (M, 2)
        nodes_i = t[:, 0, None, None] * k + ii  # (M, k, k)
        nodes_j = t[:, 1, None, None] * k + jj
        xy = torch.stack([nodes_i, nodes_j], dim=-1).view(-1, 2).to(torch.float64) * self.spacing_m
        amp = self.eye.amplitudes(xy).view(len(missing), k, k, -1)
        self._values[free] = amp
        for key, s in zip(missing, free.tolist()):
            self._slots[key] = s

    def _free_slots(self, n: int, protect: set) -> torch.Tensor:
        """n slots for new tiles: unused ones first, then the least recently used unprotected."""
        used = len(self._slots)
        n_new = min(n, self.max_tiles - used)
        capacity = self._values.shape[0]
        if n_new > 0 and used + n_new > capacity:  # grow geometrically, up to max_tiles
            new_capacity = min(self.max_tiles, max(used + n_new, 2 * capacity))
            grown = self._values.new_empty(new_capacity, *self._values.shape[1:])
            grown[:capacity] = self._values
            self._values = grown
        free = list(range(used, used + max(0, n_new)))
        for key in list(self._slots):
            if len(free) >= n:
                break
            if key not in protect:
                free.append(self._slots.pop(key))
        return torch.tensor(free, dtype=torch.int64)
