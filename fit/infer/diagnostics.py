"""What a posterior says and whether to trust it: the summary table, simulation-based calibration,
the posterior predictive check, and whether the data lie inside what the model can produce.

- :func:`posterior_table`: per parameter the median and the 5% / 95% quantiles (natural units),
  **contraction** ``1 - var_post / var_prior`` (in the prior's coordinates: of ``log x`` for a
  log-uniform prior) and ``identified = contraction >= 0.5``.
- :func:`calibration`: simulation-based calibration (Talts et al. 2018) on held-out simulations
  with ``sbi.diagnostics.run_sbc``: the rank of each true value among ``L`` posterior draws is
  uniform on ``0..L`` for a calibrated posterior. From the ranks, the empirical coverage of the
  central 50% and 90% intervals (the truth's rank fraction inside ``[(1 - q)/2, (1 + q)/2]``) and
  a Kolmogorov-Smirnov test of uniformity (``scipy.stats.kstest``) per parameter.
- :func:`predictive_check`: the walks of posterior draws against the data's bands ``mean +/- sd``.
- :func:`outside_simulations`: the observed summaries outside the range of the simulations.
"""

from __future__ import annotations

import warnings

import numpy as np

from neuroant.errors import NeuroantError

IDENTIFIED = 0.5
COVERAGE_LEVELS = (0.5, 0.9)


class ObservationError(NeuroantError, ValueError):
    """The observed statistics lie outside what the model produces under the prior; the message names the file."""


def mark_columns(rows: list[dict], prior, z: np.ndarray, marks: dict) -> list[dict]:
    """``rows`` with, per mark (``name -> z (P,)``, e.g. the gradient fit's estimate), its value in
    natural units and its posterior quantile (the fraction of draws below it: near 0 or 1, the
    mark lies in a tail of the posterior). Column names: ``gradient_fit``, ``gradient_fit_quantile``."""
    out = [dict(r) for r in rows]
    for name, mz in marks.items():
        col = name.replace(" ", "_")
        mx = prior.to_x(np.asarray(mz, dtype=float)[None, :])[0]
        for j, r in enumerate(out):
            finite = bool(np.isfinite(mz[j]))
            r[col] = float(mx[j]) if finite else float("nan")
            r[f"{col}_quantile"] = float(np.mean(z[:, j] < mz[j])) if finite else float("nan")
    return out


def posterior_table(prior, z: np.ndarray) -> list[dict]:
    """``z (n, P)`` posterior draws in prior coordinates -> one row per parameter."""
    x = prior.to_x(z)
    var_prior = prior.variance_z()
    rows = []
    for j, name in enumerate(prior.names):
        contraction = 1.0 - float(np.var(z[:, j], ddof=1)) / float(var_prior[j])
        q05, q50, q95 = np.quantile(x[:, j], [0.05, 0.5, 0.95])
        rows.append(
            {
                "parameter": name,
                "prior": f"{prior.kinds[j]} [{prior.low[j]:.4g}, {prior.high[j]:.4g}]",
                "median": float(q50),
                "q05": float(q05),
                "q95": float(q95),
                "contraction": contraction,
                "identified": bool(contraction >= IDENTIFIED),
            }
        )
    return rows


def ranks(estimator, z_true: np.ndarray, x: np.ndarray, n_samples: int, seed: int) -> np.ndarray:
    """``(n, P)`` SBC ranks of held-out truths ``z_true (n, P)`` given their summaries ``x (n, D)``."""
    import torch
    from sbi.diagnostics import run_sbc

    from fit.infer.estimator import seeded

    with seeded(seed), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r, _ = run_sbc(
            torch.tensor(z_true, dtype=torch.float32),
            estimator.condition(x),
            estimator.posterior(),
            num_posterior_samples=n_samples,
            show_progress_bar=False,
        )
    return r.numpy().astype(np.int64)


def calibration(names, rank: np.ndarray, n_samples: int) -> dict:
    """Coverage and uniformity from SBC ranks ``(n, P)`` out of ``n_samples`` draws."""
    from scipy import stats

    frac = rank / n_samples
    out: dict = {"n_simulations": int(rank.shape[0]), "posterior_samples": int(n_samples), "parameters": {}}
    for j, name in enumerate(names):
        cov = {
            f"{int(q * 100)}%": float(((frac[:, j] >= (1 - q) / 2) & (frac[:, j] <= (1 + q) / 2)).mean())
            for q in COVERAGE_LEVELS
        }
        ks = stats.kstest((rank[:, j] + 0.5) / (n_samples + 1), "uniform")
        out["parameters"][name] = {"coverage": cov, "ks_pvalue": float(ks.pvalue), "ranks": rank[:, j].tolist()}
    # one KS test per parameter: Holm's adjustment keeps the family's error rate at 0.05
    from statsmodels.stats.multitest import multipletests

    params = out["parameters"].values()
    holm = multipletests([p["ks_pvalue"] for p in params], method="holm")[1] if names else []
    for p, adjusted in zip(params, holm):
        p["ks_pvalue_holm"] = float(adjusted)
    return out


def predictive_check(per_agent: np.ndarray, bands: np.ndarray, statistics) -> dict:
    """Walks of posterior draws inside the data's bands.

    Args:
        per_agent: ``(M, K, S, N)`` measures of ``N`` agents' walks for ``M`` posterior draws.
        bands: ``(K, S, 2)`` the data's band ``(mean - sd, mean + sd)`` per walk and statistic.
    Returns ``{"per_walk": [{walk, statistic, inside, simulated_mean, simulated_sd}], "inside":
    {statistic: fraction of all walks}, "inside_all": fraction inside on every statistic}``.
    """
    lo, hi = bands[None, :, :, 0, None], bands[None, :, :, 1, None]
    inside = (per_agent >= lo) & (per_agent <= hi)
    finite = np.isfinite(per_agent)
    rows = []
    M, K, _, N = per_agent.shape
    for k in range(K):
        for j, s in enumerate(statistics):
            v = per_agent[:, k, j][finite[:, k, j]]
            rows.append(
                {
                    "walk": k + 1,
                    "statistic": s,
                    "inside": float(inside[:, k, j][finite[:, k, j]].mean()),
                    "band_lo": float(bands[k, j, 0]),
                    "band_hi": float(bands[k, j, 1]),
                    "simulated_mean": float(v.mean()),
                    "simulated_sd": float(v.std(ddof=1)),
                }
            )
    per_stat = {s: float(inside[:, :, j].mean()) for j, s in enumerate(statistics)}
    return {
        "draws": int(M),
        "agents": int(N),
        "per_walk": rows,
        "inside": per_stat,
        "inside_all": float(inside.all(axis=2).mean()),
    }


def outside_simulations(x_obs: np.ndarray, x_sims: np.ndarray, names) -> list[str]:
    """The summaries of ``x_obs (D,)`` outside ``[min, max]`` of the simulations ``(n, D)``, described."""
    ok = np.isfinite(x_sims).all(1)
    lo, hi = np.nanmin(x_sims[ok], 0), np.nanmax(x_sims[ok], 0)
    return [f"{n} = {v:.4g} outside [{a:.4g}, {b:.4g}]" for n, v, a, b in zip(names, x_obs, lo, hi) if not a <= v <= b]
