"""Paper-style figures of learning walks and homing tests, saved as PNG.

Every function draws on its own :class:`matplotlib.figure.Figure` (Agg canvas, no pyplot, rc
settings only inside a ``rc_context``), saves atomically and returns the saved path. Output
is deterministic: no random jitter (points are spread evenly), no timestamps in the PNG.
``records`` arguments are sequences of :class:`WalkRecord`, ``records[i]`` = walk ``i + 1``;
``rows`` are :func:`neuroant.analysis.measures.walk_table` rows.
"""

from __future__ import annotations

import functools
import io
from collections.abc import Sequence
from pathlib import Path

import matplotlib
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Patch

from neuroant.analysis import measures as _m
from neuroant.analysis.measures import HeatMap, HomingSuccess, MeasureError
from neuroant.analysis.report import atomic_write_bytes
from neuroant.analysis.statistics import pairwise_paired
from neuroant.analysis.targets import Targets
from neuroant.sim.records import STEP_PIROUETTE, WalkRecord

DPI = 150
WALK_COLORS = ("#1b9e77", "#d95f02", "#7570b3", "#e7298a", "#66a61e", "#e6ab02", "#a6761d", "#666666")
CUE_NAMES = ("odour (α′)", "PI (β′)", "vision (γ′)")
CUE_COLORS = ("#e69f00", "#56b4e9", "#009e73")
CUE_COLUMNS = ("alpha_odour", "beta_pi", "gamma_vision")
GROUP_COLORS = ("#0072b2", "#d55e00")
MBON_LABEL = r"MBON output $r_\mathrm{MBON}$ (novelty)"
_STYLE = {
    "font.size": 8,
    "axes.titlesize": 9,
    "axes.labelsize": 8,
    "legend.fontsize": 7,
    "xtick.labelsize": 7,
    "ytick.labelsize": 7,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "axes.linewidth": 0.8,
    "lines.linewidth": 1.0,
    "savefig.dpi": DPI,
}


def _styled(fn):
    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        with matplotlib.rc_context(_STYLE):
            return fn(*args, **kwargs)

    return wrapper


def _figure(width_in: float, height_in: float) -> Figure:
    fig = Figure(figsize=(width_in, height_in), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Figure, path: str | Path) -> Path:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=DPI, metadata={"Software": None})
    return atomic_write_bytes(path, buf.getvalue())


def _walk_label(labels: Sequence[str] | None, i: int) -> str:
    return labels[i] if labels is not None else f"LW{i + 1}"


def _walk_color(i: int) -> str:
    return WALK_COLORS[i % len(WALK_COLORS)]


def _nest(ax, size: float = 7.0) -> None:
    ax.plot([0.0], [0.0], marker="^", color="black", markersize=size, linestyle="none", zorder=5)


def _spread(n: int, width: float = 0.3) -> np.ndarray:
    return np.zeros(0) if n == 0 else np.linspace(-width / 2, width / 2, n) if n > 1 else np.zeros(1)


def _finite(v) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    return v[np.isfinite(v)]


def _check_records(records: Sequence[WalkRecord]) -> None:
    if len(records) == 0:
        raise MeasureError("records: empty")
    B = records[0].n_agents
    for i, r in enumerate(records):
        if not isinstance(r, WalkRecord):
            raise MeasureError(f"records[{i}]: expected a WalkRecord, got {type(r).__name__}")
        if r.n_agents != B:
            raise MeasureError(f"records[{i}]: {r.n_agents} agents, records[0] has {B}")


def _boxes(ax, data: Sequence[np.ndarray], positions: np.ndarray, color: str, width: float = 0.5,
           points: bool = True) -> None:
    data = [_finite(d) for d in data]
    keep = [i for i, d in enumerate(data) if d.size]
    if keep:
        ax.boxplot([data[i] for i in keep], positions=positions[keep], widths=width, patch_artist=True,
                   showfliers=False, manage_ticks=False,
                   boxprops={"facecolor": color, "alpha": 0.35, "edgecolor": color},
                   medianprops={"color": color, "linewidth": 1.5},
                   whiskerprops={"color": color}, capprops={"color": color})
    if points:
        for i in keep:
            d = np.sort(data[i])
            ax.plot(positions[i] + _spread(d.size, width * 0.6), d, "o", color=color, markersize=2.5,
                    alpha=0.8, zorder=4)


# ----------------------------------------------------------------------------- learning walks


@_styled
def plot_trajectories(records: Sequence[WalkRecord], path: str | Path, agents: Sequence[int] | None = None,
                      walk_labels: Sequence[str] | None = None) -> Path:
    """Grid of trajectories, agents (rows) x walks (columns), pirouettes marked, nest at origin.

    Each walk's column shares one square extent (the farthest point of any shown agent), so the
    agents of a walk are drawn to the same scale.
    """
    _check_records(records)
    agents = list(range(records[0].n_agents)) if agents is None else list(agents)
    W, A = len(records), len(agents)
    fig = _figure(1.9 * W + 0.3, 1.8 * A + 0.5)
    axes = fig.subplots(A, W, squeeze=False)
    for j, rec in enumerate(records):
        xy = rec.xy_m.detach().cpu().numpy()
        sk = rec.step_kind.detach().cpu().numpy()
        n = rec.n_steps.detach().cpu().numpy()
        lim = 1.08 * max(float(np.sqrt((xy[: n[b] + 1, b] ** 2).sum(-1)).max()) for b in agents)
        lim = lim if lim > 0 else 0.01
        for i, b in enumerate(agents):
            ax = axes[i, j]
            p = xy[: n[b] + 1, b]
            ax.plot(p[:, 0], p[:, 1], color=_walk_color(j), linewidth=0.7)
            piro = sk[: n[b] + 1, b] == STEP_PIROUETTE
            ax.plot(p[piro, 0], p[piro, 1], "o", markerfacecolor="none", markeredgecolor="crimson",
                    markersize=4, markeredgewidth=0.9, zorder=4)
            _nest(ax, 5)
            ax.set_xlim(-lim, lim)
            ax.set_ylim(-lim, lim)
            ax.set_aspect("equal")
            if i == 0:
                ax.set_title(_walk_label(walk_labels, j))
            if j == 0:
                ax.set_ylabel(f"agent {b}\ny (m)")
            if i == A - 1:
                ax.set_xlabel("x (m)")
    fig.legend(handles=[Line2D([], [], color="gray", label="path"),
                        Line2D([], [], marker="o", linestyle="none", markerfacecolor="none",
                               markeredgecolor="crimson", label="pirouette"),
                        Line2D([], [], marker="^", linestyle="none", color="black", label="nest")],
               loc="outside lower center", ncols=3, frameon=False)
    return _save(fig, path)


def _mean_band(ax, s: np.ndarray, traces: np.ndarray, color: str, label: str, individual: bool) -> None:
    if individual:
        for tr in traces:
            ax.plot(s, tr, color=color, alpha=0.2, linewidth=0.5)
    mean = traces.mean(0)
    sd = traces.std(0)
    ax.fill_between(s, mean - sd, mean + sd, color=color, alpha=0.25, linewidth=0)
    ax.plot(s, mean, color=color, linewidth=1.5, label=label)


@_styled
def plot_distance_over_steps(records: Sequence[WalkRecord], path: str | Path, n_points: int = 50,
                             walk_labels: Sequence[str] | None = None) -> Path:
    """Distance from the nest over normalised steps, one panel per walk: mean +/- s.d. over agents."""
    _check_records(records)
    W = len(records)
    fig = _figure(2.0 * W + 0.4, 2.2)
    axes = fig.subplots(1, W, squeeze=False)[0]
    for j, rec in enumerate(records):
        s, tr = _m.distance_traces(rec, n_points)
        ax = axes[j]
        _mean_band(ax, s, tr, _walk_color(j), "mean ± s.d.", individual=True)
        ax.set_title(_walk_label(walk_labels, j))
        ax.set_xlabel("normalised step")
        ax.set_xlim(0, 1)
        ax.set_ylim(bottom=0)
    axes[0].set_ylabel("distance from nest (m)")
    axes[0].legend(frameon=False, loc="upper left")
    return _save(fig, path)


@_styled
def plot_measures_vs_targets(rows: Sequence[dict], path: str | Path, targets: Targets | None = None,
                             log_y: bool = True, walk_labels: Sequence[str] | None = None) -> Path:
    """Box plots of maximum distance and area per walk, with the biological target bands shaded."""
    walks = sorted({int(r["walk"]) for r in rows})
    if not walks:
        raise MeasureError("rows: empty")
    fig = _figure(6.0, 2.6)
    axes = fig.subplots(1, 2)
    pos = np.arange(1, len(walks) + 1, dtype=float)
    for ax, (stat, ylabel) in zip(axes, (("max_distance_m", "maximum distance (m)"), ("area_m2", "area (m²)"))):
        data = [_m.column(rows, stat, w) for w in walks]
        if targets is not None and stat in targets.statistics:
            for k, w in enumerate(walks):
                if w in targets.walks(stat):
                    lo, hi = targets.range(w, stat)
                    mean = targets.mean(w, stat)
                    if log_y:
                        lo = max(lo, mean / 20)
                    ax.fill_between([pos[k] - 0.4, pos[k] + 0.4], lo, hi, color="0.6", alpha=0.35, linewidth=0)
                    ax.plot([pos[k] - 0.4, pos[k] + 0.4], [mean, mean], color="0.3", linestyle="--", linewidth=0.9)
        for k in range(len(walks)):
            _boxes(ax, [data[k]], pos[k : k + 1], _walk_color(walks[k] - 1))
        ax.set_xticks(pos, [_walk_label(walk_labels, w - 1) for w in walks])
        ax.set_xlim(0.4, len(walks) + 0.6)
        ax.set_ylabel(ylabel)
        if log_y:
            ax.set_yscale("log")
    handles = [Patch(color="0.6", alpha=0.5, label=r"$\mathit{M.\ bagoti}$ mean ± s.d."),
               Line2D([], [], color="0.3", linestyle="--", label="target mean"),
               Patch(facecolor="white", edgecolor="0.2", label="model (agents)")]
    if targets is None:
        handles = handles[2:]
    axes[0].legend(handles=handles, frameon=False, loc="upper left")
    return _save(fig, path)


@_styled
def plot_mbon_traces(records: Sequence[WalkRecord], path: str | Path, n_points: int = 50,
                     walk_labels: Sequence[str] | None = None) -> Path:
    """r_mbon over normalised steps, one line (mean +/- s.d. over agents) per walk."""
    _check_records(records)
    fig = _figure(3.4, 2.4)
    ax = fig.subplots()
    for j, rec in enumerate(records):
        s, tr = _m.mbon_traces(rec, n_points)
        _mean_band(ax, s, tr, _walk_color(j), _walk_label(walk_labels, j), individual=False)
    ax.set_xlabel("normalised step")
    ax.set_ylabel(MBON_LABEL)
    ax.set_xlim(0, 1)
    ax.legend(frameon=False)
    return _save(fig, path)


@_styled
def plot_mbon_heatmaps(heatmaps: Sequence[HeatMap], path: str | Path, titles: Sequence[str] | None = None,
                       overlays: Sequence[np.ndarray | None] | None = None) -> Path:
    """r_mbon heat maps (one per walk) on a shared colour scale; optional ``(N, 2)`` path overlays."""
    if len(heatmaps) == 0:
        raise MeasureError("heatmaps: empty")
    if overlays is not None and len(overlays) != len(heatmaps):
        raise MeasureError(f"overlays: expected {len(heatmaps)}, got {len(overlays)}")
    vals = np.concatenate([_finite(h.r_mbon.ravel()) for h in heatmaps])
    vmin, vmax = (float(vals.min()), float(vals.max())) if vals.size else (0.0, 1.0)
    W = len(heatmaps)
    fig = _figure(2.3 * W + 0.8, 2.5)
    axes = fig.subplots(1, W, squeeze=False)[0]
    im = None
    for j, h in enumerate(heatmaps):
        ax = axes[j]
        dx = (h.x_m[1] - h.x_m[0]) / 2 if h.x_m.size > 1 else 0.5
        dy = (h.y_m[1] - h.y_m[0]) / 2 if h.y_m.size > 1 else 0.5
        im = ax.imshow(h.r_mbon, origin="lower", cmap="viridis", vmin=vmin, vmax=vmax, interpolation="nearest",
                       extent=(h.x_m[0] - dx, h.x_m[-1] + dx, h.y_m[0] - dy, h.y_m[-1] + dy))
        if overlays is not None and overlays[j] is not None:
            o = np.asarray(overlays[j])
            ax.plot(o[:, 0], o[:, 1], color="white", linewidth=0.5, alpha=0.8)
        ax.set_xlim(h.x_m[0] - dx, h.x_m[-1] + dx)  # overlays may leave the mapped area
        ax.set_ylim(h.y_m[0] - dy, h.y_m[-1] + dy)
        _nest(ax, 5)
        ax.set_title(titles[j] if titles is not None else f"after LW{j + 1}")
        ax.set_xlabel("x (m)")
        ax.set_aspect("equal")
    axes[0].set_ylabel("y (m)")
    fig.colorbar(im, ax=list(axes), label=MBON_LABEL, shrink=0.9)
    return _save(fig, path)


# ----------------------------------------------------------------------------- homing


@_styled
def plot_homing_trajectories(record: WalkRecord, path: str | Path, title: str = "") -> Path:
    """Homing runs of one agent at one stage (``record`` batch = release points).

    Successful runs green, failed ones grey; release points (t = 0) as circles, rings at the
    release distances.
    """
    xy = record.xy_m.detach().cpu().numpy()
    n = record.n_steps.detach().cpu().numpy()
    ok = record.success.detach().cpu().numpy().astype(bool)
    start = xy[0]
    fig = _figure(3.6, 3.6)
    ax = fig.subplots()
    for r in np.unique(np.round(np.hypot(start[:, 0], start[:, 1]), 6)):
        ax.add_patch(Circle((0, 0), r, fill=False, color="0.85", linewidth=0.5))
    for b in range(xy.shape[1]):
        p = xy[: n[b] + 1, b]
        ax.plot(p[:, 0], p[:, 1], color="#1a9850" if ok[b] else "0.55", linewidth=0.6, alpha=0.9)
    ax.plot(start[ok, 0], start[ok, 1], "o", color="#1a9850", markersize=3)
    ax.plot(start[~ok, 0], start[~ok, 1], "o", markerfacecolor="none", markeredgecolor="0.4", markersize=3)
    _nest(ax)
    lim = 1.1 * float(np.abs(xy).max()) or 1.0
    ax.set_xlim(-lim, lim)
    ax.set_ylim(-lim, lim)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(title or f"homing: {int(ok.sum())}/{ok.size} reached the nest")
    ax.legend(handles=[Line2D([], [], color="#1a9850", label="reached nest"),
                       Line2D([], [], color="0.55", label="failed"),
                       Line2D([], [], marker="^", color="black", linestyle="none", label="nest")],
              frameon=False, loc="upper right")
    return _save(fig, path)


@_styled
def plot_success_grid(success, release_xy_m, path: str | Path, stage_labels: Sequence[str] | None = None) -> Path:
    """Release points coloured by success rate over agents, one panel per stage.

    Args:
        success: ``(A, S, R)`` bool (agent, stage, release point).
        release_xy_m: ``(R, 2)`` release positions, metres.
    """
    s = _m._np(success, "success")
    xy = _m._xy(release_xy_m, "release_xy_m")
    if s.ndim != 3 or s.shape[2] != xy.shape[0]:
        raise MeasureError(f"success: expected (A, S, {xy.shape[0]}), got {s.shape}")
    rate = s.mean(0)  # (S, R)
    S = rate.shape[0]
    fig = _figure(2.2 * S + 0.8, 2.5)
    axes = fig.subplots(1, S, squeeze=False)[0]
    lim = 1.15 * float(np.abs(xy).max()) or 1.0
    sc = None
    for k in range(S):
        ax = axes[k]
        sc = ax.scatter(xy[:, 0], xy[:, 1], c=rate[k], cmap="RdYlGn", vmin=0, vmax=1, s=22,
                        edgecolors="0.3", linewidths=0.4)
        _nest(ax, 5)
        ax.set_xlim(-lim, lim)
        ax.set_ylim(-lim, lim)
        ax.set_aspect("equal")
        ax.set_xlabel("x (m)")
        ax.set_title(stage_labels[k] if stage_labels is not None else f"after LW{k + 1}")
    axes[0].set_ylabel("y (m)")
    fig.colorbar(sc, ax=list(axes), label="success rate", shrink=0.9)
    return _save(fig, path)


@_styled
def plot_success_by_stage(table: HomingSuccess, path: str | Path, stage_labels: Sequence[str] | None = None,
                          alpha: float = 0.05) -> Path:
    """Success rate per stage for near / far / all releases: mean +/- s.e.m. over agents, agents as
    dots, and stars (``*`` p < .05, ``**`` < .01, ``***`` < .001) over consecutive stages, and the
    first against the last, whose paired comparison
    (:func:`neuroant.analysis.statistics.paired_comparison`) is significant.
    """
    fig = _figure(6.6, 2.6)
    axes = fig.subplots(1, 3, sharey=True)
    for ax, (band, data) in zip(axes, (("near (1–4 m)", table.near), ("far (5–8 m)", table.far),
                                       ("all", table.all))):
        A, S = data.shape
        pos = np.arange(S, dtype=float)
        labels = [stage_labels[k] if stage_labels is not None else f"LW{k + 1}" for k in range(S)]
        with np.errstate(invalid="ignore"):
            mean = np.array([np.mean(_finite(data[:, k])) if _finite(data[:, k]).size else np.nan for k in range(S)])
            sem = np.array([np.std(_finite(data[:, k]), ddof=1) / np.sqrt(_finite(data[:, k]).size)
                            if _finite(data[:, k]).size > 1 else 0.0 for k in range(S)])
        ax.bar(pos, np.nan_to_num(mean), yerr=sem, color=[_walk_color(k) for k in range(S)], alpha=0.6,
               width=0.65, capsize=2, error_kw={"linewidth": 0.8})
        for k in range(S):
            d = np.sort(_finite(data[:, k]))
            ax.plot(pos[k] + _spread(d.size, 0.35), d, "o", color="0.2", markersize=2)
        pairs = [(k, k + 1) for k in range(S - 1)] + ([(0, S - 1)] if S > 2 else [])
        comps = pairwise_paired(data, labels, pairs=pairs, alpha=alpha) if S > 1 else []
        level = 1.04
        for c in comps:
            if c["stars"] == "n.s.":
                continue
            i, j = c["i"], c["j"]
            ax.plot([pos[i], pos[i], pos[j], pos[j]], [level, level + 0.02, level + 0.02, level], color="0.2",
                    linewidth=0.7)
            ax.text((pos[i] + pos[j]) / 2, level + 0.02, c["stars"], ha="center", va="bottom")
            level += 0.09
        ax.set_xticks(pos, labels)
        ax.set_title(band)
        ax.set_ylim(0, 1.35)
        ax.set_yticks([0, 0.25, 0.5, 0.75, 1.0])
    axes[0].set_ylabel("homing success rate")
    axes[1].set_xlabel("stage (after learning walk)")
    return _save(fig, path)


# ----------------------------------------------------------------------------- cue weights


def _stacked(ax, x: np.ndarray, w: np.ndarray, width: float) -> None:
    bottom = np.zeros(x.shape[0])
    for c in range(3):
        v = np.nan_to_num(w[:, c])
        ax.bar(x, v, width=width, bottom=bottom, color=CUE_COLORS[c], label=CUE_NAMES[c], edgecolor="white",
               linewidth=0.4)
        bottom += v


def _stack_legend(ax) -> None:
    h, lab = ax.get_legend_handles_labels()  # top of the stack first
    ax.legend(h[::-1], lab[::-1], frameon=False, loc="upper left", bbox_to_anchor=(1.0, 1.0))


@_styled
def plot_cue_weights_within_walk(record: WalkRecord, path: str | Path, n_bins: int = 10, title: str = "LW2") -> Path:
    """Normalised cue weights (mean over agents) stacked per normalised-step bin of one walk."""
    cw = _m.cue_weights_by_bin(record.weights, record.active, n_bins)
    centres = (cw.edges[:-1] + cw.edges[1:]) / 2
    fig = _figure(3.6, 2.4)
    ax = fig.subplots()
    _stacked(ax, centres, cw.mean_by_bin, width=0.9 / n_bins)
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1)
    ax.set_xlabel("normalised step")
    ax.set_ylabel("normalised cue weight")
    ax.set_title(title)
    _stack_legend(ax)
    return _save(fig, path)


@_styled
def plot_cue_weights_across_walks(rows: Sequence[dict], path: str | Path,
                                  walk_labels: Sequence[str] | None = None) -> Path:
    """Mean normalised cue weights per walk (mean over agents of each walk's mean), stacked."""
    walks = sorted({int(r["walk"]) for r in rows})
    if not walks:
        raise MeasureError("rows: empty")
    w = np.array([[np.nanmean(_m.column(rows, c, wk).astype(float)) for c in CUE_COLUMNS] for wk in walks])
    fig = _figure(3.4, 2.4)
    ax = fig.subplots()
    x = np.arange(len(walks), dtype=float)
    _stacked(ax, x, w, width=0.6)
    ax.set_xticks(x, [_walk_label(walk_labels, wk - 1) for wk in walks])
    ax.set_ylim(0, 1)
    ax.set_ylabel("normalised cue weight")
    _stack_legend(ax)
    return _save(fig, path)


@_styled
def plot_vision_comparison(rows_a: Sequence[dict], rows_b: Sequence[dict], path: str | Path,
                           labels: tuple[str, str] = ("normal", "reduced vision"),
                           walk_labels: Sequence[str] | None = None) -> Path:
    """Two groups side by side: tortuosity and scans per walk, and cue weights (all walks pooled)."""
    walks = sorted({int(r["walk"]) for r in rows_a} | {int(r["walk"]) for r in rows_b})
    if not walks:
        raise MeasureError("rows_a, rows_b: empty")
    fig = _figure(7.2, 2.6)
    axes = fig.subplots(1, 3)
    x = np.arange(len(walks), dtype=float)
    for ax, key, ylabel in ((axes[0], "tortuosity_rad", "tortuosity (rad / step)"),
                            (axes[1], "n_scans", "pirouettes per walk")):
        for g, rows in enumerate((rows_a, rows_b)):
            _boxes(ax, [_m.column(rows, key, wk).astype(float) for wk in walks], x + (g - 0.5) * 0.38,
                   GROUP_COLORS[g], width=0.32)
        ax.set_xticks(x, [_walk_label(walk_labels, wk - 1) for wk in walks])
        ax.set_ylabel(ylabel)
        ax.set_xlim(-0.6, len(walks) - 0.4)
    xc = np.arange(3, dtype=float)
    for g, rows in enumerate((rows_a, rows_b)):
        _boxes(axes[2], [_m.column(rows, c).astype(float) for c in CUE_COLUMNS], xc + (g - 0.5) * 0.38,
               GROUP_COLORS[g], width=0.32)
    axes[2].set_xticks(xc, [n.split(" ")[0] for n in CUE_NAMES])
    axes[2].set_ylabel("mean normalised cue weight")
    axes[2].set_ylim(0, 1)
    axes[2].set_xlim(-0.6, 2.6)
    fig.legend(handles=[Patch(color=GROUP_COLORS[g], alpha=0.5, label=labels[g]) for g in range(2)],
               loc="outside lower center", ncols=2, frameon=False)
    return _save(fig, path)
