"""The cue registry: every cue the Learning-Vector layer fuses, declared once.

A cue is a source of a nest direction with a familiarity (spec sections 3-4). Each declares:

- ``name`` (``'odour'``), the weight's ``symbol`` (``'alpha'``: the walk-table column is
  ``alpha_odour``), a figure ``label`` and ``colour`` (Okabe-Ito, colour-blind safe);
- ``sense(ctx) -> (familiarity (B,), direction_rad (B,))``: what its brain module reports for the
  agents of a :class:`CueContext` (the lateral horn's odour field, the mushroom body's probed
  novelty, the path integrator's home vector);
- ``weight(familiarity, lv) -> (B,)``: its weight rule (the raw alpha, beta, gamma). A
  ``fallback`` cue (PI) instead takes what the others leave, ``max(rule - sum of the others, 0)``,
  and the whole weight (1) in the homing phase;
- ``offset(inputs, column, lv, state) -> (B,)``: its offset map, familiarity to ``[0, pi]``.

``lv`` is the :class:`~neuroant.brain.learning_vector.LearningVector` layer, which holds the
constants (``scale_o``, ``weight_v_gain``, ...). A config names the cues it fuses
(``learning_vector.cues``, default ``['odour', 'pi', 'vision']``) in the order of the stacked
``(B, C)`` familiarities and directions. **A new cue** is one brain module and one
:func:`register` call; the walks, records, measures and figures read the names from there.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Callable

import torch

from neuroant.errors import NeuroantError

if TYPE_CHECKING:  # for annotations only: learning_vector imports this module
    from neuroant.brain.learning_vector import LearningVector, LVInputs, LVState


class CueError(NeuroantError, ValueError):
    """An unknown or malformed cue; the message names it."""


@dataclass(frozen=True)
class CueContext:
    """What a cue's ``sense`` may read for ``B`` agents, all batch-first.

    ``xy_m (B, 2)``, ``heading_rad (B,)``, ``sigma_m (B,)`` (the walk's odour plume width), the
    ``brain`` (``lh``, ``pi``, ``mb``), and what :func:`neuroant.sim.sense.sense` computed once for
    the cues that share it: ``visual`` ``(familiarity (B,), direction_rad (B,))`` from the one
    render, ``pi`` ``(direction_rad (B,), distance_m (B,))`` from one decode. ``odour_surrogate``:
    the lateral horn's straight-through gradient (fitting).
    """

    xy_m: torch.Tensor
    heading_rad: torch.Tensor
    sigma_m: torch.Tensor
    brain: Any
    visual: tuple[torch.Tensor, torch.Tensor]
    pi: tuple[torch.Tensor, torch.Tensor]
    odour_surrogate: bool = False


@dataclass(frozen=True)
class Cue:
    """One cue of the Learning-Vector layer (module docstring)."""

    name: str
    symbol: str
    label: str
    colour: str
    sense: Callable[[CueContext], tuple[torch.Tensor, torch.Tensor]]
    weight: Callable[[torch.Tensor, "LearningVector"], torch.Tensor]
    offset: Callable[["LVInputs", int, "LearningVector", "LVState"], torch.Tensor]
    fallback: bool = False

    @property
    def column(self) -> str:
        """The walk-table column of its mean normalised weight, e.g. ``alpha_odour``."""
        return f"{self.symbol}_{self.name}"


_REGISTRY: dict[str, Cue] = {}


def register(cue: Cue, replace: bool = False) -> Cue:
    """Add ``cue`` to the registry (``replace``: overwrite a cue of the same name)."""
    if not isinstance(cue, Cue):
        raise CueError(f"register expects a Cue, got {type(cue).__name__}")
    if not cue.name.isidentifier():
        raise CueError(f"cue name {cue.name!r} must be an identifier")
    if cue.name in _REGISTRY and not replace:
        raise CueError(f"cue {cue.name!r} is already registered (pass replace=True to overwrite)")
    _REGISTRY[cue.name] = cue
    return cue


def unregister(name: str) -> None:
    """Remove a cue (the built-in ones cannot be removed)."""
    if name in _BUILT_IN:
        raise CueError(f"cue {name!r} is built in and cannot be removed")
    _REGISTRY.pop(name, None)


def get(name: str) -> Cue:
    """The registered cue ``name``."""
    try:
        return _REGISTRY[name]
    except KeyError:
        raise CueError(f"unknown cue {name!r}; registered: {', '.join(_REGISTRY)}") from None


def resolve(names) -> tuple[Cue, ...]:
    """The cues ``names`` in order; at most one fallback cue, no repeats."""
    names = list(names)
    if not names:
        raise CueError("at least one cue is needed")
    if len(set(names)) != len(names):
        raise CueError(f"cues repeat a name: {names}")
    cues = tuple(get(n) for n in names)
    if sum(c.fallback for c in cues) > 1:
        raise CueError(f"at most one fallback cue, got {[c.name for c in cues if c.fallback]}")
    return cues


def registered() -> tuple[str, ...]:
    """The names of every registered cue."""
    return tuple(_REGISTRY)


# ---------------------------------------------------------------------------------- built-in cues
# Their arithmetic is the spec's (section 4), written in the order the layer always used, so a
# walk is the same bit for bit whether the layer fuses three hard-coded cues or these.


def _odour_sense(ctx: CueContext) -> tuple[torch.Tensor, torch.Tensor]:
    out = ctx.brain.lh(ctx.xy_m, ctx.sigma_m, surrogate=ctx.odour_surrogate, check=False)
    return out.familiarity, out.direction_rad


def _pi_sense(ctx: CueContext) -> tuple[torch.Tensor, torch.Tensor]:
    # PI has no familiarity: its weight is the fallback, its offset reads the distance
    direction, _ = ctx.pi
    return torch.zeros_like(direction), direction


def _vision_sense(ctx: CueContext) -> tuple[torch.Tensor, torch.Tensor]:
    return ctx.visual


def _offset_odour(x: "LVInputs", i: int, lv: "LearningVector", state: "LVState") -> torch.Tensor:
    return lv.scale_o * x.familiarity[:, i]


def _offset_pi(x: "LVInputs", i: int, lv: "LearningVector", state: "LVState") -> torch.Tensor:
    from neuroant.brain.learning_vector import offset_pi

    return offset_pi(x.r_pi_m, x.d_k_m, lv.scale_pi, lv.pi_slope, lv.tau)


def _offset_vision(x: "LVInputs", i: int, lv: "LearningVector", state: "LVState") -> torch.Tensor:
    from neuroant.brain.learning_vector import offset_visual

    return offset_visual(x.r_mbon, state.window, lv.scale_v, lv.window_k, lv.tau)


ODOUR = Cue("odour", "alpha", "odour (α′)", "#e69f00", _odour_sense,
            lambda f, lv: lv.weight_o_gain * f, _offset_odour)  # fmt: skip
PATH_INTEGRATION = Cue("pi", "beta", "PI (β′)", "#56b4e9", _pi_sense,
                       lambda f, lv: lv.weight_pi_base, _offset_pi, fallback=True)  # fmt: skip
VISION = Cue("vision", "gamma", "vision (γ′)", "#009e73", _vision_sense,
             lambda f, lv: lv.weight_v_gain * f, _offset_vision)  # fmt: skip
_BUILT_IN = ("odour", "pi", "vision")
for _cue in (ODOUR, PATH_INTEGRATION, VISION):
    register(_cue)
DEFAULT_CUES = _BUILT_IN
