"""Teacher-forced replay of recorded walks (the ring test's step-level agreement).

Every recorded step of a walk is replayed: the recorded positions, headings, home vectors and
pirouettes (the MB re-learning at the same pirouettes), and the same Learning-Vector inputs are
given to several fusions (vector sum, ring attractor), so their Learning Vectors can be compared
step by step. The replay's own fusion reproduces the recorded weights, offsets and novelty.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import torch
from tqdm.auto import tqdm

from neuroant.brain import (
    LateralHorn,
    LearningVector,
    MushroomBody,
    PathIntegrator,
    RingAttractor,
)
from neuroant.brain.central_complex import PIState
from neuroant.brain.learning_vector import LVInputs, probe_angles, visual_direction
from neuroant.config import ModelConfig
from neuroant.sim.records import STEP_LV, STEP_PIROUETTE, WalkRecord
from neuroant.sim.walks import LearningWalkResult


@dataclass
class StepReplay:
    """One walk of ``B`` agents replayed, time-first ``(T, B, ...)`` like its :class:`WalkRecord`.

    Index ``t + 1`` holds step t (index 0 is the start, NaN/False). ``theta_lv_rad`` and
    ``theta_h_rad`` map each fusion name to ``(T, B)``; ``steer_heading_rad`` is the ring's
    steering read-out (the heading it turns to from the pre-step heading); ``cue_angles_rad`` and
    ``weights`` ``(T, B, 3)`` are (odour, PI, vision) directions and raw weights; ``lv_step``
    marks steps taken along the Learning Vector (LV steps and pirouettes); ``r_mbon``,
    ``weights_norm`` and ``offset_rad`` are the replay's values, for comparison with the record.
    """

    theta_lv_rad: dict[str, torch.Tensor]
    theta_h_rad: dict[str, torch.Tensor]
    steer_heading_rad: torch.Tensor
    cue_angles_rad: torch.Tensor
    weights: torch.Tensor
    weights_norm: torch.Tensor
    offset_rad: torch.Tensor
    r_mbon: torch.Tensor
    lv_step: torch.Tensor

    def to_dict(self) -> dict:
        return dict(self.__dict__)


def _mb_before(result: LearningWalkResult, walk: int) -> MushroomBody:
    """The population's MB at the start of ``walk``: the previous snapshot, or the naive MB (same wiring)."""
    if walk > 0:
        return MushroomBody.from_snapshot(result.mb_snapshots[walk - 1])
    mb = MushroomBody.from_snapshot(result.mb_snapshots[0])
    mb.w_kc2mbon.fill_(mb.config.w_kc2mbon_init)
    return mb


def replay_walk(
    walk: int,
    record: WalkRecord,
    mb: MushroomBody,
    eye,
    config: ModelConfig,
    fusions: dict[str, LearningVector],
    ring: RingAttractor,
    on_step: Callable[[int], None] | None = None,
) -> StepReplay:
    """Recompute the Learning-Vector inputs of every recorded step and feed them to each fusion.

    ``mb`` is the MB at the walk's start (it learns in place at the recorded pirouettes). The
    inputs follow :func:`neuroant.sim.walks.learning_walk` step for step: the view's novelty
    enters the window, pirouettes learn after it was read, theta_V from the P_V probes (only on
    Learning-Vector steps, as there), theta_O from the lateral horn, theta_PI from the recorded
    home vector.
    """
    wc, lvc = config.walks, config.learning_vector
    T, B = record.xy_m.shape[:2]
    dt = torch.float64
    mb_dt = mb.w_kc2mbon.dtype
    n_vpn = config.mushroom_body.n_vpn
    d_k = torch.full((B,), wc.per_walk("max_distance_m", walk), dtype=dt)
    sigma = torch.full((B,), wc.per_walk("sigma_m", walk), dtype=dt)
    rho = wc.per_walk("homing_fraction", walk)
    planned = record.planned_steps
    lh = LateralHorn(config=config.lateral_horn)
    pi = PathIntegrator(config=config.path_integration)
    first = next(iter(fusions.values()))
    lv_state = first.init_state(B)
    angles_v = probe_angles(lvc.visual_probes).to(dt)

    nan = torch.full((T, B), float("nan"), dtype=dt)
    out = StepReplay(
        theta_lv_rad={k: nan.clone() for k in fusions}, theta_h_rad={k: nan.clone() for k in fusions},
        steer_heading_rad=nan.clone(), cue_angles_rad=torch.full((T, B, 3), float("nan"), dtype=dt),
        weights=torch.zeros(T, B, 3, dtype=dt), weights_norm=torch.zeros(T, B, 3, dtype=dt),
        offset_rad=torch.zeros(T, B, dtype=dt), r_mbon=torch.zeros(T, B, dtype=dt),
        lv_step=torch.zeros(T, B, dtype=torch.bool),
    )  # fmt: skip
    with torch.no_grad():
        for t in range(T - 1):
            active = record.active[t + 1] & (record.step_kind[t + 1] >= 0)
            n_active = int(active.sum())
            if n_active == 0:
                break
            idx = active.nonzero()[:, 0]
            xy, heading = record.xy_m[t], record.heading_rad[t]
            kind = record.step_kind[t + 1]

            r_vpn = torch.zeros(B, n_vpn, dtype=mb_dt)
            r_vpn[idx] = eye.amplitudes(xy[idx]).clamp_min(0.0).to(mb_dt)
            r_mbon = mb.novelty(r_vpn).to(dt)
            lv_state = first.observe(lv_state, r_mbon, active)
            pirouette = active & (kind == STEP_PIROUETTE)
            if bool(pirouette.any()):
                mb.learn(r_vpn, pirouette)
            homing = (planned - t) < rho * planned.to(dt)
            lv_step = active & ((kind == STEP_LV) | pirouette)

            theta_v = torch.zeros(B, dtype=dt)
            if bool(lv_step.any()):
                li = lv_step.nonzero()[:, 0]
                ang = angles_v[None, :] + (heading[li, None] if lvc.visual_probe_relative else 0.0)
                probes = xy[li, None, :] + lvc.visual_probe_distance_m * _unit(ang)
                r_vpn_p = torch.zeros(B, ang.shape[1], n_vpn, dtype=mb_dt)
                r_vpn_p[li] = eye.amplitudes(probes).clamp_min(0.0).to(mb_dt)
                ang_all = torch.zeros(B, ang.shape[1], dtype=dt)
                ang_all[li] = ang
                theta_v = visual_direction(mb.novelty(r_vpn_p).to(dt), ang_all).to(dt)
            lh_out = lh(xy, sigma)
            theta_pi, r_pi = pi.decode(PIState(home_xy_m=record.pi_xy_m[t]), true_xy_m=xy)
            inputs = LVInputs(
                f_o=lh_out.familiarity.to(dt), theta_o_rad=lh_out.direction_rad.to(dt),
                f_v=mb.familiarity(r_mbon).to(dt), theta_v_rad=theta_v, r_mbon=r_mbon,
                r_pi_m=r_pi.to(dt), theta_pi_rad=theta_pi.to(dt), d_k_m=d_k, homing=homing,
            )  # fmt: skip
            outs = {name: lv(lv_state, inputs) for name, lv in fusions.items()}
            for name, o in outs.items():
                out.theta_lv_rad[name][t + 1] = torch.where(active, o.theta_lv_rad.to(dt), out.theta_lv_rad[name][t + 1])
                out.theta_h_rad[name][t + 1] = torch.where(active, o.theta_h_rad.to(dt), out.theta_h_rad[name][t + 1])
            o = outs[next(iter(outs))]  # weights and offsets do not depend on the fusion
            angles = torch.stack([inputs.theta_o_rad, inputs.theta_pi_rad, inputs.theta_v_rad], dim=-1)
            # the ring's bump for the Learning Vector, then the steering comparison with the compass
            bump = ring(angles, o.weights.to(dt), first.rotation_sign.to(dt) * o.offset_rad.to(dt))
            steered = ring.steer(bump.activity, heading).heading_rad
            out.steer_heading_rad[t + 1] = torch.where(active, steered, out.steer_heading_rad[t + 1])
            out.cue_angles_rad[t + 1] = torch.where(active[:, None], angles, out.cue_angles_rad[t + 1])
            out.weights[t + 1] = torch.where(active[:, None], o.weights.to(dt), 0.0)
            out.weights_norm[t + 1] = torch.where(active[:, None], o.weights_norm.to(dt), 0.0)
            out.offset_rad[t + 1] = torch.where(active, o.offset_rad.to(dt), 0.0)
            out.r_mbon[t + 1] = torch.where(active, r_mbon, 0.0)
            out.lv_step[t + 1] = lv_step
            if on_step is not None:
                on_step(n_active)
    return out


def replay_walks(result: LearningWalkResult, eye, config: ModelConfig, fusions: dict[str, ModelConfig],
                 progress: bool = False) -> list[StepReplay]:
    """:func:`replay_walk` for every walk of ``result`` (run with ``config``), under each of ``fusions``
    (name -> a config whose Learning-Vector layer to use)."""
    fusions = {name: LearningVector(c.learning_vector, ring_config=c.ring_attractor)
               for name, c in fusions.items()}  # fmt: skip
    ring = RingAttractor(config.ring_attractor)
    bar = tqdm(unit="agent-step", desc="step replay", leave=False) if progress else None
    out = []
    for k, rec in enumerate(result.records):
        out.append(replay_walk(k, rec, _mb_before(result, k), eye, config, fusions, ring,
                               on_step=bar.update if bar is not None else None))
    if bar is not None:
        bar.close()
    return out


def _unit(angle: torch.Tensor) -> torch.Tensor:
    return torch.stack([torch.cos(angle), torch.sin(angle)], dim=-1)
