"""A differentiable rollout of the learning walks, for fitting (the walk of :mod:`neuroant.sim.walks`).

:func:`rollout` runs the same walk, step for step, as :func:`~neuroant.sim.walks.run_learning_walks`
(the same pirouettes, random steps, probes, end rules and counter-based random streams), and keeps
the autograd graph from the fitted values to the positions ``xy_m``. Its forward pass *is* the
model: every hard switch stays hard in the forward pass, and a surrogate supplies its gradient
(straight-through, ``hard + (soft - soft.detach())``). With ``noise='von_mises'`` and the
gradient options off it reproduces ``run_learning_walks`` (tests). What carries a gradient, and how:

- **Fitted values**: the per-walk ``D_k, kappa_k, sigma_k, p_k, rho_k`` (:class:`WalkValues`,
  tensors that may require grad) and any Learning-Vector constant (``lv_constants``: tensors that
  replace the layer's buffers for the rollout).
- **Heading noise** (``noise``): ``'wrapped_normal'`` (default) is reparameterised,
  ``delta = sigma(kappa) z`` with ``sigma^2 = -2 ln(I1(kappa)/I0(kappa))`` (the von Mises'
  circular variance, :func:`~neuroant.sim.random.wrapped_normal_sigma`) and ``z`` a standard
  normal from the agent's counter-based stream: common random numbers, so a seed fixes ``z`` and
  the walk is a deterministic, differentiable function of kappa. ``'von_mises'`` uses the exact
  draws of ``walks.py`` (kappa then has no gradient and may not be fitted).
- **Random-step choice** ``[u < p_k]`` (``u`` fixed per seed): hard forward; gradient of the
  relaxed Bernoulli ``sigmoid((logit p - logit u) / random_temperature)`` (straight-through
  Concrete); the heading then moves by ``dc * wrap(h_random - h_LV)``. ``random_temperature = 0``:
  no gradient for p_k. (A score-function estimator was rejected: a walk has hundreds of such
  choices, and its variance grows with their number.)
- **Homing-phase onset** ``t > N (1 - rho_k)``: hard forward; gradient of the one-step ramp
  ``clamp(t - N (1 - rho) + 1/2, 0, 1)``, i.e. the step nearest the onset is blended between
  exploring and homing (``homing_ramp``). This needs the Learning-Vector layer evaluated both ways.
- **Visual familiarity** (``vision_gradient``): ``'none'`` (default) evaluates the MB without a
  graph, so r_mbon, F_V, L_V's window and theta_V enter as constants of the rollout (their values
  are exact; the gradient misses how moving changes what the agent sees); ``'surrogate'`` passes
  gradients through the eye (the amplitude grid is differentiable in xy) and the KC threshold
  surrogate (``mushroom_body.surrogate_temperature > 0``), and theta_V through a soft-argmin over
  the probes (``visual_temperature``, r_mbon units; ``visual_mode='straight_through'`` keeps the
  argmin forward, ``'soft'`` uses the soft direction forward too). What the MB *learns* at
  pirouettes never carries a gradient (hard spikes, learnt in place).
- **Odour direction**: the ``'sampling'`` argmax (36 probes) gets the gradient of the
  ``'soft_argmax'`` direction (``odour_surrogate``); F_O is smooth anyway.
- **Offset maps**: hard by default; ``learning_vector.smooth_temperature > 0`` smooths their
  clips (a slightly different forward, chosen by the config).
- **The walk's end** enters through a *fixed mask*: the end rules (at the nest once fewer than
  ``end_fraction`` of the planned steps remain; the step cap) are evaluated on the forward values,
  the agent stops there, and its later positions repeat the final one. The end time carries no
  gradient; every position up to it does. The schedule (planned steps, pirouette interval) is
  likewise discrete: the adaptive rule reads the previous walk's actual counts.

Agents are derived from their *global* index (:func:`build_population`): agent ``i``'s random key
and MB wiring depend only on ``(seed, i)``, so any split of a population across processes
(data-parallel fitting) gives the same agents.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
from dataclasses import dataclass
from typing import Callable, NamedTuple

import torch

from neuroant.brain import LateralHorn, LearningVector, MushroomBody, PathIntegrator
from neuroant.brain import lateral_horn as lh_fn
from neuroant.brain.learning_vector import LVInputs, probe_angles, visual_direction
from neuroant.config import FITTABLE_LV, ModelConfig
from neuroant.errors import NeuroantError
from neuroant.sim import random as rng
from neuroant.sim.records import (
    STEP_DONE,
    STEP_LV,
    STEP_PIROUETTE,
    STEP_RANDOM,
    STEP_START,
    WalkRecord,
)
from neuroant.sim.schedule import is_pirouette, planned_schedule
from neuroant.sim.walks import Brain, _empty_records, _start

# random streams within one step: the same as walks.py, so the draws agree
_S_START, _S_RANDOM, _S_VM, _S_PI = 0, 1, 2, 3
# stream of the per-agent keys derived from (seed, global agent index)
_S_POPULATION = 255

NOISES = ("wrapped_normal", "von_mises")
VISION_GRADIENTS = ("none", "surrogate")
VISUAL_MODES = ("straight_through", "soft")


class RolloutError(NeuroantError, ValueError):
    """An input to the differentiable rollout is inconsistent; the message names it."""


@dataclass(frozen=True)
class RolloutOptions:
    """How gradients pass the walk's discrete steps (module docstring)."""

    noise: str = "wrapped_normal"
    vision_gradient: str = "none"
    visual_temperature: float = 2.0
    visual_mode: str = "straight_through"
    random_temperature: float = 0.5
    homing_ramp: bool = True
    odour_surrogate: bool = True

    def __post_init__(self) -> None:
        for name, choices in (("noise", NOISES), ("vision_gradient", VISION_GRADIENTS), ("visual_mode", VISUAL_MODES)):
            if getattr(self, name) not in choices:
                raise RolloutError(f"RolloutOptions.{name} = {getattr(self, name)!r} must be one of {list(choices)}")
        for name in ("visual_temperature", "random_temperature"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise RolloutError(f"RolloutOptions.{name} = {v!r} must be a finite number >= 0")

    @classmethod
    def from_dict(cls, data: dict) -> "RolloutOptions":
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise RolloutError(f"unknown rollout option {unknown[0]!r} (known: {', '.join(sorted(known))})")
        return cls(**data)


class WalkValues(NamedTuple):
    """The per-walk table as ``(K,)`` float64 tensors (entries may require grad), walk k at index k - 1."""

    max_distance_m: torch.Tensor
    kappa: torch.Tensor
    sigma_m: torch.Tensor
    p_random: torch.Tensor
    homing_fraction: torch.Tensor

    @classmethod
    def from_config(cls, config: ModelConfig, n_walks: int | None = None) -> "WalkValues":
        wc = config.walks
        K = wc.n_walks if n_walks is None else n_walks
        return cls(*(torch.tensor([wc.per_walk(name, k) for k in range(K)], dtype=torch.float64)
                     for name in cls._fields))


class DiffWalk(NamedTuple):
    """One walk of ``B`` agents: ``xy_m (T, B, 2)`` and ``heading_rad (T, B)`` with their graph,
    and the detached :class:`WalkRecord` (``record.xy_m`` equals ``xy_m``'s values)."""

    xy_m: torch.Tensor
    heading_rad: torch.Tensor
    record: WalkRecord


# --------------------------------------------------------------------------------------------
# Populations keyed by global agent index
# --------------------------------------------------------------------------------------------


def population_keys(seed: int, agent_index: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """``(keys, wiring_seeds)``, each ``(n,)`` int64, for agents ``agent_index (n,)`` of population ``seed``.

    A pure function of ``(seed, index)``: the same agent in any batch or process.
    """
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < (1 << 19):
        raise RolloutError(f"seed must be an int in [0, 2**19), got {seed!r}")
    if not isinstance(agent_index, torch.Tensor) or agent_index.dtype != torch.int64 or agent_index.dim() != 1:
        raise RolloutError("agent_index must be a 1-D int64 tensor")
    if bool((agent_index < 0).any()):
        raise RolloutError("agent_index must be >= 0")
    u = rng.uniform(agent_index, rng.counter(seed, 0, _S_POPULATION), 2)
    keys = torch.floor(u[:, 0] * (2**31 - 1)).to(torch.int64)
    wiring = torch.floor(u[:, 1] * (2**62)).to(torch.int64)
    return keys, wiring


def build_population(
    config: ModelConfig, seed: int, agent_index: torch.Tensor, mb_dtype: torch.dtype | None = None
) -> tuple[Brain, torch.Tensor]:
    """The brains and random keys of agents ``agent_index`` of population ``seed``.

    Each agent's MB wiring is drawn from its own generator (seeded by ``(seed, index)``), so
    a construction-time loop over the agents; the walks themselves are batched.
    """
    keys, wiring_seeds = population_keys(seed, agent_index)
    mbs = [
        MushroomBody(1, generator=torch.Generator().manual_seed(int(s)), config=config.mushroom_body, dtype=mb_dtype)
        for s in wiring_seeds.tolist()
    ]
    brain = Brain(
        mb=MushroomBody.concat(mbs),
        lh=LateralHorn(config=config.lateral_horn),
        pi=PathIntegrator(config=config.path_integration),
        lv=LearningVector(config=config.learning_vector, ring_config=config.ring_attractor),
    )
    return brain, keys


# --------------------------------------------------------------------------------------------
# Helpers
# --------------------------------------------------------------------------------------------


def _unit(angle: torch.Tensor) -> torch.Tensor:
    return torch.stack([torch.cos(angle), torch.sin(angle)], dim=-1)


def _wrap(angle: torch.Tensor) -> torch.Tensor:
    return torch.remainder(angle + math.pi, 2 * math.pi) - math.pi


def _wrap_smooth(angle: torch.Tensor) -> torch.Tensor:
    return torch.atan2(torch.sin(angle), torch.cos(angle))


def _straight_through(hard: torch.Tensor, soft: torch.Tensor) -> torch.Tensor:
    """``hard``'s value with ``soft``'s gradient (exactly ``hard`` in the forward pass)."""
    return hard + (soft - soft.detach())


def _choose(
    pick: torch.Tensor, pick_st: torch.Tensor | None, if_false: torch.Tensor, if_true: torch.Tensor
) -> torch.Tensor:
    """Angle ``if_true`` where ``pick`` else ``if_false``; with a straight-through ``pick_st`` the
    gradient of the blend ``if_false + s wrap(if_true - if_false)`` at the hard ``s``."""
    out = torch.where(pick, if_true, if_false)
    if pick_st is not None and pick_st.requires_grad:
        out = out + (pick_st - pick_st.detach()) * _wrap_smooth(if_true - if_false)
    return out


class _StepDraws:
    """The walk's per-step uniforms, drawn a block of steps at a time.

    The same numbers as ``rng.uniform(keys, rng.counter(walk, t, stream), n)`` step by step (the
    hash evaluated with the counter as a tensor), without the per-step call overhead.
    """

    _BLOCK = 128

    def __init__(self, keys: torch.Tensor, walk: int, streams: dict[str, tuple[int, int]], dtype=torch.float64):
        self.keys, self.walk, self.streams, self.dtype = keys, walk, streams, dtype
        self._k = rng._hash32(keys & rng._MASK32)
        self._blocks: dict[str, tuple[int, torch.Tensor]] = {}

    def _block(self, stream: int, n: int, t0: int) -> torch.Tensor:
        steps = torch.arange(t0, t0 + self._BLOCK, dtype=torch.int64)
        counter = ((self.walk * (1 << 20) + steps) << 8) | stream
        c = torch.arange(n, dtype=torch.int64)[None, :] + ((counter * 0x10000) & rng._MASK32)[:, None]
        c = rng._hash32((c ^ ((counter >> 16) * rng._GOLDEN)[:, None]) & rng._MASK32)  # (T, n)
        k = self._k[None, :, None]
        x = rng._hash32((k ^ c[:, None, :]) & rng._MASK32)
        x = rng._hash32((x + (k * 0x27D4EB2F & rng._MASK32)) & rng._MASK32)
        return (x.to(self.dtype) + 0.5) / 2.0**32  # (T, B, n)

    def uniform(self, name: str, t: int) -> torch.Tensor:
        """``(B, n)`` uniforms of stream ``name`` at step ``t``."""
        stream, n = self.streams[name]
        t0 = t - t % self._BLOCK
        cached = self._blocks.get(name)
        if cached is None or cached[0] != t0:
            cached = (t0, self._block(stream, n, t0))
            self._blocks[name] = cached
        return cached[1][t - t0]

    def normal(self, name: str, t: int) -> torch.Tensor:
        """``(B, n/2)`` standard normals by Box-Muller, as ``rng.normal``."""
        u = self.uniform(name, t)
        h = u.shape[1] // 2
        return torch.sqrt(-2.0 * torch.log(u[:, :h])) * torch.cos(2.0 * torch.pi * u[:, h:])


class _Odour:
    """The lateral horn's forward pass (F_O, theta_O) from its pure functions, for ``(B, 2)``
    positions and ``(B,)`` sigma, with the soft-argmax gradient on the sampling argmax."""

    def __init__(self, lh: LateralHorn, surrogate: bool, dtype=torch.float64) -> None:
        self.c, self.nest = lh.config, lh.nest_xy_m
        self.angles = lh_fn.probe_angles(self.c.n_probes, dtype)
        self.step = self.c.probe_distance_m * torch.stack([torch.cos(self.angles), torch.sin(self.angles)], dim=-1)
        self.surrogate = surrogate and self.c.direction == "sampling"

    def _log_c(self, xy: torch.Tensor, sigma) -> torch.Tensor:
        if self.c.field == "gaussian":
            return lh_fn.gaussian_log_concentration(xy, sigma, self.nest)
        return lh_fn.plume_log_concentration(xy, sigma, self.c.wind_direction_rad, self.c.wind_strength, self.nest)

    def __call__(self, xy: torch.Tensor, sigma: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        if self.c.field == "none":
            zero = torch.zeros(xy.shape[0], dtype=xy.dtype)
            return zero, zero
        c_here = torch.exp(self._log_c(xy, sigma))
        if self.c.direction == "exact":
            return c_here, lh_fn.exact_direction(xy, self.nest)
        log_c_p = self._log_c(xy[:, None, :] + self.step, sigma[:, None])
        if self.c.direction == "sampling":
            theta = lh_fn.sampling_direction(log_c_p, self.angles)
            if self.surrogate:
                soft = lh_fn.soft_argmax_direction(torch.exp(log_c_p), c_here, self.angles, self.c.soft_temperature)
                theta = _straight_through(theta, soft)
            return c_here, theta
        return c_here, lh_fn.soft_argmax_direction(torch.exp(log_c_p), c_here, self.angles, self.c.soft_temperature)


@contextlib.contextmanager
def lv_constants_swapped(lv, constants: dict[str, torch.Tensor] | None):
    """Temporarily replace the Learning-Vector layer's constants (buffers or parameters) by ``constants``."""
    if not constants:
        yield lv
        return
    saved = {}
    try:
        for name, value in constants.items():
            if name not in FITTABLE_LV:
                raise RolloutError(f"lv_constants: {name!r} is not a fittable constant "
                                   f"(choose from {list(FITTABLE_LV)})")
            if not isinstance(value, torch.Tensor) or value.dim() != 0:
                raise RolloutError(f"lv_constants[{name!r}] must be a 0-d tensor")
            store = lv._parameters if name in lv._parameters else lv._buffers
            saved[name] = (store, store[name])
            # a buffer slot accepts any tensor, so the value keeps its graph
            lv._parameters.pop(name, None)
            lv._buffers[name] = value.to(torch.float64)
        yield lv
    finally:
        for name, (store, old) in saved.items():
            lv._buffers.pop(name, None)
            store[name] = old


# --------------------------------------------------------------------------------------------
# One walk
# --------------------------------------------------------------------------------------------


def differentiable_walk(
    walk: int,
    brain: Brain,
    eye,
    config: ModelConfig,
    keys: torch.Tensor,
    planned: torch.Tensor,
    interval: torch.Tensor,
    values: WalkValues,
    options: RolloutOptions = RolloutOptions(),
    on_step: Callable[[int], None] | None = None,
) -> DiffWalk:
    """Walk ``walk`` (0-based) of ``B = keys.shape[0]`` agents with gradients (module docstring).

    ``eye`` has ``amplitudes(xy (..., 2)) -> (..., 81)``; the MB learns in place. The
    Learning-Vector constants are ``brain.lv``'s (swap them with :func:`lv_constants_swapped`).
    """
    wc = config.walks
    B = keys.shape[0]
    dt = torch.float64
    mb = brain.mb
    mb_dt = mb.w_kc2mbon.dtype
    lvc = config.learning_vector
    if options.vision_gradient == "surrogate" and config.mushroom_body.surrogate_temperature <= 0:
        raise RolloutError("vision_gradient='surrogate' needs mushroom_body.surrogate_temperature > 0")
    d_k = values.max_distance_m[walk].to(dt).expand(B)
    kappa = values.kappa[walk].to(dt)
    sigma = values.sigma_m[walk].to(dt).expand(B)
    p_random = values.p_random[walk].to(dt)
    rho = values.homing_fraction[walk].to(dt)
    if options.noise == "von_mises" and kappa.requires_grad:
        raise RolloutError("kappa cannot be fitted with noise='von_mises' (the exact draws are not reparameterised)")
    p_grad = p_random.requires_grad and options.random_temperature > 0
    rho_grad = rho.requires_grad and options.homing_ramp
    vision_grad = options.vision_gradient == "surrogate" and torch.is_grad_enabled()
    planned_f = planned.to(dt)
    fail_at = torch.ceil(wc.fail_factor * planned_f)
    t_max = int(fail_at.max())
    noise_sigma = rng.wrapped_normal_sigma(kappa.clamp_min(1e-6)) if options.noise == "wrapped_normal" else None
    logit_p = torch.logit(p_random.clamp(1e-9, 1 - 1e-9)) if p_grad else None
    odour = _Odour(brain.lh, options.odour_surrogate, dt)
    if bool((sigma <= 0).any()):
        raise RolloutError(f"walk {walk + 1}: odour sigma must be > 0, got {sigma[0].item()}")
    draws = _StepDraws(keys, walk, {"random": (_S_RANDOM, 1), "vm": (_S_VM, 2), "pi": (_S_PI, 4)}, dt)

    rec = _empty_records(t_max, B, dt, pose=False)  # poses are kept as lists (xs, hs) for autograd
    xy, heading, pi_state, lv_state = _start(walk, brain, wc, keys, dt)
    done = torch.zeros(B, dtype=torch.bool)
    success = torch.zeros(B, dtype=torch.bool)
    n_steps = torch.zeros(B, dtype=torch.int64)
    n_scans = torch.zeros(B, dtype=torch.int64)
    angles_v = probe_angles(lvc.visual_probes).to(dt)
    probe_step = lvc.visual_probe_distance_m * _unit(angles_v)[None]  # (1, P, 2), allocentric probes
    xs, hs = [xy], [heading]
    rec["step_kind"][0] = STEP_START
    rec["active"][0] = True
    rec["pi_xy_m"][0] = pi_state.home_xy_m.detach()

    for t in range(t_max):
        active = ~done
        n_active = int(active.sum())
        if n_active == 0:
            break
        idx = active.nonzero()[:, 0]
        remaining = planned - t

        # 1. the view at the agent (walking agents only, as walks.py)
        with torch.set_grad_enabled(vision_grad):
            src = xy if vision_grad else xy.detach()
            amp = eye.amplitudes(src[idx]).clamp_min(0.0).to(mb_dt)
            r_vpn = torch.zeros(B, config.mushroom_body.n_vpn, dtype=mb_dt).index_put((idx,), amp)
            r_mbon = mb.novelty(r_vpn).to(dt)
        lv_state = brain.lv.observe(lv_state, r_mbon, active)

        # 2. pirouettes learn (hard spikes, no gradient)
        pirouette = active & is_pirouette(planned, interval, t)
        if bool(pirouette.any()):
            mb.learn(r_vpn.detach(), pirouette)
        homing = remaining.to(dt) < rho.detach() * planned_f
        homing_st = None
        if rho_grad:
            ramp = (t - planned_f * (1.0 - rho) + 0.5).clamp(0.0, 1.0)
            homing_st = _straight_through(homing.to(dt), ramp)

        # 3. random or Learning-Vector step
        u_rand = draws.uniform("random", t)[:, 0]
        may_random = torch.ones_like(active) if wc.random_steps_in_homing else ~homing
        chose = u_rand < p_random.detach()
        random_step = active & ~pirouette & may_random & chose
        random_st = None
        if p_grad or (homing_st is not None and not wc.random_steps_in_homing):
            c = chose.to(dt)
            if p_grad:
                c = _straight_through(c, torch.sigmoid((logit_p - torch.logit(u_rand)) / options.random_temperature))
            allowed = torch.ones_like(c) if (wc.random_steps_in_homing or homing_st is None) else 1.0 - homing_st
            random_st = c * allowed * (active & ~pirouette).to(dt)
        lv_needed = active & ~random_step if random_st is None or not random_st.requires_grad else active
        if options.noise == "wrapped_normal":
            delta = noise_sigma * draws.normal("vm", t)[:, 0]
        else:
            delta = rng.von_mises(keys, rng.counter(walk, t, _S_VM), float(kappa), dtype=dt)

        # visual nest direction from the P_V probes
        theta_v = torch.zeros(B, dtype=dt)
        if bool(lv_needed.any()):
            li = lv_needed.nonzero()[:, 0]
            ang = angles_v[None, :] + (heading[li, None] if lvc.visual_probe_relative else 0.0)
            with torch.set_grad_enabled(vision_grad):
                src = xy if vision_grad else xy.detach()
                step_p = lvc.visual_probe_distance_m * _unit(ang) if lvc.visual_probe_relative else probe_step
                probes = src[li, None, :] + step_p
                amp_p = eye.amplitudes(probes).clamp_min(0.0).to(mb_dt)
                r_vpn_p = torch.zeros(B, ang.shape[1], config.mushroom_body.n_vpn, dtype=mb_dt).index_put((li,), amp_p)
                r_mbon_p = mb.novelty(r_vpn_p).to(dt)
                ang_all = torch.zeros(B, ang.shape[1], dtype=dt).index_put((li,), ang.expand(li.shape[0], -1).to(dt))
                # the forward value depends on the options only, never on whether gradients are on
                soft_forward = options.visual_mode == "soft" and options.visual_temperature > 0
                if soft_forward or (vision_grad and options.visual_temperature > 0):
                    soft = visual_direction(r_mbon_p, ang_all, options.visual_temperature).to(dt)
                if soft_forward:
                    theta_v = soft
                else:
                    theta_v = visual_direction(r_mbon_p.detach(), ang_all.detach()).to(dt)
                    if vision_grad and options.visual_temperature > 0:
                        theta_v = _straight_through(theta_v, soft)

        f_o, theta_o = odour(xy, sigma)
        theta_pi, r_pi = brain.pi.decode(pi_state, true_xy_m=xy)
        f_v = mb.familiarity(r_mbon).to(dt)

        def lv_out(homing_flags: torch.Tensor):
            return brain.lv(lv_state, LVInputs(
                f_o=f_o, theta_o_rad=theta_o, f_v=f_v, theta_v_rad=theta_v,
                r_mbon=r_mbon, r_pi_m=r_pi.to(dt), theta_pi_rad=theta_pi.to(dt), d_k_m=d_k, homing=homing_flags,
            ))  # fmt: skip

        if homing_st is None:
            out = lv_out(homing)
            theta_lv = out.theta_lv_rad.to(dt)
        else:
            out_e, out_h = lv_out(torch.zeros_like(homing)), lv_out(torch.ones_like(homing))
            theta_lv = _choose(homing, homing_st, out_e.theta_lv_rad.to(dt), out_h.theta_lv_rad.to(dt))
            out = type(out_e)(*(torch.where(homing.reshape(-1, *([1] * (a.dim() - 1))), b, a)
                                for a, b in zip(out_e, out_h)))  # fmt: skip

        new_heading = _choose(random_step, random_st, theta_lv + delta, heading + delta)
        heading = torch.where(active, _wrap(new_heading), heading)
        step_xy = wc.step_m * _unit(heading) * active[:, None].to(dt)
        xy = xy + step_xy
        pi_noise = draws.normal("pi", t)
        pi_state = brain.pi.step(pi_state, step_xy, noise=pi_noise, mask=active)

        # 4. bookkeeping and the end rules (on the forward values: a fixed mask)
        n_steps = n_steps + active
        n_scans = n_scans + pirouette
        left = planned - (t + 1)
        r_now = xy.detach().norm(dim=1)
        at_nest = active & (r_now < wc.nest_radius_m) & (left.to(dt) < wc.end_fraction * planned_f)
        failed = active & ~at_nest & ((t + 1) >= fail_at)
        success = success | at_nest
        done = done | at_nest | failed

        kind = torch.where(pirouette, STEP_PIROUETTE, torch.where(random_step, STEP_RANDOM, STEP_LV))
        xs.append(xy)
        hs.append(heading)
        rec["step_kind"][t + 1] = torch.where(active, kind, STEP_DONE).to(torch.int8)
        rec["active"][t + 1] = active
        rec["weights"][t + 1] = out.weights_norm.detach().to(dt)
        rec["offset_rad"][t + 1] = out.offset_rad.detach().to(dt)
        rec["offset_v_rad"][t + 1] = out.offset_v_rad.detach().to(dt)
        rec["r_mbon"][t + 1] = r_mbon.detach()
        rec["pi_xy_m"][t + 1] = pi_state.home_xy_m.detach()
        if on_step is not None:
            on_step(n_active)

    t_end = int(n_steps.max()) + 1
    xy_m = torch.stack(xs[:t_end])
    heading_rad = torch.stack(hs[:t_end])
    rec = {k: v[:t_end] for k, v in rec.items()}
    v = rec["pi_xy_m"]
    after = torch.arange(t_end)[:, None] > n_steps[None, :]
    rec["pi_xy_m"] = torch.where(after[..., None], v[n_steps, torch.arange(B)].unsqueeze(0), v)
    record = WalkRecord(
        xy_m=xy_m.detach().clone(), heading_rad=heading_rad.detach().clone(), **rec,
        n_steps=n_steps, n_scans=n_scans, planned_steps=planned.clone(), success=success,
    )  # fmt: skip
    return DiffWalk(xy_m=xy_m, heading_rad=heading_rad, record=record)


# --------------------------------------------------------------------------------------------
# All walks
# --------------------------------------------------------------------------------------------


def rollout(
    config: ModelConfig,
    eye,
    brain: Brain,
    keys: torch.Tensor,
    values: WalkValues | None = None,
    lv_constants: dict[str, torch.Tensor] | None = None,
    options: RolloutOptions = RolloutOptions(),
    on_walk: Callable[[int, DiffWalk], None] | None = None,
    on_step: Callable[[int], None] | None = None,
) -> list[WalkRecord]:
    """``config.walks.n_walks`` differentiable walks of the agents ``brain``/``keys``; the MB carries over.

    Args:
        values: the per-walk table (default: the config's); entries may require grad.
        lv_constants: Learning-Vector constants replacing ``brain.lv``'s for the rollout.
        on_walk: called as ``on_walk(k, DiffWalk)`` after walk ``k`` (0-based), e.g. to back-propagate
            that walk's loss and free its graph before the next walk (gradients do not cross walks:
            the MB's learning and the schedule are discrete).
        on_step: called with the number of agent-steps of each time step (progress bars).

    Returns:
        The detached records, one per walk.
    """
    K = config.walks.n_walks
    B = keys.shape[0]
    if brain.mb.n_agents != B:
        raise RolloutError(f"brain has {brain.mb.n_agents} agents but keys has {B}")
    values = WalkValues.from_config(config) if values is None else values
    if not isinstance(values, WalkValues) or any(v.shape != (K,) for v in values):
        raise RolloutError(f"values must be a WalkValues of ({K},) tensors (n_walks = {K})")
    records = []
    prev_steps = prev_scans = None
    with lv_constants_swapped(brain.lv, lv_constants):
        for k in range(K):
            planned, interval = planned_schedule(config.walks, k, B, prev_steps, prev_scans)
            walk = differentiable_walk(k, brain, eye, config, keys, planned, interval, values, options, on_step)
            if on_walk is not None:
                on_walk(k, walk)
            records.append(walk.record)
            prev_steps, prev_scans = walk.record.n_steps, walk.record.n_scans
    return records
