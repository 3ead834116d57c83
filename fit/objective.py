"""The fitting loss: standardised distance of the simulated walk statistics from the targets.

For each fitted walk k and statistic s (maximum distance, area), with the population's mean
``m_ks`` and standard deviation ``sd_ks`` (ddof = 1) of the surrogate measures and the target's
``mu_ks``, ``sigma_ks``:

    loss = mean over (k, s) of [ ((m_ks - mu_ks) / sigma_ks)^2 + ((sd_ks - f sigma_ks) / sigma_ks)^2 ] / 2

(``f`` = ``sd_factor``, 1 by default: match the targets' spread). The loss depends on the
population only through per-walk sums ``sum x`` and ``sum x^2``, so a data-parallel run
all-reduces those sums, every rank computes the same loss, and the gradient is
``sum_i dL/dx_i dx_i/dtheta`` over all agents: each rank back-propagates its own agents' part,
then the parameter gradients are all-reduced. Gradients do not cross walks (see
:mod:`neuroant.sim.differentiable`), so each walk is back-propagated as soon as it ends.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

import torch

from fit.distributed import Group
from fit.params import FitParameters
from neuroant.analysis import measures, surrogates
from neuroant.analysis.targets import Targets, TargetsError
from neuroant.brain import MushroomBody
from neuroant.brain.build import Brain
from neuroant.config import ModelConfig
from neuroant.sim.differentiable import DiffWalk, RolloutOptions, build_population, rollout

AREAS = ("union", "hull")


@dataclass(frozen=True)
class SurrogateSettings:
    """Which differentiable measures the loss uses (:mod:`neuroant.analysis.surrogates`)."""

    max_distance_temperature_m: float = 0.002
    area: str = "union"

    def __post_init__(self) -> None:
        if self.area not in AREAS:
            raise ValueError(f"surrogates.area = {self.area!r} must be one of {list(AREAS)}")
        if not self.max_distance_temperature_m >= 0:
            raise ValueError(f"surrogates.max_distance_temperature_m = {self.max_distance_temperature_m} must be >= 0")


class Evaluation(NamedTuple):
    """One loss evaluation: ``loss``; ``grad (P,)`` w.r.t. the constrained values (or None);
    ``mean``/``sd`` ``(K, S)`` simulated statistics (walks x statistics); wall time, seconds;
    agent-steps simulated (all ranks)."""

    loss: float
    grad: torch.Tensor | None
    mean: torch.Tensor
    sd: torch.Tensor
    wall_s: float
    agent_steps: int


def target_arrays(targets: Targets, n_walks: int) -> tuple[tuple[str, ...], torch.Tensor, torch.Tensor]:
    """The statistics present in ``targets`` and their ``(K, S)`` means and s.d.s for walks 1..K."""
    stats = targets.statistics
    if not stats:
        raise TargetsError(f"{targets.path}: no statistics")
    mu = torch.zeros(n_walks, len(stats), dtype=torch.float64)
    sd = torch.zeros_like(mu)
    for j, s in enumerate(stats):
        have = targets.walks(s)
        if len(have) < n_walks:
            raise TargetsError(
                f"{targets.path}: {s} has targets for walks {list(have)}, the fit needs walks 1..{n_walks}"
            )
        for k in range(n_walks):
            e = targets.entry(k + 1, s)
            if not (math.isfinite(e.sd) and e.sd > 0):  # NaN: simulated targets from fewer than two agents
                why = "is not a number" if math.isnan(e.sd) else "must be finite and > 0"
                raise TargetsError(
                    f"{targets.path}: walk {k + 1}, {s}: its s.d. ({e.sd}) {why}; the loss is standardised "
                    "by it: give targets with a spread over at least two ants (walks of nonzero length)"
                )
            mu[k, j], sd[k, j] = e.mean, e.sd
    return stats, mu, sd


class Objective:
    """The loss of the fitted values ``x`` for this rank's agents (module docstring).

    Args:
        config: the model as simulated while fitting (``walks.n_walks`` = the fitted walks).
        eye: ``amplitudes(xy) -> (..., 81)``.
        targets: the targets; walks 1..K of each statistic are fitted.
        params: the fitted parameters (names, transforms).
        n_agents, seed: the population (global agent indices ``0..n_agents-1``; this rank's block).
        group: the process group (default: one process).
    """

    def __init__(
        self,
        config: ModelConfig,
        eye,
        targets: Targets,
        params: FitParameters,
        n_agents: int,
        seed: int,
        group: Group = Group(),
        options: RolloutOptions = RolloutOptions(),
        surrogate_settings: SurrogateSettings = SurrogateSettings(),
        sd_factor: float = 1.0,
        mb_dtype: torch.dtype | None = None,
    ) -> None:
        if n_agents < 2:
            raise ValueError(f"agents = {n_agents}: the loss needs a standard deviation, so at least 2 agents")
        if not sd_factor > 0:
            raise ValueError(f"sd_factor = {sd_factor} must be > 0")
        self.config, self.eye, self.params, self.group = config, eye, params, group
        self.options, self.surrogates, self.sd_factor = options, surrogate_settings, float(sd_factor)
        self.n_walks = config.walks.n_walks
        self.statistics, self.mu, self.sigma = target_arrays(targets, self.n_walks)
        self.lo, self.hi = group.agent_slice(n_agents)
        brain, keys = build_population(config, seed, torch.arange(self.lo, self.hi), mb_dtype)
        self._mb0 = brain.mb.snapshot()
        self._brain, self.keys = brain, keys
        self.n_evaluations = 0

    # ---- per-walk pieces ---------------------------------------------------------------------
    def _local_stats(self, k: int, walk) -> torch.Tensor:
        """``(S, B_local)`` surrogate statistics of walk ``k`` (0-based): max distance, area and
        tortuosity differentiable; scans and duration (``n_scans``, ``n_steps``) discrete, so constants."""
        xy, n_steps = walk.xy_m, walk.record.n_steps
        out = []
        for s in self.statistics:
            if s == "max_distance_m":
                out.append(surrogates.soft_max_distance(xy, n_steps, self.surrogates.max_distance_temperature_m))
            elif s == "area_m2":
                sub = measures.default_area_subsample(k + 1)
                fn = surrogates.union_area_batch if self.surrogates.area == "union" else surrogates.hull_area_batch
                out.append(fn(xy, n_steps, sub))
            elif s == "tortuosity_rad":
                out.append(surrogates.soft_tortuosity(walk.heading_rad, n_steps))
            elif s in ("n_scans", "n_steps"):
                out.append(getattr(walk.record, s).to(torch.float64))
            else:
                raise TargetsError(f"statistic {s!r} has no simulated counterpart")
        return torch.stack(out)

    def _sums(self, k: int, walk, grad: bool) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, int]:
        """This rank's ``s_local (S, 2)`` (sum x, sum x^2, with graph), the all-reduced ``sums`` (a leaf),
        the agent count and the agent-steps of walk ``k``."""
        local = self._local_stats(k, walk)
        s_local = torch.stack([local.sum(1), (local * local).sum(1)], dim=1)
        count = torch.tensor([local.shape[1], int(walk.record.n_steps.sum())], dtype=torch.float64)
        total = self.group.all_reduce_sum(torch.cat([s_local.detach().reshape(-1), count]))
        sums = total[:-2].reshape(len(self.statistics), 2).requires_grad_(grad)
        return s_local, sums, total[-2], int(total[-1])

    def residuals(self, k: int, sums: torch.Tensor, n: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Walk ``k``'s standardised residuals ``(2 S,)`` (means, then s.d.s) and its mean and s.d."""
        m = sums[:, 0] / n
        var = (sums[:, 1] - sums[:, 0] * sums[:, 0] / n) / (n - 1)
        sd = torch.sqrt(var.clamp_min(1e-30))
        z_m = (m - self.mu[k]) / self.sigma[k]
        z_s = (sd - self.sd_factor * self.sigma[k]) / self.sigma[k]
        return torch.cat([z_m, z_s]), m.detach(), sd.detach()

    def walk_loss(self, k: int, sums: torch.Tensor, n: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Walk ``k``'s loss term from the population sums ``(S, 2)`` = (sum x, sum x^2) over ``n`` agents."""
        z, m, sd = self.residuals(k, sums, n)
        return (z * z).sum() / (2.0 * len(self.statistics)), m, sd

    # ---- evaluation ----------------------------------------------------------------------------
    def _rollout(self, brain: Brain, x_leaf: torch.Tensor, on_walk: Callable[[int, DiffWalk], None]) -> None:
        """This rank's agents' walks with ``brain`` at values ``x_leaf (P,)``; ``on_walk(k, walk)`` after each."""
        values, lv = self.params.assign(x_leaf, self.config, self.n_walks)
        rollout(
            self.config,
            self.eye,
            brain,
            self.keys,
            values=values,
            lv_constants=lv,
            options=self.options,
            on_walk=on_walk,
        )

    def __call__(self, x: torch.Tensor, grad: bool = True) -> Evaluation:
        """Loss (and with ``grad`` its gradient w.r.t. ``x (P,)``, summed over all ranks) at values ``x``."""
        t0 = time.perf_counter()
        brain = self._brain.with_mb(MushroomBody.from_snapshot(self._mb0))
        x_leaf = x.detach().to(torch.float64).clone().requires_grad_(grad)
        K, S = self.n_walks, len(self.statistics)
        means = torch.zeros(K, S, dtype=torch.float64)
        sds = torch.zeros_like(means)
        losses = []
        steps = [0]

        def on_walk(k, walk):
            s_local, sums, n, agent_steps = self._sums(k, walk, grad)
            steps[0] += agent_steps
            loss_k, means[k], sds[k] = self.walk_loss(k, sums, n)
            losses.append(loss_k.detach().item() / K)
            if grad:
                (d_sums,) = torch.autograd.grad(loss_k / K, sums)
                if s_local.requires_grad:
                    torch.autograd.backward(s_local, d_sums, retain_graph=True)

        with torch.set_grad_enabled(grad):
            self._rollout(brain, x_leaf, on_walk)
        g = None
        if grad:
            g_local = x_leaf.grad if x_leaf.grad is not None else torch.zeros_like(x_leaf)
            g = self.group.all_reduce_sum(g_local)
        self.n_evaluations += 1
        loss = float(sum(losses))
        if not math.isfinite(loss):
            raise FloatingPointError(f"the loss is not finite ({loss}) at {self.params.as_dict(x)}")
        return Evaluation(loss, g, means, sds, time.perf_counter() - t0, steps[0])

    def jacobian(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The standardised residuals ``r (R,)`` (per walk: the S means, then the S s.d.s; the loss
        is ``sum r^2 / R``) and their Jacobian ``J (R, P)`` w.r.t. ``x``, summed over ranks.

        One rollout and ``2 S`` backward passes per walk (a checkpointed walk recomputes its
        segments for each): the cost of a few iterations, spent once at the optimum.
        """
        brain = self._brain.with_mb(MushroomBody.from_snapshot(self._mb0))
        x_leaf = x.detach().to(torch.float64).clone().requires_grad_(True)
        rows: list[torch.Tensor] = []
        res: list[torch.Tensor] = []

        def on_walk(k, walk):
            s_local, sums, n, _ = self._sums(k, walk, True)
            z, _, _ = self.residuals(k, sums, n)
            d_sums = [torch.autograd.grad(z[j], sums, retain_graph=True)[0] for j in range(z.shape[0])]
            res.append(z.detach())
            if not s_local.requires_grad:
                rows.extend(torch.zeros_like(x_leaf) for _ in d_sums)
            elif walk.vjp is None:
                for d in d_sums:
                    (g,) = torch.autograd.grad(s_local, x_leaf, d, retain_graph=True, allow_unused=True)
                    rows.append(torch.zeros_like(x_leaf) if g is None else g)
            else:  # checkpointed: cotangents on the positions, then one recomputation for all of them
                outs = [walk.xy_m, walk.heading_rad]
                cots = [
                    [
                        torch.zeros_like(o) if g is None else g
                        for g, o in zip(
                            torch.autograd.grad(s_local, outs, d, retain_graph=True, allow_unused=True), outs
                        )
                    ]
                    for d in d_sums
                ]
                for g_in in walk.vjp(cots):
                    pairs = [(x, g) for x, g in zip(walk.inputs, g_in) if g is not None]
                    g_x = (
                        torch.autograd.grad(
                            [x for x, _ in pairs], x_leaf, [g for _, g in pairs], retain_graph=True, allow_unused=True
                        )[0]
                        if pairs
                        else None
                    )
                    rows.append(torch.zeros_like(x_leaf) if g_x is None else g_x)

        self._rollout(brain, x_leaf, on_walk)
        return torch.cat(res), self.group.all_reduce_sum(torch.stack(rows))
