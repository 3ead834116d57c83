"""Policies: what differs between the uses of the one walk engine (:func:`neuroant.sim.driver.run`).

A policy holds a walk's constants and answers the driver's questions: the start state, each
step's plan (pirouette, random or Learning-Vector step, homing phase), how to sense
(:class:`~neuroant.sim.state.Senses`), how to fuse the cues, how to turn, the step length, the
path-integration noise, and the end rules.

Every policy has the shape of :class:`WalkPolicy` (a ``typing.Protocol``: no base class needed).

- :class:`LearningWalk` -- the spec's exact forward pass (section 5).
- :class:`FittingWalk` -- the same forward pass with straight-through and surrogate gradients
  (:mod:`neuroant.sim.differentiable` documents each).
- :class:`~neuroant.sim.homing.HomingPolicy` -- displaced agents: no offset, no PI, learning off.
- :class:`~neuroant.sim.replay.ReplayPolicy` -- teacher forcing through a recorded walk.

Random draws come from named, keyed streams (:class:`~neuroant.sim.random.BlockDraws`): each
agent's numbers depend on its key, the walk and the step only, so a batch equals its agents run
one by one, and a seed fixes the walk bit for bit.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple, Protocol, runtime_checkable

import torch

from neuroant.brain.learning_vector import LVInputs
from neuroant.sim import compass as compasses
from neuroant.sim import random as rng
from neuroant.sim import view_storage
from neuroant.sim.records import STEP_DONE, STEP_LV, STEP_PIROUETTE, STEP_RANDOM
from neuroant.sim.schedule import is_pirouette
from neuroant.sim.sense import unit
from neuroant.sim.state import Plan, Senses, StepOutput, WalkState
from neuroant.sim.step import wrap_angle

#: The learning walk's random streams (ids in the counter; uniforms per step).
WALK_STREAMS = {
    "start": rng.Stream(0, 1),
    "random": rng.Stream(1, 1),
    "heading": rng.Stream(2, rng.VON_MISES_UNIFORMS),
    "pi": rng.Stream(3, 4),
}


@runtime_checkable
class WalkPolicy(Protocol):
    """What :func:`neuroant.sim.driver.run` and :func:`neuroant.sim.step.step` ask of a policy, for
    ``B`` agents (all tensors batch first).

    ``t_max`` the step budget; ``keep_graph`` keep the positions' graph (fitting);
    ``integrates_path`` the path integrator accumulates the steps (with :meth:`pi_noise`);
    ``senses`` how to read the world; ``sigma_m (B,)`` the odour plume width; ``step_m`` the step
    length (a float, or ``(B,)``). A policy may also define ``at_step(t, state, brain)``, called
    before each step's plan.
    """

    t_max: int
    keep_graph: bool
    integrates_path: bool
    senses: Senses
    sigma_m: torch.Tensor
    step_m: Any

    def start(self, brain) -> WalkState:
        """The agents' state before step 0."""
        ...

    def plan(self, state: WalkState, t: int) -> Plan:
        """Step ``t``'s plan (who walks, learns, steps at random, needs theta_V; the homing phase)."""
        ...

    def mbon_noise(self, t: int) -> torch.Tensor | None:
        """``(B, K P)`` standard normals for the probes' MBON noise, or None."""
        ...

    def fuse(self, lv, lv_state, percept, plan: Plan, t: int) -> StepOutput:
        """The Learning-Vector layer's read-out for this step's percept (and recorded extras)."""
        ...

    def turn(self, state: WalkState, plan: Plan, out, t: int) -> torch.Tensor:
        """The new heading ``(B,)`` from the layer's output ``out``."""
        ...

    def pi_noise(self, t: int) -> torch.Tensor | None:
        """``(B, 2)`` path-integration noise of step ``t`` (read when ``integrates_path``)."""
        ...

    def end(self, state: WalkState, plan: Plan, t: int) -> tuple[torch.Tensor, torch.Tensor]:
        """``(arrived (B,), failed (B,))`` after the move."""
        ...

    def teacher(self, state: WalkState, t: int) -> WalkState:
        """The state after teacher forcing (replay), else ``state``."""
        ...


class WalkValues(NamedTuple):
    """The per-walk table as ``(K,)`` float64 tensors (entries may require grad), walk k at index k - 1;
    in the exact walks an entry may be ``(K, B)``, one value per agent (a batch of populations)."""

    max_distance_m: torch.Tensor
    kappa: torch.Tensor
    sigma_m: torch.Tensor
    p_random: torch.Tensor
    homing_fraction: torch.Tensor

    @classmethod
    def from_config(cls, config, n_walks: int | None = None) -> WalkValues:
        wc = config.walks
        K = wc.n_walks if n_walks is None else n_walks
        return cls(
            *(torch.tensor([wc.per_walk(name, k) for k in range(K)], dtype=torch.float64) for name in cls._fields)
        )


def walk_senses(config, **gradients) -> Senses:
    """The walks' visual compass: P_V probes at U_probe (spec section 3), or ``walks.visual_compass``
    (a rotational one scans as ``homing.compass_*`` says and its memory learns along the walk)."""
    lvc, wc, hc = config.learning_vector, config.walks, config.homing
    learn_nest = compasses.get(wc.visual_compass, "walks.visual_compass").needs_snapshots
    return Senses(
        compass=wc.visual_compass,
        scan_deg=hc.compass_scan_deg,
        scan_signal=hc.compass_signal,
        temporal_gain=hc.temporal_gain,
        probe_distances_m=(lvc.visual_probe_distance_m,),
        probe_count=lvc.visual_probes,
        probe_relative=lvc.visual_probe_relative,
        visual_familiarity=wc.visual_familiarity,
        familiar_ref=wc.familiar_ref,
        novel_ref=wc.novel_ref,
        learn_nest=learn_nest,
        **gradients,
    )


def _ones(B: int) -> torch.Tensor:
    return torch.ones(B, dtype=torch.bool)


def percept_directions(percept) -> torch.Tensor:
    """The percept's ``direction_on (B, C)``, all True where it has none."""
    if percept.direction_on is not None:
        return percept.direction_on
    return torch.ones(percept.familiarity.shape, dtype=torch.bool)


class LearningWalk:
    """Walk ``walk`` (0-based) of ``B = keys.shape[0]`` agents, the spec's exact forward pass.

    Args:
        config: the :class:`~neuroant.config.ModelConfig`.
        keys: ``(B,)`` per-agent random keys.
        planned, interval: ``(B,)`` int64 planned steps N_k and pirouette interval count_k.
        values: the per-walk table (default: the config's), ``(K,)`` or per agent ``(K, B)``.
    """

    keep_graph = False
    integrates_path = True

    def __init__(
        self,
        walk: int,
        config,
        keys: torch.Tensor,
        planned: torch.Tensor,
        interval: torch.Tensor,
        values: WalkValues | None = None,
    ):
        self.walk, self.config, self.keys = int(walk), config, keys
        self.wc = config.walks
        self.dt = torch.float64
        B = keys.shape[0]
        v = WalkValues.from_config(config, walk + 1) if values is None else values
        self.d_k = v.max_distance_m[walk].to(self.dt).expand(B)
        self.kappa = v.kappa[walk].to(self.dt)
        self.sigma_m = v.sigma_m[walk].to(self.dt).expand(B)
        self.p_random = v.p_random[walk].to(self.dt)
        self.rho = v.homing_fraction[walk].to(self.dt)
        self.planned, self.interval = planned, interval
        self.planned_f = planned.to(self.dt)
        self.fail_at = torch.ceil(self.wc.fail_factor * self.planned_f)
        self.t_max = int(self.fail_at.max())
        self.step_m = self.wc.step_m
        self.senses = walk_senses(config)
        self.draws = rng.BlockDraws(keys, walk, WALK_STREAMS, self.dt)
        # walks.store_views: which steps the nest-facing memory learns (None: the pirouettes, the spec's)
        self.views: view_storage.ViewSchedule | None = None
        if self.senses.learn_nest and not view_storage.is_default(self.wc):
            self.views = view_storage.ViewSchedule(self.wc, keys, walk)

    # ---- start and plan --------------------------------------------------------------------
    def start(self, brain) -> WalkState:
        """At the nest, moved ``start_offset_m`` out along a random multiple of the start step."""
        wc, B = self.wc, self.keys.shape[0]
        n_dirs = max(1, round(360.0 / wc.start_heading_step_deg))
        u0 = self.draws.uniform("start", 0)[:, 0]
        heading = torch.floor(u0 * n_dirs) * math.radians(wc.start_heading_step_deg)
        xy = wc.start_offset_m * unit(heading)
        pi = brain.pi.init_state(B, dtype=self.dt)._replace(home_xy_m=-xy.clone())  # it knows it left the nest
        return WalkState.start(xy, heading, pi, brain.lv.init_state(B))

    def _homing_phase(self, t: int) -> torch.Tensor:
        return (self.planned - t).to(self.dt) < self.rho.detach() * self.planned_f

    def plan(self, state: WalkState, t: int) -> Plan:
        """Pirouettes by the schedule, random steps by the dice: never by what the agent sees."""
        active = ~state.done
        pirouette = active & is_pirouette(self.planned, self.interval, t)
        homing = self._homing_phase(t)
        may_random = _ones(active.shape[0]) if self.wc.random_steps_in_homing else ~homing
        random = active & ~pirouette & may_random & (self.draws.uniform("random", t)[:, 0] < self.p_random.detach())
        kind = torch.where(pirouette, STEP_PIROUETTE, torch.where(random, STEP_RANDOM, STEP_LV))
        kind = torch.where(active, kind, STEP_DONE).to(torch.int8)
        learn_nest = None if self.views is None else self.views.at(t, pirouette, active)
        return Plan(
            active=active,
            learn=pirouette,
            random=random,
            probe=active & ~random,
            homing=homing,
            kind=kind,
            learn_nest=learn_nest,
        )

    def mbon_noise(self, t: int) -> None:
        return None

    # ---- decide and move -------------------------------------------------------------------
    def lv_inputs(self, lv, percept, homing: torch.Tensor) -> LVInputs:
        B = homing.shape[0]
        on = torch.ones(B, len(lv.cues), dtype=torch.bool)
        return LVInputs(
            percept.familiarity,
            percept.direction_rad,
            percept.r_mbon,
            percept.r_pi_m,
            self.d_k,
            homing,
            on,
            _ones(B),
            percept_directions(percept),
        )

    def fuse(self, lv, lv_state, percept, plan: Plan, t: int) -> StepOutput:
        return StepOutput(lv(lv_state, self.lv_inputs(lv, percept, plan.homing), check=False), {})

    def heading_noise(self, t: int) -> torch.Tensor:
        return self.draws.von_mises("heading", t, self.kappa.detach())

    def turn(self, state: WalkState, plan: Plan, out, t: int) -> torch.Tensor:
        """A random step turns by the noise; a Learning-Vector step takes theta_LV plus the noise."""
        delta = self.heading_noise(t)
        return wrap_angle(torch.where(plan.random, state.heading_rad + delta, out.theta_lv_rad.to(self.dt) + delta))

    def pi_noise(self, t: int) -> torch.Tensor:
        return self.draws.normal("pi", t, 2)

    def end(self, state: WalkState, plan: Plan, t: int) -> tuple[torch.Tensor, torch.Tensor]:
        """At the nest once fewer than ``end_fraction`` of the planned steps remain; failed at the cap."""
        a, wc = plan.active, self.wc
        left = (self.planned - (t + 1)).to(self.dt)
        at_nest = a & (state.xy_m.detach().norm(dim=1) < wc.nest_radius_m) & (left < wc.end_fraction * self.planned_f)
        return at_nest, a & ~at_nest & ((t + 1) >= self.fail_at)

    def teacher(self, state: WalkState, t: int) -> WalkState:
        return state


# ============================================================================================
# Fitting: the same forward pass, with gradients through its discrete choices
# ============================================================================================


def map_state(state, fn):
    """``state`` (nested NamedTuples of tensors) with ``fn`` applied to every floating-point tensor."""
    if isinstance(state, tuple) and hasattr(state, "_fields"):
        return type(state)(*(map_state(v, fn) for v in state))
    return fn(state) if isinstance(state, torch.Tensor) and state.is_floating_point() else state


def state_floats(state) -> list[torch.Tensor]:
    """The floating-point tensors of ``state`` in a fixed order (the ones that can carry a gradient)."""
    if isinstance(state, tuple) and hasattr(state, "_fields"):
        return [x for v in state for x in state_floats(v)]
    return [state] if isinstance(state, torch.Tensor) and state.is_floating_point() else []


def _straight_through(hard: torch.Tensor, soft: torch.Tensor) -> torch.Tensor:
    """``hard``'s value with ``soft``'s gradient (exactly ``hard`` in the forward pass)."""
    return hard + (soft - soft.detach())


def _choose(
    pick: torch.Tensor, gate: torch.Tensor | None, if_false: torch.Tensor, if_true: torch.Tensor
) -> torch.Tensor:
    """Angle ``if_true`` where ``pick`` else ``if_false``; with a straight-through ``gate`` the
    gradient of the blend ``if_false + s wrap(if_true - if_false)`` at the hard ``s``."""
    out = torch.where(pick, if_true, if_false)
    if gate is not None and gate.requires_grad:
        out = out + (gate - gate.detach()) * torch.atan2(torch.sin(if_true - if_false), torch.cos(if_true - if_false))
    return out


class FittingWalk(LearningWalk):
    """:class:`LearningWalk` whose forward pass is unchanged but whose switches pass gradients.

    ``options`` is a :class:`~neuroant.sim.differentiable.RolloutOptions`; ``values`` entries may
    require grad. The random-step choice and the homing-phase onset get straight-through gates,
    heading noise is reparameterised (``noise='wrapped_normal'``) or exact (``'von_mises'``),
    vision and odour pass their surrogate gradients (see :mod:`neuroant.sim.differentiable`).
    """

    keep_graph = True

    def __init__(self, walk, config, keys, planned, interval, values: WalkValues, options):
        super().__init__(walk, config, keys, planned, interval, values)
        self.options = options
        self.senses = walk_senses(
            config,
            vision_gradient=options.vision_gradient == "surrogate",
            visual_temperature=options.visual_temperature,
            visual_mode=options.visual_mode,
            odour_surrogate=options.odour_surrogate,
        )
        self.p_grad = self.p_random.requires_grad and options.random_temperature > 0
        self.rho_grad = self.rho.requires_grad and options.homing_ramp
        self.logit_p = torch.logit(self.p_random.clamp(1e-9, 1 - 1e-9)) if self.p_grad else None
        self.noise_sigma = (
            rng.wrapped_normal_sigma(self.kappa.clamp_min(1e-6)) if options.noise == "wrapped_normal" else None
        )
        # segment checkpointing (neuroant.sim.differentiable): a list collects (t, state, MB weights)
        # every options.segment_steps steps of the no-grad forward; None: nothing is saved
        self.segment_log: list | None = None

    def at_step(self, t: int, state: WalkState, brain) -> None:
        """The driver's hook before step ``t``: save a segment start (detached state, MB weights)."""
        if self.segment_log is not None and t % self.options.segment_steps == 0:
            self.segment_log.append((t, map_state(state, lambda x: x.detach().clone()), brain.mb.w_kc2mbon.clone()))

    def plan(self, state: WalkState, t: int) -> Plan:
        hard = super().plan(state, t)
        homing_gate = None
        if self.rho_grad:  # the step nearest the onset is blended between exploring and homing
            ramp = (t - self.planned_f * (1.0 - self.rho) + 0.5).clamp(0.0, 1.0)
            homing_gate = _straight_through(hard.homing.to(self.dt), ramp)
        random_gate = None
        blocked = homing_gate is not None and not self.wc.random_steps_in_homing
        if self.p_grad or blocked:
            u = self.draws.uniform("random", t)[:, 0]
            c = (u < self.p_random.detach()).to(self.dt)
            if self.logit_p is not None:  # set when p_grad
                c = _straight_through(
                    c, torch.sigmoid((self.logit_p - torch.logit(u)) / self.options.random_temperature)
                )
            allowed = 1.0 - homing_gate if blocked and homing_gate is not None else torch.ones_like(c)
            random_gate = c * allowed * (hard.active & ~hard.learn).to(self.dt)
        # with a gradient through the choice, every agent needs its Learning Vector
        probe = hard.active if random_gate is not None and random_gate.requires_grad else hard.probe
        return hard._replace(probe=probe, random_gate=random_gate, homing_gate=homing_gate)

    def fuse(self, lv, lv_state, percept, plan: Plan, t: int) -> StepOutput:
        if plan.homing_gate is None:
            return super().fuse(lv, lv_state, percept, plan, t)
        out_e = lv(lv_state, self.lv_inputs(lv, percept, torch.zeros_like(plan.homing)), check=False)
        out_h = lv(lv_state, self.lv_inputs(lv, percept, torch.ones_like(plan.homing)), check=False)
        theta_lv = _choose(plan.homing, plan.homing_gate, out_e.theta_lv_rad, out_h.theta_lv_rad)
        h = plan.homing
        mixed = [
            None if a is None else torch.where(h.reshape(-1, *([1] * (a.dim() - 1))), b, a)
            for a, b in zip(out_e, out_h)
        ]
        return StepOutput(type(out_e)(*mixed)._replace(theta_lv_rad=theta_lv), {})

    def heading_noise(self, t: int) -> torch.Tensor:
        if self.noise_sigma is None:
            return super().heading_noise(t)
        return self.noise_sigma * self.draws.normal("heading", t, 1)[:, 0]

    def turn(self, state: WalkState, plan: Plan, out, t: int) -> torch.Tensor:
        delta = self.heading_noise(t)
        h = _choose(plan.random, plan.random_gate, out.theta_lv_rad.to(self.dt) + delta, state.heading_rad + delta)
        return wrap_angle(h)
