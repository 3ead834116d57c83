"""The data of an inference: the shipped targets, a targets file, tracked walks, or a synthetic data
set simulated at known constants (``infer.truth``), as one summary vector with its bands."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from fit.infer.settings import InferSettings, InferSettingsError
from fit.infer.simulator import (
    OBSERVATION,
    SimulatorSpec,
    population_seed,
    select_moments,
    simulate_population,
    summarise,
)

DEFAULT_STATISTICS = ("max_distance_m", "area_m2")


@dataclass
class Observation:
    """The data: summary ``x (D,)`` (the settings' moments), per walk and statistic bands ``(K, S, 2)``, the statistics,
    the field's per-walk values (tracks) and where it came from."""

    x: np.ndarray
    bands: np.ndarray
    statistics: tuple
    source: str
    is_file: bool
    field: dict | None = None
    truth_z: np.ndarray | None = None
    rows: list | None = None
    n_ants: dict | None = None


def _stat_arrays(targets, statistics, K: int, source) -> tuple[np.ndarray, np.ndarray]:
    x = np.zeros((K, len(statistics), 2))
    for k in range(K):
        for j, s in enumerate(statistics):
            if (k + 1, s) not in targets.entries:
                raise InferSettingsError(f"{source}: no {s} for walk {k + 1} (--walks needs walks 1..{K})")
            e = targets.entry(k + 1, s)
            x[k, j] = e.mean, e.sd
    bands = np.stack([x[..., 0] - x[..., 1], x[..., 0] + x[..., 1]], -1)
    return x.reshape(-1), bands


def observe(settings: InferSettings, prior, model) -> Observation:
    """The observation of ``settings``: tracks, a targets file (default: the shipped one) or a
    synthetic data set simulated at ``settings.truth``; its summary holds ``settings.moments``."""
    obs = _observe(settings, prior, model)
    return dataclasses.replace(obs, x=select_moments(obs.x, settings.moments))


def _observe(settings: InferSettings, prior, model) -> Observation:
    """:func:`observe` with the full summary (mean and s.d. per walk and statistic)."""
    K = settings.walks
    if settings.truth:
        missing = sorted(set(prior.names) - set(settings.truth))
        if missing or set(settings.truth) - set(prior.names):
            raise InferSettingsError(f"infer.truth must give exactly the parameters {list(prior.names)}")
        truth_x = np.array([float(settings.truth[n]) for n in prior.names])
        statistics = tuple(settings.statistics) or DEFAULT_STATISTICS
        spec = simulator_spec(settings, statistics, model, prior)
        per_agent = simulate_population(spec, truth_x, population_seed(settings.seed, OBSERVATION, 0))
        x = summarise(per_agent)
        m, sd = x.reshape(K, len(statistics), 2)[..., 0], x.reshape(K, len(statistics), 2)[..., 1]
        field_values = {(k + 1, s): per_agent[k, j] for k in range(K) for j, s in enumerate(statistics)}
        return Observation(
            x,
            np.stack([m - sd, m + sd], -1),
            statistics,
            "synthetic (infer.truth)",
            False,
            field_values,
            prior.to_z(truth_x),
        )
    if settings.trajectories:
        from fit.trajectories import TrackOptions, parse_columns, targets_from_tracks

        opts = TrackOptions(
            step_m=settings.track_step_m or model.walks.step_m,
            columns=parse_columns(settings.track_columns),
            nest_xy_m=tuple(settings.nest_xy_m),
        )
        targets, rows = targets_from_tracks(settings.trajectories, seed=settings.seed, options=opts)
        statistics = tuple(s for s in (settings.statistics or targets.statistics) if s in targets.statistics)
        x, bands = _stat_arrays(targets, statistics, K, settings.trajectories)
        field_values = {(k + 1, s): [r[s] for r in rows if r["walk"] == k + 1] for k in range(K) for s in statistics}
        counts = targets.n_ants or {}  # targets_from_tracks always counts the ants
        n_ants = {k: counts[k] for k in range(1, K + 1)}
        return Observation(
            x, bands, statistics, str(settings.trajectories), True, field_values, rows=rows, n_ants=n_ants
        )
    from neuroant.analysis.targets import load_targets

    shipped = load_targets(settings.targets or None)
    statistics = tuple(settings.statistics) or tuple(shipped.statistics)
    x, bands = _stat_arrays(shipped, statistics, K, shipped.path)
    return Observation(x, bands, statistics, str(shipped.path), False)


def simulator_spec(settings: InferSettings, statistics, model, prior) -> SimulatorSpec:
    return SimulatorSpec(
        names=tuple(prior.names),
        walks=settings.walks,
        agents=settings.agents,
        statistics=tuple(statistics),
        model=model.to_dict(),
        world=settings.world or "default",
        world_seed=settings.world_seed,
        moments=tuple(settings.moments),
    )
