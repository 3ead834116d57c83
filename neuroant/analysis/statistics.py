"""Statistics for the paper's comparisons (MODEL.md section 7) and for equivalence tests.

- :func:`paired_comparison`: Shapiro-Wilk on the paired differences, then a paired t-test with
  Cohen's d_z, or a Wilcoxon signed-rank test with r = Z / sqrt(N).
- :func:`pairwise_paired`: the same between every pair (or chosen pairs) of k conditions.
- :func:`tost_paired`, :func:`tost_independent`: two one-sided tests against +/- margin.
- :func:`bootstrap_ci`: percentile bootstrap with an explicit ``numpy.random.Generator``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import torch
from scipy import stats as _st

from neuroant.errors import NeuroantError


class StatisticsError(NeuroantError, ValueError):
    """A statistics input is malformed; the message names it."""


def _vec(x, name: str) -> np.ndarray:
    if isinstance(x, torch.Tensor):
        x = x.detach().cpu().numpy()
    a = np.asarray(x, dtype=np.float64)
    if a.ndim != 1:
        raise StatisticsError(f"{name}: expected a 1-D sample, got shape {a.shape}")
    return a


@dataclass(frozen=True)
class PairedResult:
    """Outcome of :func:`paired_comparison`.

    ``test`` is "paired t", "wilcoxon" or "none" (not testable; ``note`` says why, p is NaN).
    ``statistic`` is t (paired t) or W = min(W+, W-) (Wilcoxon, as scipy reports it); ``z`` is the
    Wilcoxon normal-approximation Z (NaN for the t-test). ``effect_name`` is "cohen_dz" or "r".
    ``mean_diff`` is mean(a - b); a positive effect means a > b.
    """

    test: str
    statistic: float
    p: float
    effect_name: str
    effect: float
    n: int
    shapiro_p: float
    normal: bool | None
    mean_diff: float
    z: float = float("nan")
    note: str = ""

    def as_dict(self) -> dict:
        return dict(self.__dict__)

    def stars(self, alpha: float = 0.05) -> str:
        return stars(self.p, alpha)


def stars(p: float, alpha: float = 0.05) -> str:
    """"***" p < .001, "**" p < .01, "*" p < ``alpha``, "n.s." otherwise or when p is NaN."""
    if not np.isfinite(p) or p >= alpha:
        return "n.s."
    return "***" if p < 1e-3 else "**" if p < 1e-2 else "*"


def _wilcoxon_z(d: np.ndarray) -> float:
    """Normal-approximation Z of the signed-rank statistic W+ (zeros dropped, tie-corrected)."""
    d = d[d != 0]
    n = d.shape[0]
    ranks = _st.rankdata(np.abs(d))
    w_plus = ranks[d > 0].sum()
    mean = n * (n + 1) / 4.0
    _, counts = np.unique(np.abs(d), return_counts=True)
    var = n * (n + 1) * (2 * n + 1) / 24.0 - (counts**3 - counts).sum() / 48.0
    return float((w_plus - mean) / np.sqrt(var)) if var > 0 else float("nan")


def paired_comparison(a, b, alpha: float = 0.05) -> PairedResult:
    """Compare paired samples ``a`` and ``b`` (same length; pair i = same agent).

    Pairs with a NaN in either sample are dropped (the note says how many). With n < 3 pairs,
    or all differences zero, no test is made (p = NaN). Otherwise Shapiro-Wilk on d = a - b: if
    its p > ``alpha`` (normal, and d not constant) a paired t-test, effect d_z = mean(d) / sd(d)
    (ddof 1); else a Wilcoxon signed-rank test (zero differences dropped, scipy's default p),
    effect r = Z / sqrt(N) with N the number of non-zero differences.
    """
    x, y = _vec(a, "a"), _vec(b, "b")
    if x.shape != y.shape:
        raise StatisticsError(f"a and b: paired samples must have equal length, got {x.shape[0]} and {y.shape[0]}")
    if not 0 < alpha < 1:
        raise StatisticsError(f"alpha: expected 0 < alpha < 1, got {alpha}")
    ok = ~(np.isnan(x) | np.isnan(y))
    notes = [f"dropped {int((~ok).sum())} pair(s) with NaN"] if not ok.all() else []
    d = x[ok] - y[ok]
    n = int(d.shape[0])
    nan = float("nan")
    mean_diff = float(d.mean()) if n else nan

    def untestable(why: str) -> PairedResult:
        return PairedResult("none", nan, nan, "none", nan, n, nan, None, mean_diff, nan, "; ".join(notes + [why]))

    if n < 3:
        return untestable(f"n = {n} < 3 pairs: no test")
    if np.all(d == 0):
        return untestable("all differences are zero: no test")
    if np.ptp(d) == 0:
        shapiro_p, normal = nan, False
        notes.append("constant differences: Shapiro-Wilk undefined, Wilcoxon used")
    else:
        shapiro_p = float(_st.shapiro(d).pvalue)
        normal = bool(shapiro_p > alpha)
    if normal:
        t = _st.ttest_rel(x[ok], y[ok])
        dz = float(d.mean() / d.std(ddof=1))
        return PairedResult("paired t", float(t.statistic), float(t.pvalue), "cohen_dz", dz, n,
                            shapiro_p, True, mean_diff, nan, "; ".join(notes))
    w = _st.wilcoxon(d)
    n_nz = int((d != 0).sum())
    if n_nz < n:
        notes.append(f"{n - n_nz} zero difference(s) dropped by the signed-rank test")
    z = _wilcoxon_z(d)
    return PairedResult("wilcoxon", float(w.statistic), float(w.pvalue), "r", z / np.sqrt(n_nz), n,
                        shapiro_p, normal, mean_diff, z, "; ".join(notes))


def pairwise_paired(
    samples, labels: Sequence[str] | None = None, pairs: Sequence[tuple[int, int]] | None = None,
    alpha: float = 0.05, p_adjust: str = "none",
) -> list[dict]:
    """:func:`paired_comparison` between conditions (columns) of ``samples`` ``(n, k)``.

    ``pairs`` defaults to every i < j. ``p_adjust`` is "none" or "holm" (Holm-Bonferroni over
    the tested pairs; the adjusted p is in ``p_adj``). Returns one dict per pair: i, j, labels,
    the :class:`PairedResult` as ``result``, ``p_adj`` and ``stars`` (from ``p_adj``).
    """
    s = samples.detach().cpu().numpy() if isinstance(samples, torch.Tensor) else np.asarray(samples, dtype=np.float64)
    if s.ndim != 2:
        raise StatisticsError(f"samples: expected shape (n, k), got {s.shape}")
    k = s.shape[1]
    labels = [str(i) for i in range(k)] if labels is None else list(labels)
    if len(labels) != k:
        raise StatisticsError(f"labels: expected {k}, got {len(labels)}")
    if pairs is None:
        pairs = [(i, j) for i in range(k) for j in range(i + 1, k)]
    for i, j in pairs:
        if not (0 <= i < k and 0 <= j < k and i != j):
            raise StatisticsError(f"pairs: ({i}, {j}) is not a pair of distinct columns of {k}")
    if p_adjust not in ("none", "holm"):
        raise StatisticsError(f"p_adjust: expected 'none' or 'holm', got {p_adjust!r}")
    res = [paired_comparison(s[:, i], s[:, j], alpha) for i, j in pairs]
    p = np.array([r.p for r in res])
    p_adj = p.copy()
    if p_adjust == "holm":
        fin = np.flatnonzero(np.isfinite(p))
        order = fin[np.argsort(p[fin])]
        m = order.shape[0]
        running = 0.0
        for rank, idx in enumerate(order):
            running = max(running, min(1.0, (m - rank) * p[idx]))
            p_adj[idx] = running
    out = []
    for (i, j), r, pa in zip(pairs, res, p_adj):
        out.append({"i": i, "j": j, "label_i": labels[i], "label_j": labels[j], "result": r,
                    "p_adj": float(pa), "stars": stars(pa, alpha)})
    return out


@dataclass(frozen=True)
class TostResult:
    """Two one-sided tests of |mean difference| < margin.

    ``diff`` is mean(a - b) (paired) or mean(a) - mean(b) (independent); ``ci`` is its
    (1 - 2 alpha) confidence interval (90% at alpha = 0.05), which lies inside (-margin, margin)
    exactly when ``equivalent``. ``p`` = max(p_lower, p_upper).
    """

    diff: float
    se: float
    df: float
    ci: tuple[float, float]
    p_lower: float
    p_upper: float
    p: float
    equivalent: bool
    margin: float
    alpha: float
    n: tuple[int, ...]

    def as_dict(self) -> dict:
        return dict(self.__dict__)


def _tost(diff: float, se: float, df: float, margin: float, alpha: float, n: tuple[int, ...]) -> TostResult:
    if se == 0:  # no spread: the difference is known exactly
        inside = abs(diff) < margin
        p_lo = 0.0 if diff > -margin else 1.0
        p_hi = 0.0 if diff < margin else 1.0
        return TostResult(diff, 0.0, df, (diff, diff), p_lo, p_hi, max(p_lo, p_hi), inside, margin, alpha, n)
    p_lo = float(_st.t.sf((diff + margin) / se, df))  # H0: diff <= -margin
    p_hi = float(_st.t.cdf((diff - margin) / se, df))  # H0: diff >= +margin
    q = float(_st.t.ppf(1 - alpha, df))
    p = max(p_lo, p_hi)
    return TostResult(diff, se, df, (diff - q * se, diff + q * se), p_lo, p_hi, p, bool(p < alpha), margin, alpha, n)


def _check_margin(margin: float, alpha: float) -> None:
    if not margin > 0:
        raise StatisticsError(f"margin: expected > 0, got {margin}")
    if not 0 < alpha < 0.5:
        raise StatisticsError(f"alpha: expected 0 < alpha < 0.5, got {alpha}")


def tost_paired(a, b, margin: float, alpha: float = 0.05) -> TostResult:
    """TOST for paired samples: is |mean(a - b)| < ``margin``? (t on the differences, df n - 1)."""
    _check_margin(margin, alpha)
    x, y = _vec(a, "a"), _vec(b, "b")
    if x.shape != y.shape:
        raise StatisticsError(f"a and b: paired samples must have equal length, got {x.shape[0]} and {y.shape[0]}")
    d = x - y
    if np.isnan(d).any():
        raise StatisticsError("a, b: contain NaN")
    n = d.shape[0]
    if n < 2:
        raise StatisticsError(f"a, b: need at least 2 pairs, got {n}")
    return _tost(float(d.mean()), float(d.std(ddof=1) / np.sqrt(n)), float(n - 1), float(margin), alpha, (n,))


def tost_independent(a, b, margin: float, alpha: float = 0.05, equal_var: bool = False) -> TostResult:
    """TOST for independent samples: is |mean(a) - mean(b)| < ``margin``?

    Welch's standard error and Welch-Satterthwaite df by default; pooled with ``equal_var``.
    """
    _check_margin(margin, alpha)
    x, y = _vec(a, "a"), _vec(b, "b")
    if np.isnan(x).any() or np.isnan(y).any():
        raise StatisticsError("a, b: contain NaN")
    na, nb = x.shape[0], y.shape[0]
    if na < 2 or nb < 2:
        raise StatisticsError(f"a, b: need at least 2 values each, got {na} and {nb}")
    va, vb = x.var(ddof=1), y.var(ddof=1)
    if equal_var:
        sp2 = ((na - 1) * va + (nb - 1) * vb) / (na + nb - 2)
        se, df = np.sqrt(sp2 * (1 / na + 1 / nb)), na + nb - 2.0
    else:
        qa, qb = va / na, vb / nb
        se = np.sqrt(qa + qb)
        df = (qa + qb) ** 2 / (qa**2 / (na - 1) + qb**2 / (nb - 1)) if se > 0 else na + nb - 2.0
    return _tost(float(x.mean() - y.mean()), float(se), float(df), float(margin), alpha, (na, nb))


@dataclass(frozen=True)
class BootstrapCI:
    """Percentile bootstrap interval of ``stat``: ``estimate`` on the sample, ``(lo, hi)``."""

    estimate: float
    lo: float
    hi: float
    level: float
    n_resamples: int


def bootstrap_ci(
    x, stat: Callable[..., np.ndarray], n: int, generator: np.random.Generator, level: float = 0.95
) -> BootstrapCI:
    """Percentile bootstrap confidence interval of ``stat`` over ``n`` resamples of ``x``.

    ``stat`` must reduce along an ``axis`` keyword (``np.mean``, ``np.median``, ...): it is
    called once on the ``(n, len(x))`` array of resamples with ``axis=-1``.
    """
    if not isinstance(generator, np.random.Generator):
        raise StatisticsError(f"generator: expected a numpy.random.Generator, got {type(generator).__name__}")
    v = _vec(x, "x")
    if v.shape[0] < 1 or np.isnan(v).any():
        raise StatisticsError("x: expected a non-empty sample without NaN")
    if not isinstance(n, int) or n < 1:
        raise StatisticsError(f"n: expected an int >= 1, got {n!r}")
    if not 0 < level < 1:
        raise StatisticsError(f"level: expected 0 < level < 1, got {level}")
    idx = generator.integers(0, v.shape[0], size=(n, v.shape[0]))
    boot = np.asarray(stat(v[idx], axis=-1), dtype=np.float64)
    if boot.shape != (n,):
        raise StatisticsError(f"stat: expected {n} values from the resamples, got shape {boot.shape}")
    lo, hi = np.quantile(boot, [(1 - level) / 2, (1 + level) / 2])
    return BootstrapCI(float(np.asarray(stat(v, axis=-1))), float(lo), float(hi), level, n)
