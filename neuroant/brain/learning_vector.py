"""The Learning-Vector layer (spec section 4): cue weights, Homing Vector, offset, Learning Vector.

Per agent (all ``(B,)``), with olfaction O, path integration PI and vision V:

- weights ``alpha = weight_o_gain F_O``, ``gamma = weight_v_gain F_V``,
  ``beta = max(weight_pi_base - alpha - gamma, 0)``; in the **homing phase** ``beta = 1`` and the
  offset is off (``A_c = 0``), while ``alpha`` and ``gamma`` keep their values (the spec names only
  beta and A_c), so the homing direction still fuses all three cues (``homing_weight='rule'``:
  beta keeps its rule in the homing phase too, and only the offset switches off);
- Homing Vector ``H = alpha u(theta_O) + beta u(theta_PI) + gamma u(theta_V)``, ``u(a) = (cos a,
  sin a)``, un-normalised weights; ``theta_H = atan2(H)``;
- offsets: ``L_O = scale_o F_O``; ``L_PI = max(scale_pi - scale_pi pi_slope r / D_k, 0)``;
  ``L_V = scale_v`` if ``r_mbon <= m - k s``, 0 if ``r_mbon >= m + k s``, linear in between, with
  ``m``, ``s`` the mean and *population* standard deviation (ddof = 0) of the sliding window of the
  last ``W`` r_mbon values (current one included); when the ramp has zero width (``k s == 0``) it is
  a step: ``scale_v`` below ``m``, 0 above, ``scale_v / 2`` at ``m``;
- ``L = A_c min(alpha' L_O + beta' L_PI + gamma' L_V, cap)`` with the weights normalised to sum 1
  (all 0 when they sum to 0); Learning Vector = ``H`` rotated by ``rotation_sign L``,
  ``theta_LV = theta_H + rotation_sign L`` (wrapped to ``(-pi, pi]``).

Fusion (``config.fusion``): ``'vector_sum'`` as above, or ``'ring_attractor'``: the cues enter the
CX ring (:class:`~neuroant.brain.central_complex.RingAttractor`) as bumps at theta_O, theta_PI,
theta_V with amplitudes alpha, beta, gamma; ``theta_H`` is the unshifted bump's angle and
``homing_vector`` its population vector (length in unit-cue bumps), ``theta_LV`` the angle of the
bump shifted by ``rotation_sign L`` through the ring's phase-shifted input. Offsets and weights are
the same in both.

Smoothing (``config.smooth_temperature`` = tau > 0, for fitting): ``max(x, 0) -> tau softplus(x /
tau)`` on the dimensionless ramps (beta, ``L_PI / scale_pi``), ``clamp(x, 0, 1) -> tau (softplus(x
/ tau) - softplus((x - 1) / tau))`` on L_V's ramp fraction, and ``min(x, cap) -> cap - tau
softplus((cap - x) / tau)`` in radians. With tau = 0 the maps are the paper's hard ones; gradients
still flow wherever they are not flat (``torch.clamp`` passes them inside its range).

The layer's constants are ``cap`` and those its cues declare (:mod:`neuroant.brain.cues`; the
built-in cues, registered here next to their offset maps, declare the paper's: odour ``scale_o``,
``weight_o_gain``; PI ``scale_pi``, ``pi_slope``, ``weight_pi_base``; vision ``scale_v``,
``window_k``, ``window_init_mean``, ``weight_v_gain``). Every constant named in ``config.fitted``
is an ``nn.Parameter``, the others are buffers; ``rotation_sign`` is a buffer, the window size an int.
A constant is one value for every agent (0-d) or, after :meth:`LearningVector.with_agent_constants`,
one per agent ``(B,)`` (a batch of populations at different constants: the inference's simulator);
every map above is elementwise in it.
"""

from __future__ import annotations

import copy
import math
from typing import NamedTuple

import torch
import torch.nn.functional as F
from torch import nn

import neuroant.brain.cues as cue_registry
from neuroant.brain.central_complex import RingAttractor, configured, wrap_angle
from neuroant.brain.cues import Cue, CueContext
from neuroant.brain.lateral_horn import LateralHorn
from neuroant.config import ConfigError, LearningVectorConfig, RingAttractorConfig
from neuroant.errors import NeuroantError

#: The layer's own constant (the cues declare the others).
LAYER_CONSTANTS = ("cap",)


class LearningVectorError(NeuroantError, ValueError):
    """An input to the Learning-Vector layer has the wrong shape, dtype or value."""


class LVState(NamedTuple):
    """Visual offset map's sliding window: ``window (B, W)`` r_mbon values (oldest first), ``n_observed (B,)`` int64."""

    window: torch.Tensor
    n_observed: torch.Tensor


class LVInputs(NamedTuple):
    """One step's cues for ``B`` agents and the layer's ``C`` cues (in ``LearningVector.cues`` order).

    ``familiarity (B, C)`` and ``direction_rad (B, C)`` per cue; ``r_mbon`` (the view's novelty, for
    L_V's window), ``r_pi_m`` (the home vector's length) and ``d_k_m`` (the walk's D_k), all
    ``(B,)``; ``homing (B,)`` bool, the walk's homing phase (the fallback cue takes weight 1, the
    offset is off); ``cue_on (B, C)`` bool, False for a cue the agent cannot use (its weight is 0:
    the displaced agent's PI in the homing test); ``offset_on (B,)`` bool, False to switch the
    offset off outside the homing phase; ``direction_on (B, C)`` bool, False where a cue points
    nowhere this step (every visual probe equally novel, as in a world without objects): it
    adds no vector to H, while its weight still counts in the normalisation and the offset.
    Build them with :meth:`LearningVector.inputs`.
    """

    familiarity: torch.Tensor
    direction_rad: torch.Tensor
    r_mbon: torch.Tensor
    r_pi_m: torch.Tensor
    d_k_m: torch.Tensor
    homing: torch.Tensor
    cue_on: torch.Tensor
    offset_on: torch.Tensor
    direction_on: torch.Tensor


class LVOutput(NamedTuple):
    """The layer's read-out, ``(B,)`` unless noted.

    ``weights (B, C)`` the raw weights of the layer's cues (alpha, beta, gamma for odour, PI,
    vision); ``weights_norm (B, C)`` sum to 1; ``offset_rad`` is the combined L (0 in the homing
    phase); ``offsets_rad (B, C)`` the per-cue maps (computed in the homing phase too);
    ``offset_v_rad`` the visual map L_V (0 without a vision cue); ``homing_vector (B, 2)``;
    ``bump_activity`` the ring's activity for theta_H ``(B, N)`` with ring fusion, else None.
    """

    theta_h_rad: torch.Tensor
    theta_lv_rad: torch.Tensor
    weights: torch.Tensor
    weights_norm: torch.Tensor
    offset_rad: torch.Tensor
    offsets_rad: torch.Tensor
    offset_v_rad: torch.Tensor
    homing_vector: torch.Tensor
    bump_activity: torch.Tensor | None = None


# --------------------------------------------------------------------------------------------
# Pure functions
# --------------------------------------------------------------------------------------------


def _relu(x: torch.Tensor, tau: float) -> torch.Tensor:
    return torch.clamp_min(x, 0.0) if tau == 0 else tau * F.softplus(x / tau)


def _clamp01(x: torch.Tensor, tau: float) -> torch.Tensor:
    return torch.clamp(x, 0.0, 1.0) if tau == 0 else tau * (F.softplus(x / tau) - F.softplus((x - 1.0) / tau))


def _min_cap(x: torch.Tensor, cap: torch.Tensor, tau: float) -> torch.Tensor:
    return torch.minimum(x, cap) if tau == 0 else cap - tau * F.softplus((cap - x) / tau)


def _unit(angle_rad: torch.Tensor) -> torch.Tensor:
    return torch.stack([torch.cos(angle_rad), torch.sin(angle_rad)], dim=-1)


def window_stats(window: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Mean and population s.d. (ddof = 0) over the last axis; the s.d.'s gradient is 0 (not NaN) at s = 0."""
    m = window.mean(dim=-1)
    var = ((window - m[:, None]) ** 2).mean(dim=-1)
    pos = var > 0
    s = torch.where(pos, torch.sqrt(torch.where(pos, var, 1.0)), 0.0)
    return m, s


def push_window(state: LVState, r_mbon: torch.Tensor, mask: torch.Tensor | None = None) -> LVState:
    """Append ``r_mbon (B,)`` to each agent's window, dropping the oldest; masked agents unchanged."""
    rolled = torch.cat([state.window[:, 1:], r_mbon[:, None].to(state.window.dtype)], dim=1)
    n = state.n_observed + 1
    if mask is not None:
        rolled = torch.where(mask[:, None], rolled, state.window)
        n = torch.where(mask, n, state.n_observed)
    return LVState(window=rolled, n_observed=n)


def offset_visual(
    r_mbon: torch.Tensor, window: torch.Tensor, scale_v: torch.Tensor, window_k: torch.Tensor, tau: float = 0.0
) -> torch.Tensor:
    """``L_V (B,)``: ``scale_v`` at or below ``m - k s``, 0 at or above ``m + k s``, linear between."""
    m, s = window_stats(window)
    width = 2.0 * window_k * s
    pos = width > 0
    frac = torch.where(
        pos,
        0.5 + (m - r_mbon) / torch.where(pos, width, 1.0),
        0.5 + 0.5 * torch.sign(m - r_mbon),  # zero-width ramp: a step, 1/2 at m
    )
    return scale_v * _clamp01(frac, tau)


def offset_pi(
    r_pi_m: torch.Tensor, d_k_m: torch.Tensor, scale_pi: torch.Tensor, pi_slope: torch.Tensor, tau: float = 0.0
) -> torch.Tensor:
    """``L_PI (B,) = max(scale_pi - scale_pi pi_slope r / D_k, 0)``."""
    return scale_pi * _relu(1.0 - pi_slope * r_pi_m / d_k_m, tau)


def cue_weights(
    familiarity: torch.Tensor,
    cues,
    lv,
    homing: torch.Tensor,
    cue_on: torch.Tensor,
    tau: float = 0.0,
    homing_weight: str = "one",
) -> tuple[torch.Tensor, torch.Tensor]:
    """Raw weights ``(B, C)`` by each cue's rule, and the normalised ones.

    The fallback cue (PI) gets ``max(rule - sum of the others, 0)`` (the others subtracted in cue
    order), and in the homing phase 1 (``homing_weight='one'``, the spec) or its rule still
    (``'rule'``); cues with ``cue_on (B, C)`` False weigh 0.
    """
    raw = [None if c.fallback else c.weight(familiarity[:, i], lv) for i, c in enumerate(cues)]
    for i, c in enumerate(cues):
        if c.fallback:
            rest = c.weight(familiarity[:, i], lv)
            for w in raw:
                if w is not None:
                    rest = rest - w
            w_fb = _relu(rest, tau)
            raw[i] = torch.where(homing, 1.0, w_fb) if homing_weight == "one" else w_fb
    w = torch.stack([torch.as_tensor(v, dtype=familiarity.dtype).expand(familiarity.shape[0]) for v in raw], dim=-1)
    w = torch.where(cue_on, w, 0.0)
    total = w.sum(dim=-1, keepdim=True)
    pos = total > 0
    w_norm = torch.where(pos, w / torch.where(pos, total, 1.0), 0.0)
    return w, w_norm


def combined_offset(
    w_norm: torch.Tensor, offsets: torch.Tensor, off: torch.Tensor, cap: torch.Tensor, tau: float = 0.0
) -> torch.Tensor:
    """``L = A_c min(sum w' L_cue, cap)``, ``A_c = 0`` where ``off (B,)`` (the homing phase, or the
    offset switched off); ``offsets (B, C)`` the per-cue maps."""
    L = _min_cap((w_norm * offsets).sum(dim=-1), cap, tau)
    return torch.where(off, 0.0, L)


def visual_direction(
    r_mbon_probes: torch.Tensor, probe_angles_rad: torch.Tensor, temperature: float = 0.0
) -> torch.Tensor:
    """theta_V ``(B,)``: the probe direction with the lowest novelty.

    ``r_mbon_probes (B, P)``; ``probe_angles_rad (B, P)`` or ``(P,)``. ``temperature == 0``: argmin
    (the first probe on ties); ``> 0`` (r_mbon units): circular mean of the directions weighted by
    ``softmax(-r_mbon / temperature)``, a differentiable soft-argmin.
    """
    if not isinstance(r_mbon_probes, torch.Tensor) or r_mbon_probes.dim() != 2:
        got = tuple(r_mbon_probes.shape) if isinstance(r_mbon_probes, torch.Tensor) else type(r_mbon_probes).__name__
        raise LearningVectorError(f"r_mbon_probes must be a (B, P) tensor, got {got}")
    B, P = r_mbon_probes.shape
    if not isinstance(probe_angles_rad, torch.Tensor) or tuple(probe_angles_rad.shape) not in ((P,), (B, P)):
        raise LearningVectorError(
            f"probe_angles_rad must have shape ({P},) or ({B}, {P}), got {tuple(getattr(probe_angles_rad, 'shape', ()))}"
        )
    if temperature < 0:
        raise LearningVectorError(f"temperature must be >= 0, got {temperature}")
    angles = probe_angles_rad.expand(B, P)
    if temperature == 0:
        return angles.gather(1, r_mbon_probes.argmin(dim=1, keepdim=True))[:, 0]
    w = torch.softmax(-r_mbon_probes / temperature, dim=1)
    return torch.atan2((w * torch.sin(angles)).sum(1), (w * torch.cos(angles)).sum(1))


def probe_angles(n: int, heading_rad: torch.Tensor | None = None, dtype: torch.dtype | None = None) -> torch.Tensor:
    """Probe directions ``2 pi j / n``.

    ``(n,)`` allocentric (0, 60, ... deg for n = 6), or ``(B, n)`` relative to ``heading_rad (B,)``.
    """
    if n < 1:
        raise LearningVectorError(f"n must be >= 1, got {n}")
    if heading_rad is not None:
        dtype = heading_rad.dtype if dtype is None else dtype
    a = torch.arange(n, dtype=dtype or torch.get_default_dtype()) * (2.0 * math.pi / n)
    if heading_rad is None:
        return a
    if heading_rad.dim() != 1:
        raise LearningVectorError(f"heading_rad must be (B,), got {tuple(heading_rad.shape)}")
    return heading_rad[:, None] + a.to(heading_rad.device)[None, :]


# --------------------------------------------------------------------------------------------
# Module
# --------------------------------------------------------------------------------------------


class LearningVector(nn.Module):
    """Cue fusion into the Homing and Learning Vectors (spec section 4); see the module docstring.

    ``LearningVector(config=None, ring_config=None, **overrides)``: overrides are
    :class:`LearningVectorConfig` fields. ``ring_config`` is used with ``fusion='ring_attractor'``
    (``self.ring``; ``None`` for the vector sum).
    """

    # Buffers (or parameters), declared for the type checker (nn.Module's attribute lookup is
    # untyped): the layer's, and the built-in cues' constants (present when their cue is fused).
    cap: torch.Tensor
    rotation_sign: torch.Tensor
    scale_o: torch.Tensor
    weight_o_gain: torch.Tensor
    scale_pi: torch.Tensor
    pi_slope: torch.Tensor
    weight_pi_base: torch.Tensor
    scale_v: torch.Tensor
    window_k: torch.Tensor
    window_init_mean: torch.Tensor
    weight_v_gain: torch.Tensor

    def __init__(
        self, config: LearningVectorConfig | None = None, ring_config: RingAttractorConfig | None = None, **overrides
    ) -> None:
        super().__init__()
        cfg = configured(LearningVectorConfig, config, overrides)
        self.config = cfg
        self.window = int(cfg.window)
        self.tau = float(cfg.smooth_temperature)
        if self.tau < 0:
            raise LearningVectorError(f"smooth_temperature must be >= 0, got {self.tau}")
        try:
            self.cues = cue_registry.resolve(cfg.cues)
        except cue_registry.CueError as e:
            raise cue_registry.CueError(f"learning_vector.cues: {e}") from None
        self.cue_settings = tuple(c.configure(cfg.cue_settings.get(c.name)) for c in self.cues)
        unused = sorted(set(cfg.cue_settings) - {c.name for c in self.cues})
        if unused:
            raise ConfigError(f"learning_vector.cue_settings.{unused[0]}: not a cue fused here ({list(cfg.cues)})")
        self.constant_names = constant_names(self.cues)
        unknown = [n for n in cfg.fitted if n not in self.constant_names]
        if unknown:
            raise ConfigError(
                f"learning_vector.fitted: {unknown[0]!r} is not a fittable Learning-Vector constant of "
                f"the cues {list(cfg.cues)}; choose from {list(self.constant_names)}"
            )
        fitted = set(cfg.fitted)
        # constants held in float64 (the config's values exactly); arithmetic follows the inputs' dtype
        for name in self.constant_names:
            value = torch.tensor(float(constant_value(cfg, self.cues, self.cue_settings, name)), dtype=torch.float64)
            if name in fitted:
                self.register_parameter(name, nn.Parameter(value))
            else:
                self.register_buffer(name, value)
        self.register_buffer("rotation_sign", torch.tensor(float(cfg.rotation_sign), dtype=torch.float64))
        self.ring = RingAttractor(ring_config) if cfg.fusion == "ring_attractor" else None
        visual = [i for i, c in enumerate(self.cues) if c.visual]
        self.visual_index = visual[0] if visual else None
        self.cue_names = tuple(c.name for c in self.cues)

    def with_agent_constants(self, values: dict[str, torch.Tensor]) -> LearningVector:
        """A copy of the layer whose constants ``values`` (name -> ``(B,)``) hold one value per agent.

        The copy shares the cues and the ring; its constants are float64 buffers (no gradient: a
        batch of populations, not a fit). The batch's agents must number ``B`` where it is used.
        """
        out = copy.copy(self)
        out._buffers, out._parameters = dict(self._buffers), dict(self._parameters)
        sizes = set()
        for name, v in values.items():
            if name not in self.constant_names:
                raise LearningVectorError(
                    f"with_agent_constants: {name!r} is not a constant of this layer ({list(self.constant_names)})"
                )
            v = torch.as_tensor(v, dtype=torch.float64).detach()
            if v.dim() != 1:
                raise LearningVectorError(f"with_agent_constants: {name} must be (B,), got {tuple(v.shape)}")
            sizes.add(v.shape[0])
            out._parameters.pop(name, None)
            out._buffers[name] = v
        if len(sizes) > 1:
            raise LearningVectorError(f"with_agent_constants: the constants have different batch sizes {sorted(sizes)}")
        return out

    def inputs(
        self,
        cues: dict,
        r_mbon: torch.Tensor,
        r_pi_m: torch.Tensor,
        d_k_m: torch.Tensor,
        homing: torch.Tensor,
        cue_on: torch.Tensor | None = None,
        offset_on: torch.Tensor | None = None,
        direction_on: torch.Tensor | None = None,
    ) -> LVInputs:
        """:class:`LVInputs` from ``cues``: name -> ``(familiarity (B,), direction_rad (B,))``, stacked
        in the layer's cue order (every cue of the layer must be given)."""
        missing = [n for n in self.cue_names if n not in cues]
        if missing:
            raise LearningVectorError(f"inputs: no value for cue(s) {missing} (the layer fuses {list(self.cue_names)})")
        B = homing.shape[0]
        fam = torch.stack([torch.as_tensor(cues[n][0], dtype=r_mbon.dtype).expand(B) for n in self.cue_names], dim=-1)
        ang = torch.stack([torch.as_tensor(cues[n][1], dtype=r_mbon.dtype).expand(B) for n in self.cue_names], dim=-1)
        on = torch.ones(B, len(self.cues), dtype=torch.bool) if cue_on is None else cue_on
        off_on = torch.ones(B, dtype=torch.bool) if offset_on is None else offset_on
        dir_on = torch.ones(B, len(self.cues), dtype=torch.bool) if direction_on is None else direction_on
        return LVInputs(fam, ang, r_mbon, r_pi_m, d_k_m, homing, on, off_on, dir_on)

    # ---- state ------------------------------------------------------------------------------
    def init_state(self, batch: int, dtype: torch.dtype | None = None, device=None) -> LVState:
        """A fresh window per walk: every slot ``window_init_mean`` (mean 400, spread 0); float64 unless ``dtype``."""
        if batch < 1:
            raise LearningVectorError(f"batch must be >= 1, got {batch}")
        init = self.window_init_mean
        init = init.to(dtype=dtype or init.dtype, device=device or init.device)
        return LVState(
            window=init.reshape(-1, 1).expand(batch, self.window).clone(),  # 0-d or per agent (B,)
            n_observed=torch.zeros(batch, dtype=torch.int64, device=init.device),
        )

    def observe(
        self, state: LVState, r_mbon: torch.Tensor, mask: torch.Tensor | None = None, check: bool = True
    ) -> LVState:
        """Push this step's ``r_mbon (B,)`` into the window (agents where ``mask (B,)`` is True);
        ``check=False`` skips the shape checks (the walk engine's hot loop)."""
        if not check:
            return push_window(state, r_mbon, mask)
        if state.window.dim() != 2 or state.window.shape[1] != self.window:
            raise LearningVectorError(f"state.window must be (B, {self.window}), got {tuple(state.window.shape)}")
        B = state.window.shape[0]
        if not isinstance(r_mbon, torch.Tensor) or tuple(r_mbon.shape) != (B,):
            raise LearningVectorError(f"r_mbon must be a ({B},) tensor, got {tuple(getattr(r_mbon, 'shape', ()))}")
        bad_mask = not isinstance(mask, torch.Tensor) or mask.dtype != torch.bool or tuple(mask.shape) != (B,)
        if mask is not None and bad_mask:
            raise LearningVectorError(f"mask must be a bool ({B},) tensor")
        return push_window(state, r_mbon, mask)

    # ---- forward ----------------------------------------------------------------------------
    def _check(self, state: LVState, x: LVInputs) -> None:
        if not isinstance(x, LVInputs):
            raise LearningVectorError(f"inputs must be LVInputs, got {type(x).__name__}")
        B, C = state.window.shape[0], len(self.cues)
        for name, v in x._asdict().items():
            shape = (B, C) if name in ("familiarity", "direction_rad", "cue_on", "direction_on") else (B,)
            if not isinstance(v, torch.Tensor) or tuple(v.shape) != shape:
                raise LearningVectorError(
                    f"inputs.{name} must be a {shape} tensor, got {tuple(getattr(v, 'shape', ()))}"
                )
            if name in ("homing", "cue_on", "offset_on", "direction_on"):
                if v.dtype != torch.bool:
                    raise LearningVectorError(f"inputs.{name} must be bool, got {v.dtype}")
            elif not v.is_floating_point():
                raise LearningVectorError(f"inputs.{name} must be floating point, got {v.dtype}")
        if bool((x.d_k_m <= 0).any()):
            raise LearningVectorError("inputs.d_k_m must be > 0")

    def forward(self, state: LVState, inputs: LVInputs, check: bool = True) -> LVOutput:
        """Weights, Homing Vector, offsets and Learning Vector for one step of ``B`` agents.

        ``check=False`` skips the input checks (the walk engine's hot loop, whose inputs are
        built by :mod:`neuroant.sim.sense`).
        """
        if check:
            self._check(state, inputs)
        x, tau = inputs, self.tau
        w, w_norm = cue_weights(x.familiarity, self.cues, self, x.homing, x.cue_on, tau, self.config.homing_weight)
        offsets = torch.stack([c.offset(x, i, self, state) for i, c in enumerate(self.cues)], dim=-1)
        L = combined_offset(w_norm, offsets, x.homing | ~x.offset_on, self.cap, tau)
        shift = self.rotation_sign * L
        angles = x.direction_rad
        bump = None
        w_dir = torch.where(x.direction_on, w, 0.0)  # a cue pointing nowhere adds no vector
        if self.ring is None:
            H = (w_dir[..., None] * _unit(angles)).sum(dim=-2)
            theta_h = torch.atan2(H[:, 1], H[:, 0])
            theta_lv = wrap_angle(theta_h + shift)
        else:
            B = w.shape[0]
            out = self.ring(
                torch.cat([angles, angles]), torch.cat([w_dir, w_dir]), torch.cat([torch.zeros_like(shift), shift])
            )
            theta_h, theta_lv = out.angle_rad[:B], out.angle_rad[B:]
            H = out.length[:B, None] * _unit(theta_h)
            bump = out.activity[:B]
        v = self.visual_index
        return LVOutput(
            theta_h_rad=theta_h,
            theta_lv_rad=theta_lv,
            weights=w,
            weights_norm=w_norm,
            offset_rad=L,
            offsets_rad=offsets,
            offset_v_rad=offsets[:, v] if v is not None else torch.zeros_like(L),
            homing_vector=H,
            bump_activity=bump,
        )


def constant_names(cues) -> tuple[str, ...]:
    """The layer's constants for ``cues``: ``cap``, then each cue's declared ones, in cue order."""
    return LAYER_CONSTANTS + tuple(k for c in cues for k in c.constants)


def constant_value(config: LearningVectorConfig, cues, settings, name: str) -> float:
    """A constant's value: the declaring cue's setting of that name, else the config's field."""
    for c, s in zip(cues, settings):
        if name in c.constants and name in s:
            return float(s[name])
    return float(getattr(config, name))


# --------------------------------------------------------------------------------------------
# The built-in cues (the spec's, section 4), next to their offset maps
# --------------------------------------------------------------------------------------------
# Their arithmetic is written in the order the layer always used, so a walk is the same bit for
# bit whether the layer fuses three hard-coded cues or these.


def _odour_sense(ctx: CueContext) -> tuple[torch.Tensor, torch.Tensor]:
    out = ctx.brain.modules["lh"](ctx.xy_m, ctx.sigma_m, surrogate=ctx.odour_surrogate, check=False)
    return out.familiarity, out.direction_rad


def _pi_sense(ctx: CueContext) -> tuple[torch.Tensor, torch.Tensor]:
    # PI has no familiarity: its weight is the fallback, its offset reads the distance
    direction, _ = ctx.pi
    return torch.zeros_like(direction), direction


def _vision_sense(ctx: CueContext) -> tuple[torch.Tensor, torch.Tensor]:
    return ctx.visual


def _offset_odour(x: LVInputs, i: int, lv: LearningVector, state: LVState) -> torch.Tensor:
    return lv.scale_o * x.familiarity[:, i]


def _offset_pi(x: LVInputs, i: int, lv: LearningVector, state: LVState) -> torch.Tensor:
    return offset_pi(x.r_pi_m, x.d_k_m, lv.scale_pi, lv.pi_slope, lv.tau)


def _offset_vision(x: LVInputs, i: int, lv: LearningVector, state: LVState) -> torch.Tensor:
    return offset_visual(x.r_mbon, state.window, lv.scale_v, lv.window_k, lv.tau)


def _lateral_horn(config) -> LateralHorn:
    return LateralHorn(config=config.lateral_horn)


ODOUR = Cue(
    "odour",
    "alpha",
    "odour (α′)",
    "#e69f00",
    _odour_sense,
    lambda f, lv: lv.weight_o_gain * f,
    _offset_odour,
    modules={"lh": _lateral_horn},
    constants=("scale_o", "weight_o_gain"),
)
PATH_INTEGRATION = Cue(
    "pi",
    "beta",
    "PI (β′)",
    "#56b4e9",
    _pi_sense,
    lambda f, lv: lv.weight_pi_base,
    _offset_pi,
    fallback=True,
    constants=("scale_pi", "pi_slope", "weight_pi_base"),
    uses_home_vector=True,
)
VISION = Cue(
    "vision",
    "gamma",
    "vision (γ′)",
    "#009e73",
    _vision_sense,
    lambda f, lv: lv.weight_v_gain * f,
    _offset_vision,
    constants=("scale_v", "window_k", "window_init_mean", "weight_v_gain"),
    visual=True,
)
BUILT_IN_CUES = (ODOUR, PATH_INTEGRATION, VISION)
for _cue in BUILT_IN_CUES:
    if _cue.name not in cue_registry.registered():  # a module reload keeps the first registration
        cue_registry.register(_cue, built_in=True)
