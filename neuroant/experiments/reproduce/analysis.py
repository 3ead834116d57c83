"""``reproduce``'s analysis: per-walk tables, medians, biological ranges, homing success, comparisons.

Dispatches on what each preset declares (``experiment.stages``, ``control``, ``comparisons``),
never on a preset's name. Output keys are those of ``metrics.json``.
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np

from neuroant.analysis import measures as ms
from neuroant.analysis.circular import initial_heading_table
from neuroant.analysis.homing_failures import closest_approach_m, failure_summary
from neuroant.analysis.statistics import (
    bootstrap_ci,
    describe,
    holm,
    paired_comparison,
    pairwise_paired,
    stars,
)
from neuroant.analysis.targets import load_targets
from neuroant.experiments.reproduce.against_paper import audit_metrics
from neuroant.experiments.reproduce.setup import WALK_LABELS, Preset, Setup, records
from neuroant.experiments.stages import fingerprint
from neuroant.sim.homing import HOMING_TABLE_COLUMNS, HomingResult

HOMING_COLUMNS = HOMING_TABLE_COLUMNS  # homing.csv: the result's own table (HomingResult.table_rows)
# the cue-weight columns (alpha_odour, ...) follow these, named by the records' cues
MEDIAN_KEYS = ("n_steps", "n_scans", "max_distance_m", "area_m2", "tortuosity_rad", "r_mbon_final")
VISION_KEYS = ("tortuosity_rad", "n_scans")


def _weight_columns() -> set[str]:
    """The walk-table columns of every registered cue's weight."""
    from neuroant.brain import cues

    return {cues.get(n).column for n in cues.registered()}


def _medians(rows: list[dict], keys: tuple[str, ...]) -> list[dict]:
    walks = sorted({r["walk"] for r in rows})
    return [{"walk": w, **{k: float(np.median(ms.column(rows, k, w))) for k in keys}} for w in walks]


def _summary(rows: list[dict], keys: tuple[str, ...]) -> dict[str, list[dict]]:
    """Per measure and walk: n, median and quartiles over agents (the report's uncertainty)."""
    walks = sorted({r["walk"] for r in rows})
    return {k: [{"walk": w, **describe(ms.column(rows, k, w))} for w in walks] for k in keys}


def _paired_table(samples: np.ndarray, labels: list[str]) -> list[dict]:
    """Every pair of stages; Holm over the pairs (``p_holm``), stars from the corrected p."""
    out = []
    for p in pairwise_paired(samples, labels=labels, p_adjust="holm"):
        r = p["result"]
        out.append(
            {
                "pair": f"{p['label_i']} vs {p['label_j']}",
                "test": r.test,
                "statistic": r.statistic,
                "p": r.p,
                "effect": r.effect_name,
                "effect_size": r.effect,
                "n": r.n,
                "note": r.note,
                "p_holm": p["p_adj"],
                "stars": p["stars"],
            }
        )
    return out


def paired_row(measure: str, a, b, names: tuple[str, str]) -> dict:
    """One measure compared between paired samples ``a``, ``b`` (agent i = the same seed in both)."""
    r = paired_comparison(a, b)
    da, db = describe(a), describe(b)
    row: dict[str, Any] = {"measure": measure, "n": r.n}
    for name, d in zip(names, (da, db)):
        row.update({f"{name}_median": d["median"], f"{name}_q1": d["q1"], f"{name}_q3": d["q3"]})
    row.update(
        {
            "test": r.test,
            "statistic": r.statistic,
            "p": r.p,
            "effect": r.effect_name,
            "effect_size": r.effect,
            "mean_diff": r.mean_diff,
            "note": r.note,
        }
    )
    return row


def holm_rows(rows: list[dict]) -> list[dict]:
    """Add ``p_holm`` (Holm over ``rows``, one family) and ``stars`` (from it) to each row."""
    for r, pa in zip(rows, holm([r["p"] for r in rows])):
        r["p_holm"], r["stars"] = float(pa), stars(pa)
    return rows


def _per_agent(rows: list[dict], key: str, walk: int | None = None) -> np.ndarray:
    """``key`` per agent (mean over the walks, or of ``walk``), in agent order: the pairing index."""
    agents = sorted({r["agent"] for r in rows})
    return np.array(
        [np.mean([r[key] for r in rows if r["agent"] == a and (walk is None or r["walk"] == walk)]) for a in agents]
    )


def homing_table(h: HomingResult, near_max_m: float) -> ms.HomingSuccess:
    """Success per agent x stage in the near (up to ``near_max_m``), far and all bands."""
    return ms.homing_success_table(
        h.success, h.release_dist_m, near_m=(0.0, near_max_m), far_m=(near_max_m + 1e-9, float("inf"))
    )


def _span(d: list[float]) -> str:
    return f"{d[0]:g} m" if len(d) == 1 else f"{d[0]:g}–{d[-1]:g} m"


def homing_bands(hc) -> dict[str, dict]:
    """Per band (near, far, all): the release distances this run used, its label (derived from
    them, never a fixed "5–8 m") and the distances the step budget cannot reach.

    A release farther than ``max_steps x step_m`` cannot home even on a straight path: its 0%
    says nothing about the agent, so the report labels it unreachable instead.
    """
    d = sorted({float(x) for x in hc.distances_m})
    reach = hc.max_steps * hc.step_m
    near = [x for x in d if x <= hc.near_max_m + 1e-9]
    out = {}
    for band, ds in (("near", near), ("far", [x for x in d if x not in near]), ("all", d)):
        far_off = [x for x in ds if x > reach + 1e-9]
        out[band] = {
            "distances_m": ds,
            "label": f"{band} ({_span(ds)})" if ds else band,
            "unreachable_m": far_off,
            "reachable": bool(ds) and len(far_off) < len(ds),
        }
    return out


def _walk_metrics(rows: list[dict], targets, cue_columns: list[str]) -> dict[str, Any]:
    """Medians per walk, the fraction inside the biological ranges, and the growth checks."""
    pm: dict[str, Any] = {
        "medians": _medians(rows, MEDIAN_KEYS + tuple(cue_columns)),
        "summary": _summary(rows, MEDIAN_KEYS + tuple(cue_columns)),
    }
    inside = {}
    for stat in ("max_distance_m", "area_m2"):
        walks = [w for w in sorted({r["walk"] for r in rows}) if w in targets.walks(stat)]
        frac = targets.fraction_inside(stat, {w: ms.column(rows, stat, w) for w in walks})
        n_in = sum(frac[w] * len(ms.column(rows, stat, w)) for w in walks)
        n_all = sum(len(ms.column(rows, stat, w)) for w in walks)
        inside[stat] = {"by_walk": {str(w): frac[w] for w in walks}, "all": n_in / max(n_all, 1)}
    pm["inside_biological_range"] = inside
    med = pm["medians"]
    pm["checks"] = {
        "max_distance_grows": bool(all(a["max_distance_m"] < b["max_distance_m"] for a, b in zip(med, med[1:]))),
        "area_grows": bool(all(a["area_m2"] < b["area_m2"] for a, b in zip(med, med[1:]))),
        "mbon_falls": bool(all(a["r_mbon_final"] > b["r_mbon_final"] for a, b in zip(med, med[1:]))),
    }
    return pm


def _mean_over_agents(x: np.ndarray) -> np.ndarray:
    """Mean over agents (axis 0) of a band's success table; NaN, without a warning, for a band
    without releases (quick mode's far band: its releases lie within the step budget)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # "mean of empty slice": the NaN is the answer
        return np.nanmean(x, 0)


def _homing(p: Preset, h: HomingResult) -> tuple[dict, list[dict]]:
    """``metrics.presets.<p>.homing`` and the ``homing.csv`` rows (agent x stage x release)."""
    table = homing_table(h, p.model.homing.near_max_m)
    labels = [f"after {WALK_LABELS[s]}" for s in range(table.all.shape[1])]
    bands = ("near", "far", "all")
    out = {
        "success_mean": {band: [float(v) for v in _mean_over_agents(getattr(table, band))] for band in bands},
        "stats": {band: _paired_table(getattr(table, band), labels) for band in bands},
        "success_summary": {band: [describe(getattr(table, band)[:, s]) for s in range(len(labels))] for band in bands},
        "bands": homing_bands(p.model.homing),
        "reach_m": p.model.homing.max_steps * p.model.homing.step_m,
        "compass": p.model.homing.visual_compass,
        "initial_heading": initial_heading_table(
            h.xy_m.numpy().astype(np.float64),
            h.release_dist_m.numpy(),
            p.model.homing.initial_heading_m,
            p.model.homing.step_m,
        ),
        "failures": failure_summary(
            h.success.numpy(),
            h.final_dist_m.numpy(),
            closest_approach_m(h.xy_m.numpy()) if h.closest_dist_m is None else h.closest_dist_m.numpy(),
        ),
    }
    return out, h.table_rows(p.name)


def _paired_effect(treated, control) -> dict:
    """Mean paired difference (treated - control, same agents) with a 95% percentile bootstrap CI
    (10,000 resamples of the agents, a fixed generator: the same run gives the same interval)."""
    d = np.asarray(treated, dtype=np.float64) - np.asarray(control, dtype=np.float64)
    if d.size < 2:
        return {
            "mean": float(d.mean()) if d.size else float("nan"),
            "ci95": [float("nan"), float("nan")],
            "n": int(d.size),
        }
    ci = bootstrap_ci(d, np.mean, 10_000, np.random.default_rng(0))
    return {"mean": ci.estimate, "ci95": [ci.lo, ci.hi], "n": int(d.size)}


def _rotation(payload: dict) -> dict:
    """Inward index, maximum distance and area of the first rotated walk against its control."""
    ctrl = records(payload["control"])
    res = {"angle_deg": payload["angle_deg"], "conditions": {}}
    for after, cond in payload["conditions"].items():
        recs = records(cond)
        k = after  # the first walk in the rotated world (0-based)
        c_rows, r_rows = ms.walk_table(ctrl), ms.walk_table(recs)
        res["conditions"][str(after)] = {
            "label": "naive" if after <= 1 else "experienced",
            "walk": k + 1,
            "inward_index_control": float(np.mean(ms.inward_index(ctrl[k]))),
            "inward_index_rotated": float(np.mean(ms.inward_index(recs[k]))),
            "inward_index_effect": _paired_effect(ms.inward_index(recs[k]), ms.inward_index(ctrl[k])),
            "max_distance_control_m": float(np.median(ms.column(c_rows, "max_distance_m", k + 1))),
            "max_distance_rotated_m": float(np.median(ms.column(r_rows, "max_distance_m", k + 1))),
            "area_control_m2": float(np.median(ms.column(c_rows, "area_m2", k + 1))),
            "area_rotated_m2": float(np.median(ms.column(r_rows, "area_m2", k + 1))),
            # same seeds: agent i of the control and of the rotated world are a pair
            "tests": [
                paired_row("inward_index", ms.inward_index(recs[k]), ms.inward_index(ctrl[k]), ("rotated", "control")),
                *(
                    paired_row(
                        key, _per_agent(r_rows, key, k + 1), _per_agent(c_rows, key, k + 1), ("rotated", "control")
                    )
                    for key in ("max_distance_m", "area_m2")
                ),
            ],
        }
    holm_rows([t for c in res["conditions"].values() for t in c["tests"]])  # one family: the whole table
    return res


def _lean(recs, wind_rad: float) -> dict[str, float]:
    return {str(k + 1): float(np.mean(ms.downwind_lean_m(r, wind_rad))) for k, r in enumerate(recs)}


def _paired_measures(a: list[dict], b: list[dict], labels: tuple[str, str] = ("normal", "reduced")) -> dict[str, dict]:
    """The control's walks (``a``) against the preset's (``b``) per measure: the means, then a paired
    test on each agent's mean over the walks (same seed = same agent), Holm over the measures.
    ``labels`` name the two sides: normal and reduced vision for the paper's comparison, the two
    presets' names for a ``"paired"`` comparison (a model variant against the spec's model)."""
    keys = VISION_KEYS + tuple(k for k in a[0] if k in _weight_columns())
    tests = holm_rows([paired_row(k, _per_agent(a, k), _per_agent(b, k), labels) for k in keys])
    return {
        k: {
            labels[0]: float(np.mean(ms.column(a, k))),
            labels[1]: float(np.mean(ms.column(b, k))),
            **{f: v for f, v in t.items() if f != "measure"},
        }
        for k, t in zip(keys, tests)
    }


def walks_hash(setup: Setup, p: Preset) -> str:
    """16 hex digits of what the preset's walks depend on: its model config and world (not the
    stages). A rotation preset and the walks preset of the same model in the same world share it:
    what pairs them in the side-by-side table, by data, not by name."""
    e = p.experiment
    return fingerprint(
        {"model": p.model.to_dict(), "world": setup.runner.world_name(e.world), "world_seed": e.world_seed}
    )


def control_of(setup: Setup, p: Preset) -> Preset | None:
    """The preset ``p`` is compared with, if it declares one that this run has with walks."""
    q = setup.presets.get(p.experiment.control)
    return q if q is not None and "walks" in q.experiment.stages else None


def analyse(setup: Setup) -> dict:
    """``{"metrics", "walk_rows", "homing_rows"}`` from the finished stages."""
    runner, targets = setup.runner, load_targets()
    metrics: dict[str, Any] = {
        "n_agents": setup.n_agents,
        "seed": setup.seed,
        "quick": setup.quick,
        "world": setup.world_spec or "default",
        "presets": {},
    }
    walk_rows: list[dict] = []
    homing_rows: list[dict] = []
    walked: dict[str, list] = {}
    for p in setup.presets.values():
        if "walks" not in p.experiment.stages:
            continue
        recs = records(runner.load(f"walks-{p.name}"))
        walked[p.name] = recs
        rows = [{"preset": p.name, **r} for r in ms.walk_table(recs)]  # preset first, as in homing.csv
        walk_rows += rows
        cue_cols = ms.cue_columns(recs[0])
        pm = {"walks_hash": walks_hash(setup, p), **_walk_metrics(rows, targets, cue_cols)}
        control = control_of(setup, p)
        if "downwind_lean" in p.experiment.comparisons:
            wind = p.model.lateral_horn.wind_direction_rad
            pm["downwind_lean_m"] = _lean(recs, wind)
            if control is not None:
                pm["baseline_downwind_lean_m"] = _lean(records(runner.load(f"walks-{control.name}")), wind)
        if runner.has(f"homing-{p.name}"):
            pm["homing"], rows_h = _homing(p, HomingResult(**runner.load(f"homing-{p.name}")))
            homing_rows += rows_h
        metrics["presets"][p.name] = pm
    rotations = {
        p.name: {"walks_hash": walks_hash(setup, p), **_rotation(runner.load(f"walks-{p.name}"))}
        for p in setup.presets.values()
        if "rotation" in p.experiment.stages and runner.has(f"walks-{p.name}")
    }
    if rotations:  # the paper's claim reads the first (the spec model's in a run that lists it first)
        metrics["panorama_rotation"] = next(iter(rotations.values()))
        metrics["panorama_rotation_by_preset"] = rotations
    for p in setup.presets.values():
        control = control_of(setup, p)
        if control is None or "walks" not in p.experiment.stages:
            continue
        a = [r for r in walk_rows if r["preset"] == control.name]
        b = [r for r in walk_rows if r["preset"] == p.name]
        if "vision" in p.experiment.comparisons:
            metrics["vision_comparison"] = _paired_measures(a, b)
        if "paired" in p.experiment.comparisons:
            metrics.setdefault("paired_comparisons", {})[p.name] = {
                "control": control.name,
                "measures": _paired_measures(a, b, (control.name, p.name)),
            }
    metrics["audit"] = audit_metrics(walked, {n: setup.presets[n].model for n in walked})
    return {"metrics": metrics, "walk_rows": walk_rows, "homing_rows": homing_rows}
