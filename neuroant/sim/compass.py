"""Visual compasses: where vision says the nest is (theta_V), one function per model.

:func:`~neuroant.sim.sense.sense` asks the compass named by ``Senses.compass``:

- ``"probe"`` (:func:`probe_compass`, the spec's rule): the Zernike mushroom body reads views at
  probe points around the agent and theta_V is the direction of lowest novelty.
- ``"rotational"`` (:func:`rotational_compass`): the agent scans headings on the spot, reads each
  turned 36 x 10 panorama with its nest-facing snapshot memory
  (:class:`~neuroant.brain.nest_memory.NestMemory`), and theta_V is the most familiar heading
  (Baddeley et al. 2012; Ardin et al. 2016; Wystrach et al. 2013). One render per agent: a turn
  is a roll of the panorama's columns.
- ``"temporal"`` (:func:`temporal_compass`, Sun et al. 2020): no comparison in space; the change of
  the Zernike MBON between successive steps shifts the desired heading through the central
  complex (a rise turns the agent by up to 3 x 45 deg, a fall keeps it going).

:func:`nest_memories` forms the snapshot memory of every stage from the learning walks' records.
"""

from __future__ import annotations

import math

import torch

from neuroant.brain.nest_memory import NestMemory, SnapshotMemory
from neuroant.config import COMPASSES  # noqa: F401 (the compass names, re-exported)
from neuroant.sim import random as rng
from neuroant.sim.records import STEP_PIROUETTE, SimError
from neuroant.sim.state import Senses
from neuroant.vision.panorama import LowResPanorama

#: Counter of the snapshot memory's wiring keys (derived from each agent's key).
_NEST_WIRING = 0x4E57


def agent_of(walkers: torch.Tensor, n_walkers: int, n_agents: int) -> torch.Tensor:
    """The mushroom-body agent of each walker index (``n_walkers = n_agents x W``, agent-major)."""
    return walkers // (n_walkers // n_agents)


def scan_shifts(panorama: LowResPanorama, scan_deg: float) -> torch.Tensor:
    """``(K,)`` column shifts of the scanned headings, every ``scan_deg`` from 0 (whole pixels)."""
    res = panorama.spec.deg_per_px
    step = scan_deg / res
    if abs(step - round(step)) > 1e-9 or round(step) < 1 or (360.0 / scan_deg) % 1:
        raise SimError(f"compass scan step {scan_deg} deg must be a whole number of {res} deg pixels dividing 360")
    return torch.arange(0, panorama.spec.n_cols, round(step))


def rotational_compass(nest: NestMemory, eye, xy_m: torch.Tensor, agent: torch.Tensor, senses: Senses
                       ) -> tuple[torch.Tensor, torch.Tensor]:  # fmt: skip
    """theta_V ``(n,)`` (the most familiar scanned heading) and ``aimless (n,)`` (every heading
    equally familiar: nothing learned, or no object in view) for walkers at ``xy_m (n, 2)`` of
    the memory's agents ``agent (n,)`` (agent-major runs). ``eye.scan_blocks(panorama, xy, shifts)``
    renders one view per walker; each agent's walkers are turned to every heading and compared
    with its memory in turn, so the ``(n, K, P)`` turned views never exist at once (they stay in cache)."""
    shifts = scan_shifts(nest.panorama, senses.scan_deg)
    blocks = eye.scan_blocks(nest.panorama, xy_m.detach(), shifts)  # one render per walker
    novelty = torch.empty(xy_m.shape[0], shifts.shape[0], dtype=torch.float64)
    _, counts = torch.unique_consecutive(agent, return_counts=True)
    lo = 0
    for n in counts.tolist():
        sl, lo = slice(lo, lo + n), lo + n
        views = nest.panorama.turn(blocks[sl], shifts)
        novelty[sl] = nest.novelty(views, agent[sl], normalised=senses.scan_signal == "normalised")
    best = novelty.argmin(dim=1)  # the first on ties
    theta = shifts[best].to(torch.float64) * math.radians(nest.panorama.spec.deg_per_px)
    aimless = novelty.amax(1) == novelty.amin(1)
    return torch.remainder(theta + math.pi, 2 * math.pi) - math.pi, aimless


def temporal_compass(r_mbon: torch.Tensor, lv_state, heading_rad: torch.Tensor, gain: float) -> torch.Tensor:
    """theta_V ``(B,)`` from the change of novelty since the last step (Sun et al. 2020).

    ``shift = clip(floor(gain * (r_mbon - r_mbon_prev)), 0, 3)`` steps of the 8-column TB1 ring,
    45 deg each, counter-clockwise; ``r_mbon_prev`` is the last value in the visual offset map's
    window (no previous view: no change). The default gain, 0.1, makes one shift per 10 units of
    rise: about the s.d. of the MBON change between 5 cm steps after LW4 on World.mat (8-10), so
    only a rise beyond that noise turns the agent.
    """
    prev = lv_state.window[:, -1].to(r_mbon.dtype)
    change = torch.where(lv_state.n_observed > 0, r_mbon - prev, torch.zeros_like(r_mbon))
    shift = torch.floor(gain * change).clamp(0, 3)
    return heading_rad + shift.to(heading_rad.dtype) * (math.pi / 4)


def _pirouette_views(record, eye, panorama: LowResPanorama) -> tuple[torch.Tensor, torch.Tensor]:
    """The nest-facing views of one walk's pirouettes: ``(J, A, P)`` views and ``(J, A)`` mask,
    ``J`` the most pirouettes any agent made. A pirouette at step t is seen at ``xy_m[t]`` facing
    the nest as its path integrator has it (``pi_xy_m[t]``, the vector to the nest)."""
    kind = record.step_kind[1:]  # step t's kind is recorded at t + 1
    T, A = kind.shape
    is_p = kind == STEP_PIROUETTE
    J = int(is_p.sum(0).max()) if T else 0
    views = torch.zeros(J, A, panorama.n_pixels)
    mask = torch.zeros(J, A, dtype=torch.bool)
    if J == 0:
        return views, mask
    t_idx, a_idx = is_p.nonzero(as_tuple=True)
    order = torch.cumsum(is_p.long(), 0)[t_idx, a_idx] - 1  # j-th pirouette of its agent
    xy = record.xy_m[t_idx, a_idx].to(torch.float64)
    home = record.pi_xy_m[t_idx, a_idx].to(torch.float64)
    heading = torch.atan2(home[:, 1], home[:, 0])
    views[order, a_idx] = panorama.views(eye.sky(xy, heading))
    mask[order, a_idx] = True
    return views, mask


def nest_memories(records, eye, config, keys: torch.Tensor) -> list[NestMemory]:
    """The snapshot memory after each walk: ``[after walk 1, after walk 2, ...]``, ``A`` agents each.

    Each agent's memory is wired from its own key and learns the nest-facing view of every
    pirouette of its walks so far. The anti-Hebbian rule makes a weight depend only on how often
    its KC fired, so learning these views after the walk equals learning them at the pirouette.
    """
    hc = config.homing
    panorama = LowResPanorama(eye.panorama_spec, hc.compass_view[0], hc.compass_view[1], hc.compass_interpolation)
    if hc.compass_memory == "snapshots":
        memory = SnapshotMemory.empty(int(keys.shape[0]), panorama)
    else:
        seeds = rng.derive_keys(keys.long(), torch.full_like(keys.long(), _NEST_WIRING), torch.zeros_like(keys.long()))
        mb_config = NestMemory.mb_config(panorama.n_pixels, hc.compass_n_kc, hc.compass_eta, hc.compass_kc_threshold)
        memory = NestMemory.wired([int(s) for s in seeds], mb_config, panorama)
    out = []
    for record in records:
        views, mask = _pirouette_views(record, eye, panorama)
        for j in range(views.shape[0]):
            memory.learn(views[j], mask[j])
        out.append(memory.clone())
    return out
