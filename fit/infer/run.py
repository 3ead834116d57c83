"""``run_infer``: simulations -> a trained posterior estimator -> the posterior of the data, checked.

In ``out_dir``: ``simulations.npz`` (+ ``.json``; the training simulations, resumable and
extendable), ``estimator.safetensors`` + ``estimator.json``, ``posterior_samples.npz``,
``posterior_summary.csv``, ``predictive.json`` / ``predictive.csv`` / ``predictive.npz``
(posterior predictive check), ``calibration_simulations.npz`` + ``calibration.json`` (SBC),
``recovery_simulations.npz`` + ``recovery.csv`` / ``recovery.json`` (known constants found again),
``learning_curve.json`` / ``.csv`` (the posterior against the simulation budget),
``figures/pairplot.png``, ``figures/predictive.png``, ``figures/sbc_ranks.png``,
``figures/recovery.png``, ``figures/learning_curve.png``, ``report.md``,
and with tracks ``field_walks.csv``. Every file is plain data (npz read with
``allow_pickle=False``, JSON, CSV, safetensors, PNG): no pickle anywhere.
"""

from __future__ import annotations

import json
import logging
import math
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from fit.infer import diagnostics, estimator, figures
from fit.infer.observation import Observation, observe, simulator_spec
from fit.infer.prior import build_prior
from fit.infer.settings import InferSettings, InferSettingsError
from fit.infer.simulator import (
    CALIBRATION,
    PREDICTIVE,
    RECOVERY,
    TRAIN,
    SimulationStore,
    SimulatorSpec,
    fill,
    population_seed,
    run_many,
)
from neuroant.analysis.report import atomic_write_json, write_csv

LOG = logging.getLogger("neuroant.fit.infer")
LAYOUT = (
    "simulations.npz",
    "simulations.json",
    "calibration_simulations.npz",
    "calibration_simulations.json",
    "recovery_simulations.npz",
    "recovery_simulations.json",
    "recovery.csv",
    "recovery.json",
    "learning_curve.json",
    "learning_curve.csv",
    estimator.WEIGHTS,
    estimator.SIDECAR,
    "posterior_samples.npz",
    "posterior_summary.csv",
    "predictive.json",
    "predictive.csv",
    "predictive.npz",
    "calibration.json",
    "report.md",
    "field_walks.csv",
    "figures/pairplot.png",
    "figures/predictive.png",
    "figures/sbc_ranks.png",
    "figures/recovery.png",
    "figures/learning_curve.png",
)


@dataclass
class InferResult:
    summary: list
    calibration: dict | None
    predictive: dict | None
    timings: dict
    out_dir: Path
    files: dict = field(default_factory=dict)
    notes: list = field(default_factory=list)
    recovery: dict | None = None
    learning_curve: dict | None = None


def _check_out(out: Path, resume: bool, overwrite: bool) -> None:
    present = [p for p in LAYOUT if (out / p).exists()]
    if present and not (resume or overwrite):
        raise InferSettingsError(
            f"--out {out}: holds a previous run ({present[0]}, ...): --resume to continue "
            "it, --overwrite to start afresh"
        )
    if overwrite:
        for p in present:
            (out / p).unlink()
    (out / "figures").mkdir(parents=True, exist_ok=True)


def _gradient_fit(path: str, prior) -> np.ndarray | None:
    if not path:
        return None
    p = Path(path)
    p = p / "summary.json" if p.is_dir() else p
    try:
        best = json.loads(p.read_text(encoding="utf-8"))["best"]
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise InferSettingsError(f"--gradient-fit {path}: not a neuroant fit summary.json ({e})") from None
    return prior.to_z(np.array([float(best.get(n, math.nan)) for n in prior.names]))


def _trained(run: InferRun, train: dict):
    """The estimator: the stored one when resuming the same simulations, else newly trained (and saved)."""
    settings, out = run.settings, run.out
    key = json.dumps(
        [run.key, settings.simulations, settings.estimator.builder(), settings.estimator.training()], sort_keys=True
    )
    if run.resume and (out / estimator.SIDECAR).is_file():
        meta = json.loads((out / estimator.SIDECAR).read_text())
        if meta.get("simulations_key") == key:
            LOG.info("estimator: loaded (same simulations)")
            return estimator.load(out)
    est = estimator.train(
        run.prior, train["z"], train["x"], settings.estimator.builder(), settings.estimator.training(), settings.seed
    )
    estimator.save(est, out, extra={"simulations_key": key})
    return estimator.load(out)  # what is reported is what was saved


@dataclass
class InferRun:
    """One run's context, shared by its steps: the settings, the output folder, the prior, the data,
    the simulator, the store key, where simulations run, and what the steps record."""

    settings: InferSettings
    out: Path
    prior: Any
    obs: Observation
    spec: SimulatorSpec
    key: dict
    workers: int = 1
    scheduler: Any = None
    progress: bool = True
    resume: bool = False
    timings: dict = field(default_factory=dict)  # seconds and rates; None where unmeasured (JSON null)
    notes: list = field(default_factory=list)
    stored_before: dict = field(default_factory=dict)  # per store, the simulations it held at the start
    files: dict = field(default_factory=dict)

    def where(self) -> str:
        """Where the simulations ran, for the report."""
        if self.scheduler is None:
            return f"{self.workers} worker(s)"
        s = self.scheduler
        # an address, a cluster (scheduler_address) or a Client (its scheduler's address)
        address = s if isinstance(s, str) else getattr(s, "scheduler_address", None)
        address = address or getattr(getattr(s, "scheduler", None), "address", "")
        return f"the Dask scheduler {address}".rstrip()

    def simulations(self, name: str, stream: int, n: int) -> dict:
        """Simulations ``0..n-1`` of ``stream`` in ``NAME.npz`` (the stored ones reused on resume;
        how many were stored before: ``self.stored_before[name]``)."""
        store = SimulationStore(self.out / f"{name}.npz", {**self.key, "stream": stream})
        self.stored_before[name] = store.load() if self.resume else 0
        return fill(
            store,
            self.spec,
            self.prior,
            self.settings.seed,
            stream,
            n,
            self.workers,
            self.progress,
            scheduler=self.scheduler,
            batch=self.settings.batch,
        )


def _prepare(settings: InferSettings, out: Path, resume: bool, overwrite: bool, **pool) -> tuple[InferRun, Any]:
    """The run's context (inputs checked, the output folder claimed) and the gradient fit's estimate."""
    model = settings.model_config()
    prior = build_prior(settings.params, settings.walks, model, settings.prior)
    obs = observe(settings, prior, model)
    spec = simulator_spec(settings, obs.statistics, model, prior)
    grad_z = _gradient_fit(settings.gradient_fit, prior)
    _check_out(out, resume, overwrite)
    key = {
        "simulator": spec.key(),
        "prior": prior.to_dict(),
        "seed": settings.seed,
        "dim": prior.dim,
        "x_names": spec.x_names(),
    }
    run = InferRun(settings, out, prior, obs, spec, key, resume=resume, **pool)
    if obs.n_ants and set(obs.n_ants.values()) != {settings.agents}:
        msg = (
            f"{obs.source}: {sorted(set(obs.n_ants.values()))} ant(s) per walk, the simulations {settings.agents} "
            "agents: a mean's and an s.d.'s sampling spread depend on the count, so the posterior is only "
            f"calibrated for --agents equal to the ants per walk"
        )
        warnings.warn(msg, UserWarning, stacklevel=3)
        run.notes.append(msg)
    if obs.rows is not None:
        run.files["field_walks"] = write_csv(out / "field_walks.csv", obs.rows)
    return run, grad_z


def _simulate_training(run: InferRun) -> dict:
    """The training simulations (stored ones reused, more added when the budget grew), timed."""
    n = run.settings.simulations
    t0 = time.perf_counter()
    train = run.simulations("simulations", TRAIN, n)
    new = n - min(run.stored_before["simulations"], n)
    run.timings.update(
        simulations_run=new,
        simulate_s=time.perf_counter() - t0,
        wall_s_per_simulation=float(np.mean(train["wall_s"])),
        cpu_s_per_simulation=float(np.nanmean(train["cpu_s"])) if np.isfinite(train["cpu_s"]).any() else None,
    )
    if new:
        run.timings["simulations_per_hour"] = 3600.0 * new / run.timings["simulate_s"]
    return train


def _check_range(run: InferRun, train: dict) -> None:
    """Refuse observed data (a file) outside every simulation; warn for a synthetic one."""
    obs = run.obs
    outside = diagnostics.outside_simulations(obs.x, train["x"], run.spec.x_names())
    if not outside:
        return
    msg = f"{obs.source}: {len(outside)} statistic(s) outside every simulation: " + "; ".join(outside[:4])
    if obs.is_file:
        raise diagnostics.ObservationError(
            msg + " -- the model cannot produce these walks under the prior "
            "(a wider prior, other parameters, or check the tracks' units)"
        )
    warnings.warn(msg, UserWarning, stacklevel=3)
    LOG.warning(msg)
    run.notes.append(msg + " (the posterior extrapolates there)")


def _posterior(run: InferRun, est, grad_z) -> tuple[list, np.ndarray]:
    """The data's posterior: samples, the summary table and the pairplot."""
    out, prior, obs = run.out, run.prior, run.obs
    z = est.sample(obs.x, run.settings.posterior_samples, seed=run.settings.seed)
    np.savez(
        out / "posterior_samples.npz",
        z=z,
        x=prior.to_x(z),
        names=np.array(prior.names),
        kinds=np.array(prior.kinds),
        observation=obs.x,
    )
    run.files["posterior_samples"] = out / "posterior_samples.npz"
    marks = {k: v for k, v in (("gradient fit", grad_z), ("truth", obs.truth_z)) if v is not None}
    summary = diagnostics.mark_columns(diagnostics.posterior_table(prior, z), prior, z, marks)
    run.files["posterior_summary"] = write_csv(out / "posterior_summary.csv", summary)
    run.files["pairplot"] = figures.pairplot(prior, z, out / "figures" / "pairplot.png", marks)
    return summary, z


def _timed(run: InferRun, name: str, fn, *args):
    t0 = time.perf_counter()
    try:
        return fn(*args)
    finally:
        run.timings[name] = time.perf_counter() - t0


def run_infer(
    settings: InferSettings,
    out_dir: str | Path,
    *,
    workers: int = 1,
    scheduler: Any = None,
    resume: bool = False,
    calibrate: bool = True,
    overwrite: bool = False,
    progress: bool = True,
) -> InferResult:
    """Simulate, train, sample, check and report into ``out_dir`` (module docstring).

    Args:
        settings: the run (:class:`~fit.infer.settings.InferSettings`).
        workers: simulation processes (one torch thread each); 1 runs them in this process.
        scheduler: a Dask scheduler address (``tcp://HOST:8786``), Client or cluster: the simulations
            run on its workers (``workers`` unused); the results are those of ``workers=1``.
        resume: continue a previous run in ``out_dir`` (stored simulations are reused; more are
            added when ``settings.simulations`` grew).
        calibrate: run simulation-based calibration on ``settings.calibration`` held-out simulations.
    """
    from fit.infer.report import write_report

    t_start = time.perf_counter()
    pool = {"workers": workers, "scheduler": scheduler, "progress": progress}
    run, grad_z = _prepare(settings, Path(out_dir), resume, overwrite, **pool)
    train = _simulate_training(run)
    _check_range(run, train)
    est = _timed(run, "train_s", _trained, run, train)
    summary, z = _posterior(run, est, grad_z)
    predictive = _timed(run, "predictive_s", _predictive, run, z) if settings.ppc_draws else None
    held, calibration = None, None
    if calibrate and settings.calibration:
        held, calibration = _timed(run, "calibrate_s", _calibrate, run, est)
    recovery = _timed(run, "recovery_s", _recovery, run, est) if settings.recovery else None
    curve = None
    if settings.learning_curve:
        curve = _timed(run, "learning_curve_s", _learning_curve, run, train, est, held)
    run.timings["total_s"] = time.perf_counter() - t_start
    result = InferResult(summary, calibration, predictive, run.timings, run.out, run.files, run.notes, recovery, curve)
    run.files["report"] = write_report(result, settings, run.prior, run.obs, est, run.where())
    return result


def _calibrate(run: InferRun, est) -> tuple[dict, dict]:
    """SBC on the held-out simulations: ``(held-out simulations, calibration.json's content)``."""
    s = run.settings
    held = run.simulations("calibration_simulations", CALIBRATION, s.calibration)
    ok = np.isfinite(held["x"]).all(1)
    rank = diagnostics.ranks(est, held["z"][ok], held["x"][ok], s.calibration_samples, s.seed + 1)
    calibration = diagnostics.calibration(run.prior.names, rank, s.calibration_samples)
    calibration["nonfinite_dropped"] = int((~ok).sum())
    run.files["calibration"] = atomic_write_json(run.out / "calibration.json", calibration)
    run.files["sbc_ranks"] = figures.rank_histograms(calibration, run.out / "figures" / "sbc_ranks.png")
    return held, calibration


def _recovery(run: InferRun, est) -> dict:
    """``settings.recovery`` synthetic data sets from known constants through the trained estimator."""
    from fit.infer import recovery

    s = run.settings
    sims = run.simulations("recovery_simulations", RECOVERY, s.recovery)
    rows, summary = recovery.recover(est, run.prior, sims["z"], sims["x"], s.recovery_samples, s.seed, RECOVERY)
    summary["posterior_samples"] = s.recovery_samples
    run.files["recovery_csv"] = write_csv(run.out / "recovery.csv", rows)
    run.files["recovery"] = atomic_write_json(run.out / "recovery.json", summary)
    run.files["recovery_figure"] = figures.recovery(run.prior, rows, run.out / "figures" / "recovery.png")
    return summary


def _learning_curve(run: InferRun, train: dict, est, held: dict | None) -> dict:
    """Posterior contraction and held-out loss against the number of training simulations."""
    from fit.infer import learning_curve

    s = run.settings
    key = json.dumps(
        [
            run.key,
            s.simulations,
            s.learning_curve,
            s.estimator.builder(),
            s.estimator.training(),
            s.calibration if held is not None else 0,
        ],
        sort_keys=True,
    )
    path = run.out / "learning_curve.json"
    if run.resume and path.is_file():
        stored = json.loads(path.read_text(encoding="utf-8"))
        if stored.get("key") == key:
            return stored
    data = learning_curve.curve(
        run.prior,
        train,
        est,
        s.learning_curve,
        s.estimator.builder(),
        s.estimator.training(),
        s.seed,
        run.obs.x,
        held,
        min(s.posterior_samples, 2000),
    )
    data["key"] = key
    run.files["learning_curve"] = atomic_write_json(path, data)
    write_csv(run.out / "learning_curve.csv", data["rows"])
    run.files["learning_curve_figure"] = figures.learning_curve(data, run.out / "figures" / "learning_curve.png")
    return data


def _predictive(run: InferRun, z: np.ndarray) -> dict:
    """Simulate the first ``ppc_draws`` posterior draws (fresh population seeds) against the data's
    bands; on resume, the stored draws' walks are reused when the draws and the simulator are the same."""
    settings, spec, prior, obs, out = run.settings, run.spec, run.prior, run.obs, run.out
    M = min(settings.ppc_draws, z.shape[0])
    key = json.dumps(run.key, sort_keys=True)
    per_agent = _stored_predictive(out / "predictive.npz", z[:M], key) if run.resume else None
    if per_agent is None:
        per_agent = np.full((M, settings.walks, len(obs.statistics), settings.agents), np.nan)

        def done(i, _x, agents, _seconds):
            per_agent[i] = agents

        jobs = [(i, prior.to_x(z[i]), population_seed(settings.seed, PREDICTIVE, i)) for i in range(M)]
        run_many(
            spec,
            jobs,
            run.workers,
            done,
            keep_agents=True,
            progress=run.progress,
            desc="predictive",
            scheduler=run.scheduler,
            batch=settings.batch,
        )
        np.savez(
            out / "predictive.npz", per_agent=per_agent, z=z[:M], statistics=np.array(obs.statistics), key=np.array(key)
        )
    check = diagnostics.predictive_check(per_agent, obs.bands, obs.statistics)
    write_csv(out / "predictive.csv", check["per_walk"])
    run.files["predictive"] = atomic_write_json(out / "predictive.json", check)
    figures.predictive_overlay(
        per_agent,
        obs.statistics,
        out / "figures" / "predictive.png",
        field=obs.field,
        bands=None if obs.field else obs.bands,
    )
    return check


def _stored_predictive(path: Path, z: np.ndarray, key: str) -> np.ndarray | None:
    """The stored predictive walks if they were simulated for these draws ``z`` by this simulator."""
    if not path.is_file():
        return None
    try:
        with np.load(path, allow_pickle=False) as f:
            if "key" in f.files and str(f["key"]) == key and np.array_equal(f["z"], z):
                return np.asarray(f["per_agent"])
    except (ValueError, KeyError, OSError):
        return None
    return None
