"""``report.md`` of an inference run: the data, the prior, the posterior table, the checks, the cost."""

from __future__ import annotations

import math

from neuroant.analysis.report import atomic_write_text


def _table(rows: list[dict], cols: list[str], fmt: dict | None = None) -> list[str]:
    fmt = fmt or {}
    out = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for r in rows:
        out.append("| " + " | ".join(fmt.get(c, "{}").format(r[c]) for c in cols) + " |")
    return out


def _recovery(rec: dict) -> list[str]:
    lines = [
        "## Recovery (`recovery.csv`, `recovery.json`, `figures/recovery.png`)",
        "",
        (
            f"{rec['used']} of {rec['datasets']} synthetic data sets simulated at constants drawn from the prior, "
            f"through the trained estimator (amortised: no retraining), {rec['posterior_samples']} draws each: "
            "how often the truth is inside the central 90% interval (calibrated: 0.90; 95% Clopper-Pearson "
            "interval of the rate), and the interval's width over the prior's (in z; 1: nothing learnt)."
        ),
        "",
        "![recovery](figures/recovery.png)",
        "",
    ]
    rows = [
        {
            "parameter": n,
            "inside": v["inside"],
            "ci": "[{:.2f}, {:.2f}]".format(*v["inside_ci95"]) if v["inside_ci95"] else "",
            "width": v["relative_width"],
            "contraction": v["contraction"],
            "identified": v["identified"],
        }
        for n, v in rec["parameters"].items()
    ]
    lines += _table(
        rows,
        ["parameter", "inside", "ci", "width", "contraction", "identified"],
        {"inside": "{:.2f}", "width": "{:.2f}", "contraction": "{:.2f}"},
    )
    ident = [r for r in rows if r["identified"]]
    widths = ", ".join(f"{r['parameter']} {r['width']:.2f}" for r in ident) or "none identified"
    lines += ["", f"Identified in recovery (median contraction >= 0.5), 90% width / prior's: {widths}.", ""]
    return lines


def _learning_curve(lc: dict) -> list[str]:
    rows = lc["rows"]
    lines = [
        "## Learning curve (`learning_curve.csv`, `figures/learning_curve.png`)",
        "",
        (
            "The estimator retrained on the first simulations (nested subsets, the same seed and settings): "
            f"held-out NPE loss -mean log q(z|x) on {lc['held_out']} calibration simulations (lower is better) "
            "and the mean contraction of the data's posterior."
        ),
        "",
        "![learning curve](figures/learning_curve.png)",
        "",
    ]
    lines += _table(
        rows,
        ["simulations", "held_out_loss", "mean_contraction", "epochs"],
        {"held_out_loss": "{:.3f}", "mean_contraction": "{:.2f}"},
    )
    first, last = rows[0], rows[-1]
    d_loss = last["held_out_loss"] - first["held_out_loss"]
    loss = f"the held-out loss changes by {d_loss:+.3f} nats and " if math.isfinite(d_loss) else ""
    change = f"{last['mean_contraction'] - first['mean_contraction']:+.2f}"
    verb = "by" if loss else "changes by"
    line = (
        f"From {first['simulations']} to {last['simulations']} simulations {loss}the mean contraction {verb} {change}"
    )
    note = "" if loss else " (no held-out loss: the calibration was skipped)"
    return [*lines, "", line + note + ".", ""]


def _predictive(p: dict) -> list[str]:
    lines = [
        "## Posterior predictive check (`predictive.csv`, `figures/predictive.png`)",
        "",
        (
            f"{p['draws']} posterior draws x {p['agents']} agents, fresh population seeds: the fraction "
            "of simulated walks inside the data's band mean +/- s.d."
        ),
        "",
    ]
    lines += _table(
        p["per_walk"],
        ["walk", "statistic", "inside", "simulated_mean", "band_lo", "band_hi"],
        {"inside": "{:.2f}", "simulated_mean": "{:.4g}", "band_lo": "{:.4g}", "band_hi": "{:.4g}"},
    )
    inside = ", ".join(f"{s} {v:.2f}" for s, v in p["inside"].items())
    return [*lines, "", f"All walks: {inside}; on every statistic {p['inside_all']:.2f}.", ""]


def _calibration(c: dict) -> list[str]:
    """SBC: per parameter the empirical coverage beside the range a calibrated posterior gives with
    95% probability at this many held-out simulations (binomial quantiles, scipy)."""
    from scipy import stats

    n = c["n_simulations"]
    band = {q: stats.binom.ppf([0.025, 0.975], n, q) / n if n else (float("nan"),) * 2 for q in (0.5, 0.9)}
    lines = [
        "## Calibration (`calibration.json`, `figures/sbc_ranks.png`)",
        "",
        (
            f"Simulation-based calibration on {n} held-out simulations, {c['posterior_samples']} posterior "
            "draws each: per parameter the rank histogram (figure; uniform when calibrated), the empirical "
            "coverage of the central 50% and 90% intervals (a calibrated posterior gives "
            f"[{band[0.5][0]:.2f}, {band[0.5][1]:.2f}] and [{band[0.9][0]:.2f}, {band[0.9][1]:.2f}] with 95% "
            "probability at this count) and a KS test of rank uniformity (its p-value, and Holm's adjusted over "
            "the parameters)."
        ),
        "",
        "![SBC rank histograms](figures/sbc_ranks.png)",
        "",
    ]
    rows = [
        {
            "parameter": k,
            "cov50": v["coverage"]["50%"],
            "cov90": v["coverage"]["90%"],
            "ks": v["ks_pvalue"],
            "ks_holm": v.get("ks_pvalue_holm", float("nan")),
        }
        for k, v in c["parameters"].items()
    ]
    fmt = {"cov50": "{:.2f}", "cov90": "{:.2f}", "ks": "{:.3f}", "ks_holm": "{:.3f}"}
    lines += _table(rows, ["parameter", "cov50", "cov90", "ks", "ks_holm"], fmt)
    return [*lines, ""]


def _cost(t: dict, where: str) -> list[str]:
    rate = f" ({t['simulations_per_hour']:.0f} per hour)" if t.get("simulations_per_hour") else ""
    cost = (
        f"{t.get('simulations_run', 0)} training simulations run now in {t.get('simulate_s', 0):.0f} s on "
        f"{where}{rate}; a simulation took {t.get('wall_s_per_simulation', 0):.2f} s wall, "
        f"{t.get('cpu_s_per_simulation') or float('nan'):.2f} s CPU in its worker; "
        f"training {t.get('train_s', 0):.0f} s; predictive {t.get('predictive_s', 0):.0f} s; calibration "
        f"{t.get('calibrate_s', 0):.0f} s; recovery {t.get('recovery_s', 0):.0f} s; learning curve "
        f"{t.get('learning_curve_s', 0):.0f} s; total {t.get('total_s', 0):.0f} s."
    )
    plain = (
        "Files are plain data: npz (read with allow_pickle=False), CSV, JSON, PNG, and the estimator as "
        "safetensors with a JSON sidecar (its SHA-256, the sbi version, the builder's hyperparameters, the "
        "prior); it is loaded by rebuilding the network from the sidecar, never by unpickling."
    )
    return ["## Cost", "", cost, "", plain, ""]


_MOMENT_WORDS = {"mean": "mean", "sd": "s.d."}


def write_report(result, settings, prior, obs, est, where: str):
    """``report.md`` in ``result.out_dir``: every section the run produced; ``where``: where the simulations ran."""
    lines = [
        "# Posterior of the Learning-Vector constants (neural posterior estimation)",
        "",
        (
            f"Data: {obs.source}; statistics per walk ({' and '.join(_MOMENT_WORDS[m] for m in settings.moments)} "
            f"over ants/agents): {', '.join(obs.statistics)}; walks 1..{settings.walks}."
        ),
        (
            f"Simulator: {settings.agents} agents x {settings.walks} walks a simulation on the batched engine "
            f"({settings.batch} simulations a batch), "
            f"world {settings.world!r}, exact measures. {est.info.get('n_train')} training simulations "
            f"({est.info.get('n_dropped_nonfinite')} dropped: non-finite summaries), "
            f"estimator sbi NPE `{est.builder['model']}` ({est.builder['hidden_features']} hidden, "
            f"{est.builder['num_transforms']} transforms), {est.info.get('epochs')} epochs."
        ),
        "",
        "## Prior",
        "",
        ("Uniform in the prior's coordinates z (z = log x for log-uniform); contraction is measured in z."),
        "",
    ]
    lines += _table(
        [
            {"parameter": n, "kind": k, "low": lo, "high": hi}
            for n, k, lo, hi in zip(prior.names, prior.kinds, prior.low, prior.high)
        ],
        ["parameter", "kind", "low", "high"],
        {"low": "{:.4g}", "high": "{:.4g}"},
    )
    lines += [
        "",
        "## Posterior (`posterior_summary.csv`, `figures/pairplot.png`)",
        "",
        "![pairplot](figures/pairplot.png)",
        "",
    ]
    marks = [c for c in ("gradient_fit", "truth") if result.summary and c in result.summary[0]]
    cols = ["parameter", "median", "q05", "q95", "contraction", "identified"]
    cols += [c for m in marks for c in (m, f"{m}_quantile")]
    fmt = {"median": "{:.4g}", "q05": "{:.4g}", "q95": "{:.4g}", "contraction": "{:.2f}"}
    fmt.update({c: ("{:.2f}" if c.endswith("_quantile") else "{:.4g}") for c in cols[6:]})
    lines += _table(result.summary, cols, fmt)
    if marks:
        lines += [
            "",
            "`*_quantile`: the fraction of posterior draws below the marked value (near 0 or 1: in a tail).",
        ]
    ident = [r["parameter"] for r in result.summary if r["identified"]]
    lines += ["", f"Identified (contraction >= 0.5): {', '.join(ident) if ident else 'none'}.", ""]
    for n in result.notes:
        lines += [f"**Note:** {n}", ""]
    if result.predictive:
        lines += _predictive(result.predictive)
    if result.calibration:
        lines += _calibration(result.calibration)
    if result.recovery:
        lines += _recovery(result.recovery)
    if result.learning_curve:
        lines += _learning_curve(result.learning_curve)
    lines += _cost(result.timings, where)
    return atomic_write_text(result.out_dir / "report.md", "\n".join(lines))
