"""The homing test (spec section 7): displaced agents home on vision and innate olfaction.

After each learning walk a copy of every agent's MB is released at 64 points (1..8 m x 8
directions). Learning is off and path integration carries no useful vector, so the Homing
Vector is ``alpha u(theta_O) + gamma u(theta_V)`` with no offset. All agents x stages x
releases run as one batch.

Our choices (config :class:`neuroant.config.HomingConfig`), and why:

- visual probes at 1, 2 and 4 m in each of the P_V directions, theta_V the direction whose
  r_mbon summed over the three is lowest (the spec's lowest-novelty rule, at the test's
  scale). With the walks' single 0.1 m probe, the learned drop in r_mbon between neighbouring
  probes (~1.5 per 0.1 m after walk 4) is far below how much the number of KCs a view
  recruits varies from view to view (+-10-20), so the compass points home barely better than
  chance (mean cosine to the nest 0.05-0.07 at 1-8 m) and ~1% of agents get home at any stage.
  Summed over 1-4 m the learned gradient adds up while the recruitment variation does not.
  ``visual_signal='normalised'`` (r_mbon per active KC) removes that variation instead;
  ``mbon_noise_sd`` adds MBON rate noise;
- step 0.05 m (5 U): the test spans 8 m; 1 cm steps would make it 5x longer;
- amplitudes from a 0.1 m grid (0.9% median interpolation error, the change of a ~1 cm move),
  because the probes reach ~15 m from the nest: a 0.05 m grid needs 4x the renders;
- a budget of 400 steps (20 m of path, 2.5x the farthest release): enough for a tortuous but
  successful return, short enough that a lost agent stops;
- success within 0.25 m of the nest: inside the odour plume's reach (sigma 0.18 m), where the
  innate olfactory cue takes over as it does in ants near the nest.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from neuroant.brain import LateralHorn, MushroomBody, RingAttractor
from neuroant.brain.learning_vector import probe_angles, visual_direction
from neuroant.config import ModelConfig
from neuroant.sim import random as rng
from neuroant.vision import WorldView


@dataclass
class HomingResult:
    """Outcomes of ``A`` agents x ``S`` stages x ``R`` releases.

    Attributes:
        release_xy_m: ``(R, 2)`` release points; ``release_dist_m`` ``(R,)``.
        success: ``(A, S, R)`` bool, reached the nest within the budget.
        steps: ``(A, S, R)`` steps taken (the budget where unsuccessful).
        final_dist_m: ``(A, S, R)`` distance from the nest at the end.
        xy_m: ``(T, A, S, R, 2)`` float32 trajectories (the final point repeats after the end).
    """

    release_xy_m: torch.Tensor
    release_dist_m: torch.Tensor
    success: torch.Tensor
    steps: torch.Tensor
    final_dist_m: torch.Tensor
    xy_m: torch.Tensor

    def to_dict(self) -> dict:
        return dict(self.__dict__)


def release_points(config: ModelConfig) -> tuple[torch.Tensor, torch.Tensor]:
    """``(R, 2)`` release points (distance-major) and ``(R,)`` their distances."""
    d = torch.tensor(config.homing.distances_m, dtype=torch.float64)
    a = torch.deg2rad(torch.tensor(config.homing.directions_deg, dtype=torch.float64))
    dd, aa = torch.meshgrid(d, a, indexing="ij")
    xy = torch.stack([dd * torch.cos(aa), dd * torch.sin(aa)], dim=-1).reshape(-1, 2)
    return xy, dd.reshape(-1)


def homing_test(
    stage_mbs: list[MushroomBody],
    eye: WorldView,
    config: ModelConfig,
    keys: torch.Tensor,
    progress: bool = False,
    fusion: str | None = None,
) -> HomingResult:
    """Release every agent of every stage from every release point.

    Args:
        stage_mbs: one MB per stage (e.g. the snapshot after each walk), each of ``A`` agents.
        keys: ``(A,)`` the agents' random keys.
        fusion: ``'vector_sum'`` (the paper) or ``'ring_attractor'`` (odour and vision fused in the
            CX ring, the agent turning onto its bump with the steering read-out); default
            ``config.learning_vector.fusion``.
    """
    hc = config.homing
    lvc = config.learning_vector
    fusion = lvc.fusion if fusion is None else fusion
    if fusion not in ("vector_sum", "ring_attractor"):
        raise ValueError(f"fusion must be 'vector_sum' or 'ring_attractor', got {fusion!r}")
    ring = RingAttractor(config.ring_attractor) if fusion == "ring_attractor" else None
    S, A = len(stage_mbs), int(keys.shape[0])
    if S == 0:
        raise ValueError("homing_test needs at least one stage")
    mb = MushroomBody.concat(stage_mbs)  # agent index = s * A + a
    lh = LateralHorn(config=config.lateral_horn)
    release_xy, release_d = release_points(config)
    R = release_xy.shape[0]
    dt = torch.float64
    n = S * A
    xy = release_xy[None].expand(n, R, 2).clone()
    # every walker (stage, agent, release) its own key, derived from the agent's
    walker_keys = rng._hash32(
        (keys.repeat(S)[:, None] * 0x9E37 + torch.arange(S).repeat_interleave(A)[:, None] * 0x10001 + torch.arange(R)[None, :] + 0x5EED) & 0xFFFFFFFF
    ).reshape(-1)
    u0 = rng.uniform(walker_keys, rng.counter(0, 0, 0), 1, dt)[:, 0].view(n, R)
    heading = 2 * math.pi * u0
    done = torch.zeros(n, R, dtype=torch.bool)
    success = torch.zeros(n, R, dtype=torch.bool)
    steps = torch.full((n, R), hc.max_steps, dtype=torch.int64)
    traj = torch.zeros(hc.max_steps + 1, n, R, 2, dtype=torch.float32)
    traj[0] = xy.to(torch.float32)
    angles = probe_angles(lvc.visual_probes).to(dt)
    probe_m = torch.tensor([float(d) for d in hc.probe_distances_m], dtype=dt)
    K = probe_m.shape[0]
    P = angles.shape[0]
    sigma = torch.full((n * R,), config.lateral_horn.sigma_m, dtype=dt)

    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=hc.max_steps, unit="step", desc="homing test", leave=False)
    n_vpn = config.mushroom_body.n_vpn
    mb_dt = mb.w_kc2mbon.dtype
    for t in range(hc.max_steps):
        active = ~done
        if not bool(active.any()):
            break
        ai = active.reshape(-1).nonzero()[:, 0]
        flat_xy = xy.reshape(-1, 2)
        ang = angles[None, :] + (heading.reshape(-1)[ai, None] if lvc.visual_probe_relative else 0.0)
        # probes (K distances x P directions, distance-major) after the view at the agent
        offsets = (probe_m[:, None, None, None] * _unit(ang)[None]).transpose(0, 1).reshape(-1, K * P, 2)
        pts = torch.cat([flat_xy[ai, None, :], flat_xy[ai, None, :] + offsets], dim=1)
        V = K * P + 1
        r_vpn = torch.zeros(n * R, V, n_vpn, dtype=mb_dt)
        r_vpn[ai] = eye.amplitudes(pts).clamp_min(0.0).to(mb_dt)
        r_vpn = r_vpn.view(n, R * V, n_vpn)
        r_mbon = mb.novelty(r_vpn).to(dt).view(n * R, V)
        gamma = mb.familiarity(r_mbon[:, 0].reshape(n, R)).to(dt).reshape(-1) * lvc.weight_v_gain
        ang_all = torch.zeros(n * R, P, dtype=dt)
        ang_all[ai] = ang
        compass = r_mbon[:, 1:]
        if hc.mbon_noise_sd > 0:
            compass = compass + hc.mbon_noise_sd * rng.normal(walker_keys, rng.counter(0, t + 1, 2), K * P, dtype=dt)
        if hc.visual_signal == "normalised":
            compass = compass / mb.active_kcs(r_vpn).to(dt).view(n * R, V)[:, 1:].clamp_min(1.0)
        theta_v = visual_direction(compass.view(n * R, K, P).sum(1), ang_all).to(dt)
        lh_out = lh(flat_xy, sigma)
        alpha = lh_out.familiarity.to(dt) * lvc.weight_o_gain
        theta_o = lh_out.direction_rad.to(dt)
        flat_heading = heading.reshape(-1)
        if ring is None:
            h = alpha[:, None] * _unit(theta_o) + gamma[:, None] * _unit(theta_v)
            has_cue = h.norm(dim=1) > 1e-12
            theta_h = torch.where(has_cue, torch.atan2(h[:, 1], h[:, 0]), flat_heading)
        else:
            bump = ring(torch.stack([theta_o, theta_v], -1), torch.stack([alpha, gamma], -1))
            has_cue = bump.length > 1e-12
            theta_h = torch.where(has_cue, ring.steer(bump.activity, flat_heading).heading_rad, flat_heading)
        delta = rng.von_mises(walker_keys, rng.counter(0, t + 1, 1), hc.kappa, dtype=dt)
        new_heading = (theta_h + delta).view(n, R)
        heading = torch.where(active, new_heading, heading)
        xy = xy + hc.step_m * _unit(heading) * active[..., None].to(dt)
        arrived = active & (xy.norm(dim=-1) < hc.success_radius_m)
        success = success | arrived
        steps = torch.where(arrived, torch.full_like(steps, t + 1), steps)
        done = done | arrived
        traj[t + 1] = xy.to(torch.float32)
        if bar is not None:
            bar.update(1)
    if bar is not None:
        bar.close()
    t_end = t + 2
    traj = traj[:t_end]

    def per_agent(x: torch.Tensor) -> torch.Tensor:  # (S*A, R, ...) -> (A, S, R, ...)
        return x.reshape(S, A, *x.shape[1:]).transpose(0, 1)

    return HomingResult(
        release_xy_m=release_xy,
        release_dist_m=release_d,
        success=per_agent(success),
        steps=per_agent(steps),
        final_dist_m=per_agent(xy.norm(dim=-1)),
        xy_m=traj.reshape(t_end, S, A, R, 2).transpose(1, 2),
    )


def _unit(angle: torch.Tensor) -> torch.Tensor:
    return torch.stack([torch.cos(angle), torch.sin(angle)], dim=-1)
