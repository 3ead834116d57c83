"""Batched learning walks (spec section 5).

``B`` agents walk in one loop over time; agents that have finished are masked, not dropped.
One step of walk k, for every agent still walking (``t`` = steps taken so far):

1. the view at the agent is encoded and its MBON novelty ``r_mbon`` recorded (it enters the
   visual offset map's sliding window);
2. a **pirouette** when ``(N_k - t) % count_k == 0``: the view is learned (the novelty used for
   this step's weights was read before learning), then a Learning-Vector step is taken;
3. otherwise, with probability p_k (not in the homing phase), a **random step**: the heading
   turns by von Mises(0, kappa_k) noise;
4. otherwise a **Learning-Vector step**: heading = theta_LV + von Mises(0, kappa_k);
5. the agent moves one step U, and the path integrator accumulates the (noisy) step.

The walk ends at the nest (r < 0.02 m once fewer than 20% of the planned steps remain) or fails
after twice the planned steps. The homing phase starts once fewer than rho_k N_k steps remain.

Every random draw comes from :mod:`neuroant.sim.random`'s counter-based streams keyed per agent,
so a batch gives each agent exactly what it would get alone, and a seed fixes the walks bit for
bit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable

import torch

from neuroant.brain import LateralHorn, LearningVector, MushroomBody, PathIntegrator
from neuroant.brain.learning_vector import LVInputs, probe_angles, visual_direction
from neuroant.config import ModelConfig
from neuroant.sim import random as rng
from neuroant.sim.records import (
    STEP_DONE,
    STEP_LV,
    STEP_PIROUETTE,
    STEP_RANDOM,
    STEP_START,
    SimError,
    WalkRecord,
)
from neuroant.sim.schedule import is_pirouette, planned_schedule
from neuroant.vision import WorldView

# random streams within one step
_S_START, _S_RANDOM, _S_VM, _S_PI = 0, 1, 2, 3


@dataclass
class Brain:
    """The modules of a population of ``B`` agents (the MB holds per-agent wiring and memory)."""

    mb: MushroomBody
    lh: LateralHorn
    pi: PathIntegrator
    lv: LearningVector

    @classmethod
    def build(cls, config: ModelConfig, n_agents: int, generator: torch.Generator | None,
              mb: MushroomBody | None = None) -> "Brain":
        """New modules from ``config``; a new MB wired from ``generator`` unless ``mb`` is given."""
        if mb is None:
            mb = MushroomBody(n_agents=n_agents, generator=generator, config=config.mushroom_body)
        return cls(
            mb=mb,
            lh=LateralHorn(config=config.lateral_horn),
            pi=PathIntegrator(config=config.path_integration),
            lv=LearningVector(config=config.learning_vector, ring_config=config.ring_attractor),
        )

    def select(self, index: torch.Tensor) -> "Brain":
        return Brain(mb=self.mb.select(index), lh=self.lh, pi=self.pi, lv=self.lv)


@dataclass
class LearningWalkResult:
    """Walks 1..K of a population: one :class:`WalkRecord` and one MB snapshot per walk."""

    records: list[WalkRecord]
    mb_snapshots: list[dict]
    keys: torch.Tensor
    extras: dict = field(default_factory=dict)

    def to_payload(self) -> dict:
        """Plain dicts and tensors (records, MB snapshots, keys) for ``torch.save``; extras are dropped."""
        return {"records": [r.to_dict() for r in self.records], "mb_snapshots": self.mb_snapshots, "keys": self.keys}

    @classmethod
    def from_payload(cls, payload: dict) -> "LearningWalkResult":
        """The inverse of :meth:`to_payload`."""
        return cls(records=[WalkRecord.from_dict(d) for d in payload["records"]],
                   mb_snapshots=payload["mb_snapshots"], keys=payload["keys"])


def _empty_records(t_max: int, B: int, dt: torch.dtype, pose: bool = True) -> dict[str, torch.Tensor]:
    """Time-first record buffers ``(t_max + 1, B, ...)`` of a walk (``pose``: with xy_m and heading_rad)."""
    rec = {
        "step_kind": torch.full((t_max + 1, B), STEP_DONE, dtype=torch.int8),
        "active": torch.zeros(t_max + 1, B, dtype=torch.bool),
        "weights": torch.zeros(t_max + 1, B, 3, dtype=dt),
        "offset_rad": torch.zeros(t_max + 1, B, dtype=dt),
        "offset_v_rad": torch.zeros(t_max + 1, B, dtype=dt),
        "r_mbon": torch.zeros(t_max + 1, B, dtype=dt),
        "pi_xy_m": torch.zeros(t_max + 1, B, 2, dtype=dt),
    }
    if pose:
        rec = {"xy_m": torch.zeros(t_max + 1, B, 2, dtype=dt), "heading_rad": torch.zeros(t_max + 1, B, dtype=dt), **rec}
    return rec


def _start(walk: int, brain: "Brain", wc, keys: torch.Tensor, dt: torch.dtype):
    """``(xy, heading, pi_state, lv_state)`` at the start: 1 mm out along a random multiple of 15 deg."""
    B = keys.shape[0]
    n_dirs = max(1, round(360.0 / wc.start_heading_step_deg))
    u0 = rng.uniform(keys, rng.counter(walk, 0, _S_START), 1, dt)[:, 0]
    heading = torch.floor(u0 * n_dirs) * math.radians(wc.start_heading_step_deg)
    xy = wc.start_offset_m * _unit(heading)
    pi_state = brain.pi.init_state(B, dtype=dt)
    pi_state = pi_state._replace(home_xy_m=-xy.clone())  # the ant knows it left the nest
    return xy, heading, pi_state, brain.lv.init_state(B)


def _progress_bar(progress: bool, desc: str):
    if not progress:
        return None
    from tqdm.auto import tqdm

    return tqdm(total=None, unit="agent-step", desc=desc, leave=False)


def _unit(angle: torch.Tensor) -> torch.Tensor:
    return torch.stack([torch.cos(angle), torch.sin(angle)], dim=-1)


def _wrap(angle: torch.Tensor) -> torch.Tensor:
    return torch.remainder(angle + math.pi, 2 * math.pi) - math.pi


def learning_walk(
    walk: int,
    brain: Brain,
    eye: WorldView,
    config: ModelConfig,
    keys: torch.Tensor,
    planned: torch.Tensor,
    interval: torch.Tensor,
    on_step: Callable[[int], None] | None = None,
) -> WalkRecord:
    """Walk ``walk`` (0-based) of ``B = keys.shape[0]`` agents; the MB learns in place.

    Args:
        walk: index into the per-walk table (D_k, kappa_k, sigma_k, p_k, rho_k) and the RNG counter.
        brain: the agents' modules; ``brain.mb`` must hold ``B`` agents.
        eye: the world as the agents see it.
        keys: ``(B,)`` per-agent random keys.
        planned, interval: ``(B,)`` planned steps N_k and pirouette interval count_k.
        on_step: called with the number of agent-steps taken in each time step (progress bars).
    """
    wc = config.walks
    B = keys.shape[0]
    dt = torch.float64
    mb_dt = brain.mb.w_kc2mbon.dtype
    d_k = torch.full((B,), wc.per_walk("max_distance_m", walk), dtype=dt)
    kappa = wc.per_walk("kappa", walk)
    sigma = torch.full((B,), wc.per_walk("sigma_m", walk), dtype=dt)
    p_random = wc.per_walk("p_random", walk)
    rho = wc.per_walk("homing_fraction", walk)
    lvc = config.learning_vector
    t_max = int(torch.ceil(wc.fail_factor * planned.to(dt)).max())

    rec = _empty_records(t_max, B, dt)
    xy, heading, pi_state, lv_state = _start(walk, brain, wc, keys, dt)
    done = torch.zeros(B, dtype=torch.bool)
    success = torch.zeros(B, dtype=torch.bool)
    n_steps = torch.zeros(B, dtype=torch.int64)
    n_scans = torch.zeros(B, dtype=torch.int64)
    angles_v = probe_angles(lvc.visual_probes).to(dt)  # (P,) allocentric unless relative

    rec["xy_m"][0] = xy
    rec["heading_rad"][0] = heading
    rec["step_kind"][0] = STEP_START
    rec["active"][0] = True
    rec["pi_xy_m"][0] = pi_state.home_xy_m

    t = 0
    for t in range(t_max):
        active = ~done
        n_active = int(active.sum())
        if n_active == 0:
            break
        idx = active.nonzero()[:, 0]
        remaining = planned - t

        # which step each agent takes depends on the schedule and the dice, not on what it sees
        pirouette = active & is_pirouette(planned, interval, t)
        homing = remaining < rho * planned.to(dt)
        u_rand = rng.uniform(keys, rng.counter(walk, t, _S_RANDOM), 1, dt)[:, 0]
        may_random = torch.ones_like(active) if wc.random_steps_in_homing else ~homing
        random_step = active & ~pirouette & may_random & (u_rand < p_random)
        lv_step = active & ~random_step
        delta = rng.von_mises(keys, rng.counter(walk, t, _S_VM), kappa, dtype=dt)
        li = lv_step.nonzero()[:, 0]
        ang = angles_v[None, :] + (heading[li, None] if lvc.visual_probe_relative else 0.0)
        probes = xy[li, None, :] + lvc.visual_probe_distance_m * _unit(ang)
        # one render for the views at the walking agents and at the probes of Learning-Vector steps
        amp = eye.amplitudes(torch.cat([xy[idx], probes.reshape(-1, 2)])).clamp_min(0.0).to(mb_dt)

        # 1. the view at the agent (walking agents only)
        r_vpn = torch.zeros(B, config.mushroom_body.n_vpn, dtype=mb_dt)
        r_vpn[idx] = amp[: idx.shape[0]]
        r_mbon = brain.mb.novelty(r_vpn).to(dt)
        lv_state = brain.lv.observe(lv_state, r_mbon, active)

        # 2. pirouettes learn (novelty for this step was read above, before learning)
        if bool(pirouette.any()):
            brain.mb.learn(r_vpn, pirouette)

        # 3. random or Learning-Vector step; the visual nest direction from P_V probes (after
        # this step's learning) for agents taking a Learning-Vector step
        theta_v = torch.zeros(B, dtype=dt)
        if li.shape[0]:
            r_vpn_p = torch.zeros(B, ang.shape[1], config.mushroom_body.n_vpn, dtype=mb_dt)
            r_vpn_p[li] = amp[idx.shape[0] :].view(li.shape[0], ang.shape[1], -1)
            r_mbon_p = brain.mb.novelty(r_vpn_p).to(dt)
            ang_all = torch.zeros(B, ang.shape[1], dtype=dt)
            ang_all[li] = ang
            theta_v = visual_direction(r_mbon_p, ang_all).to(dt)

        lh_out = brain.lh(xy, sigma)
        theta_pi, r_pi = brain.pi.decode(pi_state, true_xy_m=xy)
        out = brain.lv(
            lv_state,
            LVInputs(
                f_o=lh_out.familiarity.to(dt), theta_o_rad=lh_out.direction_rad.to(dt),
                f_v=brain.mb.familiarity(r_mbon).to(dt), theta_v_rad=theta_v,
                r_mbon=r_mbon, r_pi_m=r_pi.to(dt), theta_pi_rad=theta_pi.to(dt),
                d_k_m=d_k, homing=homing,
            ),
        )

        new_heading = torch.where(random_step, heading + delta, out.theta_lv_rad.to(dt) + delta)
        heading = torch.where(active, _wrap(new_heading), heading)
        step_xy = wc.step_m * _unit(heading) * active[:, None].to(dt)
        xy = xy + step_xy
        pi_noise = rng.normal(keys, rng.counter(walk, t, _S_PI), 2, dt)
        pi_state = brain.pi.step(pi_state, step_xy, noise=pi_noise, mask=active)

        # 5. bookkeeping and the end rules
        n_steps = n_steps + active
        n_scans = n_scans + pirouette
        left = planned - (t + 1)
        at_nest = active & (xy.norm(dim=1) < wc.nest_radius_m) & (left.to(dt) < wc.end_fraction * planned.to(dt))
        failed = active & ~at_nest & ((t + 1) >= torch.ceil(wc.fail_factor * planned.to(dt)))
        success = success | at_nest
        done = done | at_nest | failed

        kind = torch.where(pirouette, STEP_PIROUETTE, torch.where(random_step, STEP_RANDOM, STEP_LV))
        rec["xy_m"][t + 1] = xy
        rec["heading_rad"][t + 1] = heading
        rec["step_kind"][t + 1] = torch.where(active, kind, STEP_DONE).to(torch.int8)
        rec["active"][t + 1] = active
        rec["weights"][t + 1] = out.weights_norm.to(dt)
        rec["offset_rad"][t + 1] = out.offset_rad.to(dt)
        rec["offset_v_rad"][t + 1] = out.offset_v_rad.to(dt)
        rec["r_mbon"][t + 1] = r_mbon
        rec["pi_xy_m"][t + 1] = pi_state.home_xy_m
        if on_step is not None:
            on_step(n_active)

    t_end = int(n_steps.max()) + 1
    rec = {k: v[:t_end] for k, v in rec.items()}
    # repeat the final state after each agent's end, so records are easy to plot
    for name in ("xy_m", "heading_rad", "pi_xy_m"):
        v = rec[name]
        last = v[n_steps, torch.arange(B)]
        after = torch.arange(t_end)[:, None] > n_steps[None, :]
        rec[name] = torch.where(after.reshape(after.shape + (1,) * (v.dim() - 2)), last.unsqueeze(0), v)
    return WalkRecord(**rec, n_steps=n_steps, n_scans=n_scans, planned_steps=planned.clone(), success=success)


def run_learning_walks(
    config: ModelConfig,
    eye: WorldView,
    n_agents: int,
    seed: int = 0,
    brain: Brain | None = None,
    keys: torch.Tensor | None = None,
    eye_for_walk: Callable[[int], WorldView] | None = None,
    progress: bool = False,
) -> tuple[LearningWalkResult, Brain]:
    """``config.walks.n_walks`` learning walks of ``n_agents`` agents; the MB carries over.

    Args:
        seed: seeds one ``torch.Generator`` for the MB wiring and the agents' random keys.
        brain, keys: pass both to continue an existing population (or to run a subset of one).
        eye_for_walk: optional per-walk eye (e.g. the panorama rotated after walk 1).
        progress: show a tqdm progress bar of agent-steps.

    Returns:
        The records and per-walk MB snapshots, and the brain after the last walk.
    """
    if n_agents < 1:
        raise ValueError(f"n_agents must be >= 1, got {n_agents}")
    gen = torch.Generator().manual_seed(int(seed))
    if brain is None:
        brain = Brain.build(config, n_agents, gen)
    if keys is None:
        keys = rng.agent_keys(n_agents, gen)
    if keys.shape[0] != n_agents:
        raise ValueError(f"keys has {keys.shape[0]} agents, expected {n_agents}")

    bar = _progress_bar(progress, "learning walks")
    records, snapshots = [], []
    prev_steps = prev_scans = None
    for k in range(config.walks.n_walks):
        planned, interval = planned_schedule(config.walks, k, n_agents, prev_steps, prev_scans)
        walk_eye = eye_for_walk(k) if eye_for_walk is not None else eye
        if bar is not None:
            bar.set_description(f"learning walk {k + 1}/{config.walks.n_walks}")
        rec = learning_walk(k, brain, walk_eye, config, keys, planned, interval,
                            on_step=(bar.update if bar is not None else None))
        records.append(rec)
        snapshots.append(brain.mb.snapshot())
        prev_steps, prev_scans = rec.n_steps, rec.n_scans
    if bar is not None:
        bar.close()
    return LearningWalkResult(records=records, mb_snapshots=snapshots, keys=keys), brain


def continue_walks(
    config: ModelConfig,
    eye_for_walk: Callable[[int], Any],
    base: LearningWalkResult,
    start_walk: int,
    progress: bool = False,
) -> LearningWalkResult:
    """Walks ``start_walk..K-1`` (0-based) of ``base``'s agents again, each in ``eye_for_walk(k)``.

    Walks before ``start_walk`` are ``base``'s; the MB starts from ``base``'s snapshot after walk
    ``start_walk - 1`` and the adaptive schedule from that walk's steps and scans. The random
    streams are keyed by (agent, walk, step), so with the same eye this reproduces ``base``
    bit for bit (a test checks it); the cost is that of the continued walks only.
    """
    K = config.walks.n_walks
    if not 1 <= start_walk < K:
        raise SimError(f"start_walk must lie in 1..{K - 1}, got {start_walk}")
    if len(base.records) != K:
        raise SimError(f"base has {len(base.records)} walks, the config {K}")
    B = base.keys.shape[0]
    brain = Brain.build(config, B, None, mb=MushroomBody.from_snapshot(base.mb_snapshots[start_walk - 1]))
    records, snapshots = list(base.records[:start_walk]), list(base.mb_snapshots[:start_walk])
    bar = _progress_bar(progress, f"walks {start_walk + 1}-{K}")
    for k in range(start_walk, K):
        prev = records[-1]
        planned, interval = planned_schedule(config.walks, k, B, prev.n_steps, prev.n_scans)
        rec = learning_walk(k, brain, eye_for_walk(k), config, base.keys, planned, interval,
                            on_step=bar.update if bar is not None else None)
        records.append(rec)
        snapshots.append(brain.mb.snapshot())
    if bar is not None:
        bar.close()
    return LearningWalkResult(records=records, mb_snapshots=snapshots, keys=base.keys)
