"""``neuroant ringtest``: the paper's ring-attractor hypothesis (spec section 4, last bullet) as an experiment.

The same agents (same seed: the same VPN->KC wiring and the same per-agent random streams) do
their learning walks and the homing test twice, once with the paper's vector-sum fusion and once
with the CX ring attractor (``LearningVectorConfig.fusion = 'ring_attractor'``), whose bump is
shifted by the offset L to give the Learning Vector. The report has four parts:

1. **Static agreement**: two cues, conflict 0..180 deg x weight ratios, the ring's decoded angle
   against the vector sum's (the table of :func:`neuroant.bench.ring.conflict_table`), and where
   the ring turns winner-take-all, by the bench's rule and by a halfway rule (the bump sits
   closer to the stronger cue than to the vector sum: ``ring angle / vector-sum angle < 1/2``).
2. **Step-level agreement**: every recorded step of both populations' walks is replayed
   (teacher-forced: the recorded positions, headings, home vectors and pirouettes, the MB
   re-learning at the same pirouettes), and the same inputs are given to both fusions. The angle
   between their Learning Vectors is the agreement; the replay's own fusion reproduces the
   recorded weights, offsets and novelty exactly (a check in ``ringtest.json``). The ring's
   steering read-out (the CPU1-like comparison of the bump with the compass) is evaluated at each
   step against the population-vector angle the walks use.
3. **Behavioural equivalence**: per walk, maximum distance, area, tortuosity, scans and cue
   weights, and homing success per stage, each tested with a paired TOST (same agents) at a
   margin of ``margin`` (10%) of the vector model's mean, with the 90% confidence interval of
   the difference. The ring population's homing test fuses odour and vision in the ring and
   steers with the read-out (:func:`homing_test_fused`).
4. **What would tell them apart in an ant**: manipulations that create large cue conflicts, the
   panorama rotated about the nest after walk k (vision against PI and odour) and a wind-blown
   odour plume (odour against PI off the wind axis). For each, the rotation's (or plume's)
   effect per agent under each fusion, the difference between the two predictions as an effect
   size, and the sample size a behavioural experiment would need to tell the predictions apart
   (power 0.8 at two-sided alpha 0.05; paired design: each ant its own control; two-sample
   design: treated ants compared between groups), from the noncentral t distribution.

The run is resumable stage by stage (``--resume``, :class:`neuroant.reproduce.StageStore`) and
writes ``figures/*.png``, ``ringtest.json``, ``equivalence.csv`` and ``report.md`` atomically.
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from neuroant import __version__
from neuroant.analysis import measures as ms
from neuroant.analysis.agreement import resultant_ratio, step_disagreement_deg  # noqa: F401 (re-exported)
from neuroant.analysis.figures import (
    plot_equivalence,
    plot_homing,
    plot_paired_trajectories,
    plot_predictions,
    plot_static_sweep,
    plot_step_agreement,
)
from neuroant.analysis.measures import downwind_lean_m, inward_index  # noqa: F401 (re-exported)
from neuroant.analysis.report import Markdown, atomic_write_json, file_digest, write_csv
from neuroant.analysis.statistics import (  # noqa: F401 (power_t_test, required_sample_size: re-exported)
    equivalence_rows,
    power_t_test,
    prediction_row,
    required_sample_size,
)
from neuroant.bench.ring import conflict_table, shift_errors
from neuroant.brain import MushroomBody, RingAttractor
from neuroant.brain.central_complex import wrap_angle
from neuroant.config import ModelConfig, RingAttractorConfig
from neuroant.errors import NeuroantError
from neuroant.presets import load_preset
from neuroant.reproduce import QUICK_OVERRIDES, StageStore
from neuroant.sim.homing import HomingResult, homing_test
from neuroant.sim.records import WalkRecord
from neuroant.sim.replay import StepReplay, replay_walk, replay_walks  # noqa: F401 (re-exported)
from neuroant.sim.walks import (  # noqa: F401
    Brain,
    LearningWalkResult,
    continue_walks,
    run_learning_walks,
)

FUSIONS = {"vector": "vector_sum", "ring": "ring_attractor"}
#: ``--quick``: reproduce's quick configuration (two walks) with a shorter first walk and a homing
#: test whose releases (1-2 m) its 40-step budget can reach; for tests and first looks.
QUICK_OVERRIDES_RINGTEST: dict[str, dict[str, Any]] = {
    "walks": {**QUICK_OVERRIDES["walks"], "first_planned_steps": 40, "first_scan_interval": 10},
    "homing": {**QUICK_OVERRIDES["homing"], "distances_m": [1, 2], "directions_deg": [0, 90, 180, 270]},
}
QUICK_AGENTS = 3
DEFAULT_ROTATIONS_DEG = (90.0, 135.0)
QUICK_ROTATIONS_DEG = (90.0,)
STATIC_RATIOS = (1.0, 1.5, 2.0, 3.0, 4.0, 8.0)
WALK_MEASURES = ("max_distance_m", "area_m2", "tortuosity_rad", "n_scans", "alpha_odour", "beta_pi", "gamma_vision")
HOMING_BANDS = ("all", "near", "far")


class RingTestError(NeuroantError, ValueError):
    """Bad arguments to the ring test (the message names the argument)."""


# ============================================================================================
# Configs
# ============================================================================================


def fusion_configs(base: ModelConfig) -> dict[str, ModelConfig]:
    """``{'vector': ..., 'ring': ...}``: ``base`` with the vector-sum and the ring-attractor fusion."""
    return {name: base.replace(learning_vector={"fusion": fusion}) for name, fusion in FUSIONS.items()}


# ============================================================================================
# 1. Static agreement
# ============================================================================================


def static_sweep(ring_config: RingAttractorConfig | None = None, ratios: Sequence[float] = STATIC_RATIOS,
                 step_deg: float = 5.0) -> dict:
    """Two-cue conflict sweep of the ring against the vector sum.

    Returns ``rows`` (:func:`neuroant.bench.ring.conflict_table`'s rows plus ``attraction`` =
    ring angle / vector-sum angle, 1 = vector sum, 0 = the stronger cue alone, and ``halfway``:
    attraction below 1/2 with an error beyond the ring's sampling tolerance), ``summary`` (per
    ratio: the largest |error| at conflicts <= 90 deg and overall, the first conflict flagged by
    the bench's rule, ``wta_from_deg``, and the first flagged ``halfway``, ``halfway_from_deg``),
    ``wta_threshold_deg`` (the smallest halfway onset over the ratios: from there on, for some
    ratio, the bump sits nearer the stronger cue than the vector sum; None if never),
    ``wta_threshold_bench_rule_deg``, ``shift_errors`` (the offset mechanism: max
    |theta(L) - (theta_H + L)| in deg for L = 0..180 deg) and ``sampling_tolerance_deg`` (their max).

    The bench's rule (error > 15 deg, or the ring within 10 deg of the stronger cue while the
    vector sum is not) flags small angles at high ratios, where both lie within 10 deg of the
    stronger cue, by a hair; the halfway rule is relative to the vector sum and so does not.
    """
    if not ratios or any(not r >= 1.0 for r in ratios):
        raise RingTestError(f"ratios must be a non-empty list of numbers >= 1, got {list(ratios)}")
    ring = RingAttractor(ring_config).double()
    rows = conflict_table(ring, ratios=tuple(float(r) for r in ratios), step_deg=step_deg)
    for r in rows:
        ok = r["defined"] and abs(r["vs_deg"]) > 1e-6
        r["attraction"] = r["ring_deg"] / r["vs_deg"] if ok else None
    shifts = [{"offset_deg": L, "max_error_deg": e} for L, e in shift_errors(ring)]
    tol = max(e["max_error_deg"] for e in shifts)  # the ring's own sampling error (2 pi / N)
    for r in rows:
        r["halfway"] = bool(r["attraction"] is not None and r["attraction"] < 0.5 and abs(r["error_deg"]) > tol)
    summary = []
    for ratio in ratios:
        sub = [r for r in rows if r["ratio"] == float(ratio) and r["defined"]]
        wta = next((r["conflict_deg"] for r in sub if r["wta"]), None)
        half = next((r["conflict_deg"] for r in sub if r["halfway"]), None)
        summary.append({
            "ratio": float(ratio),
            "max_abs_error_deg_upto_90": max(abs(r["error_deg"]) for r in sub if r["conflict_deg"] <= 90.0),
            "max_abs_error_deg": max(abs(r["error_deg"]) for r in sub),
            "wta_from_deg": wta,
            "halfway_from_deg": half,
        })  # fmt: skip
    onsets = [s["halfway_from_deg"] for s in summary if s["halfway_from_deg"] is not None]
    bench = [s["wta_from_deg"] for s in summary if s["wta_from_deg"] is not None]
    return {
        "rows": rows,
        "summary": summary,
        "wta_threshold_deg": min(onsets) if onsets else None,
        "wta_threshold_bench_rule_deg": min(bench) if bench else None,
        "sampling_tolerance_deg": tol,
        "shift_errors": shifts,
        "step_deg": step_deg,
    }


# ============================================================================================
# Walks: continuing a population in another eye
# ============================================================================================


def _bar(progress: bool, desc: str, unit: str, total: int | None = None):
    if not progress:
        return None
    from tqdm.auto import tqdm

    return tqdm(total=total, unit=unit, desc=desc, leave=False)


def replay_check(replay: StepReplay, record: WalkRecord, own: str) -> dict:
    """Largest absolute differences between the replay and the record (0 = bit for bit).

    ``own`` (the fusion the record was walked with) is passed through for the report.
    """
    act = record.active[1:] & (record.step_kind[1:] >= 0)

    def worst(a: torch.Tensor, b: torch.Tensor) -> float:
        return float((a[1:] - b[1:]).abs()[act].max()) if bool(act.any()) else 0.0

    return {"r_mbon": worst(replay.r_mbon, record.r_mbon), "weights_norm": worst(replay.weights_norm, record.weights),
            "offset_rad": worst(replay.offset_rad, record.offset_rad), "fusion": own}


def _percentiles(x: np.ndarray) -> dict:
    if x.size == 0:
        return {"n_steps": 0}
    q = np.percentile(x, [50, 90, 99])
    return {"n_steps": int(x.size), "median_deg": float(q[0]), "p90_deg": float(q[1]), "p99_deg": float(q[2]),
            "max_deg": float(x.max()), "mean_deg": float(x.mean()),
            "frac_above_5deg": float((x > 5).mean()), "frac_above_15deg": float((x > 15).mean())}


def step_agreement(replays: dict[str, list[StepReplay]]) -> dict:
    """Summaries of :func:`step_disagreement_deg` per population, walk, and resultant-ratio bin.

    ``replays`` maps the population (the fusion it walked with) to its walks' replays. Also the
    steering read-out's largest deviation from the ring's Learning-Vector angle on LV steps.
    """
    by_walk, pooled, pooled_r = [], [], []
    steer_max = 0.0
    for pop, reps in replays.items():
        for k, rep in enumerate(reps):
            d = step_disagreement_deg(rep)
            m = ~torch.isnan(d)
            x = d[m].numpy()
            by_walk.append({"population": pop, "walk": k + 1, **_percentiles(x)})
            pooled.append(x)
            pooled_r.append(resultant_ratio(rep)[m].numpy())
            if bool(m.any()):
                s = wrap_angle(rep.steer_heading_rad - rep.theta_lv_rad["ring"]).abs()[m]
                steer_max = max(steer_max, float(torch.rad2deg(s).max()))
    x = np.concatenate(pooled) if pooled else np.zeros(0)
    r = np.concatenate(pooled_r) if pooled_r else np.zeros(0)
    edges = np.array([0.0, 0.25, 0.5, 0.75, 0.9, 1.0 + 1e-9])
    by_r = []
    for lo, hi in zip(edges[:-1], edges[1:]):
        sel = (r >= lo) & (r < hi)
        by_r.append({"resultant_from": float(lo), "resultant_to": float(min(hi, 1.0)), **_percentiles(x[sel])})
    return {"by_walk": by_walk, "all": _percentiles(x), "by_resultant": by_r, "steering_max_deviation_deg": steer_max}


# ============================================================================================
# Homing test with a choice of fusion
# ============================================================================================


def homing_test_fused(
    stage_mbs: list[MushroomBody], eye, config: ModelConfig, keys: torch.Tensor, fusion: str = "vector_sum",
    progress: bool = False,
) -> HomingResult:
    """:func:`neuroant.sim.homing.homing_test` with the odour and vision cues fused by ``fusion``.

    ``'vector_sum'`` is the paper's homing test; ``'ring_attractor'`` feeds theta_O and theta_V
    with weights alpha and gamma into the ring and turns onto its bump with the steering
    read-out (``RingAttractorConfig.steering_gain``).
    """
    if fusion not in FUSIONS.values():
        raise RingTestError(f"fusion must be one of {list(FUSIONS.values())}, got {fusion!r}")
    if len(stage_mbs) == 0:
        raise RingTestError("homing_test_fused needs at least one stage")
    return homing_test(stage_mbs, eye, config, keys, progress=progress, fusion=fusion)


def _homing_table(h: HomingResult, config: ModelConfig) -> ms.HomingSuccess:
    """Success near (up to ``homing.near_max_m``), far and all, as ``reproduce`` bands them."""
    near = config.homing.near_max_m
    return ms.homing_success_table(h.success, h.release_dist_m, near_m=(0.0, near), far_m=(near + 1e-9, float("inf")))


def behavioural_equivalence(rows: dict[str, list[dict]], homing: dict[str, HomingResult] | None,
                            config: ModelConfig, margin_fraction: float = 0.1) -> dict:
    """TOST per measure x walk (walk table rows per fusion) and homing success per band x stage."""
    out = []
    walks = sorted({r["walk"] for r in rows["vector"]})
    for m in WALK_MEASURES:
        for w in walks:
            a, b = ms.column(rows["vector"], m, w).astype(float), ms.column(rows["ring"], m, w).astype(float)
            out.append({"measure": m, "walk": w, **equivalence_rows(a, b, margin_fraction)})
    if homing is not None:
        tables = {f: _homing_table(h, config) for f, h in homing.items()}
        S = tables["vector"].all.shape[1]
        for band in HOMING_BANDS:
            for s in range(S):
                a, b = getattr(tables["vector"], band)[:, s], getattr(tables["ring"], band)[:, s]
                if np.isnan(a).any() or np.isnan(b).any():
                    continue
                out.append({"measure": f"homing_success_{band}", "walk": s + 1, **equivalence_rows(a, b, margin_fraction)})
    verdicts = {}
    for m in dict.fromkeys(r["measure"] for r in out):
        sub = [r for r in out if r["measure"] == m]
        tested = [r for r in sub if r["equivalent"] is not None]
        verdicts[m] = {"equivalent_walks": sum(bool(r["equivalent"]) for r in tested), "tested_walks": len(tested),
                       "walks": len(sub), "all_equivalent": bool(tested) and all(r["equivalent"] for r in tested)}
    return {"margin_fraction": margin_fraction, "alpha": 0.05, "rows": out, "verdicts": verdicts}


# ============================================================================================
# The run: stages, analysis, figures and report
# ============================================================================================


@dataclass
class _Setup:
    out_dir: Path
    n_agents: int
    seed: int
    quick: bool
    world_spec: str | None
    base: ModelConfig
    rotations_deg: tuple[float, ...]
    margin: float
    progress: bool
    eye_factory: Callable[[Any, float], Any]


def _load_world(spec: str | None, config: ModelConfig):
    from neuroant.world import load_world, resolve_world_name

    return load_world(resolve_world_name(spec, config.experiment.world), config.experiment.world_seed)


def _default_eye_factory(world, spacing_m: float, config: ModelConfig):
    from neuroant.vision import WorldView

    return WorldView(world, eye_height_m=config.vision.eye_height_m, grid_spacing_m=spacing_m)


def _rotation_conditions(setup: _Setup) -> list[tuple[float, int]]:
    K = setup.base.walks.n_walks
    after = [int(a) for a in setup.base.experiment.rotate_after_walks if 1 <= int(a) < K]
    return [(float(r), a) for r in setup.rotations_deg for a in after]


def _stages(setup: _Setup, store: StageStore) -> list[tuple[str, Callable[[], Any]]]:
    world_cache: dict[str, Any] = {}

    def eye(spacing: float):
        key = f"{spacing}"
        if key not in world_cache:
            if "world" not in world_cache:
                world_cache["world"] = _load_world(setup.world_spec, setup.base)
            world_cache[key] = setup.eye_factory(world_cache["world"], spacing, setup.base)
        return world_cache[key]

    cfgs = fusion_configs(setup.base)
    walk_eye = lambda: eye(setup.base.vision.grid_spacing_m)  # noqa: E731
    stages: list[tuple[str, Callable[[], Any]]] = []
    for f, cfg in cfgs.items():
        stages.append((f"walks-{f}", lambda cfg=cfg: run_learning_walks(
            cfg, walk_eye(), setup.n_agents, setup.seed, progress=setup.progress)[0].to_payload()))
    for f, cfg in cfgs.items():
        stages.append((f"replay-{f}", lambda f=f, cfg=cfg: [r.to_dict() for r in replay_walks(
            LearningWalkResult.from_payload(store.load(f"walks-{f}")), walk_eye(), cfg, cfgs, progress=setup.progress)]))
    if setup.base.experiment.homing:
        for f, cfg in cfgs.items():
            def homing(f=f, cfg=cfg):
                res = LearningWalkResult.from_payload(store.load(f"walks-{f}"))
                mbs = [MushroomBody.from_snapshot(s) for s in res.mb_snapshots]
                return homing_test_fused(mbs, eye(cfg.homing.grid_spacing_m), cfg, res.keys,
                                         fusion=FUSIONS[f], progress=setup.progress).to_dict()

            stages.append((f"homing-{f}", homing))
    for angle, after in _rotation_conditions(setup):
        for f, cfg in cfgs.items():
            def rotated(f=f, cfg=cfg, angle=angle, after=after):
                base_eye = walk_eye()
                rot = base_eye.rotated(math.radians(angle))
                before = LearningWalkResult.from_payload(store.load(f"walks-{f}"))
                return continue_walks(cfg, lambda k: rot if k >= after else base_eye, before, after,
                                      setup.progress).to_payload()

            stages.append((f"rotation-{angle:g}-after{after}-{f}", rotated))
    for f, cfg in cfgs.items():
        plume = load_preset("asymmetric-odour", cfg)
        stages.append((f"plume-{f}", lambda plume=plume: run_learning_walks(
            plume, walk_eye(), setup.n_agents, setup.seed, progress=setup.progress)[0].to_payload()))
    return stages


def _analyse(setup: _Setup, store: StageStore) -> dict:
    cfgs = fusion_configs(setup.base)
    results = {f: LearningWalkResult.from_payload(store.load(f"walks-{f}")) for f in FUSIONS}
    rows = {f: ms.walk_table(results[f].records) for f in FUSIONS}
    replays = {f: [StepReplay(**d) for d in store.load(f"replay-{f}")] for f in FUSIONS}
    checks = {f: [replay_check(rep, rec, f) for rep, rec in zip(replays[f], results[f].records)] for f in FUSIONS}
    homing = None
    if all(store.has(f"homing-{f}") for f in FUSIONS):
        homing = {f: HomingResult(**store.load(f"homing-{f}")) for f in FUSIONS}
    # same agents: identical random keys and VPN->KC wiring in both populations
    sv, sr = results["vector"].mb_snapshots[0]["state"], results["ring"].mb_snapshots[0]["state"]
    same_agents = bool(torch.equal(results["vector"].keys, results["ring"].keys)
                       and all(torch.equal(sv[n], sr[n]) for n in ("vpn2kc_pre", "vpn2kc_post", "w_vpn2kc")))

    metrics: dict[str, Any] = {
        "settings": {"n_agents": setup.n_agents, "seed": setup.seed, "quick": setup.quick,
                     "world": setup.world_spec or "default", "n_walks": setup.base.walks.n_walks,
                     "ring_attractor": dataclasses.asdict(setup.base.ring_attractor), "margin_fraction": setup.margin,
                     "rotations_deg": list(setup.rotations_deg), "same_agents": same_agents,
                     "version": __version__},
        "static": static_sweep(setup.base.ring_attractor),
        "steps": {**step_agreement(replays), "replay_check": checks},
        "equivalence": behavioural_equivalence(rows, homing, setup.base, setup.margin),
    }
    med = []
    for f in FUSIONS:
        for w in sorted({r["walk"] for r in rows[f]}):
            med.append({"fusion": f, "walk": w, **{m: float(np.median(ms.column(rows[f], m, w))) for m in WALK_MEASURES}})
    metrics["medians"] = med
    if homing is not None:
        metrics["homing"] = {}
        for f, h in homing.items():
            table = _homing_table(h, setup.base)
            # mean success over agents per stage; None for a band without release points (e.g. --quick's far band)
            metrics["homing"][f] = {band: (None if np.isnan(getattr(table, band)).all()
                                           else [float(v) for v in getattr(table, band).mean(0)]) for band in HOMING_BANDS}

    preds = []
    for angle, after in _rotation_conditions(setup):
        treated = {f: LearningWalkResult.from_payload(store.load(f"rotation-{angle:g}-after{after}-{f}")).records[after] for f in FUSIONS}
        control = {f: results[f].records[after] for f in FUSIONS}
        label = "naive" if after <= 1 else "experienced"
        cond = f"panorama rotated {angle:g} deg after LW{after} ({label})"
        for measure, fn in (("inward_index", inward_index), ("max_distance_m", ms.max_distance_batch_m),
                            ("area_m2", lambda r, w=after + 1: ms.area_batch_m2(r, ms.default_area_subsample(w)))):
            preds.append({"condition": cond, "measure": measure, "walk": after + 1,
                          **prediction_row({f: fn(control[f]) for f in FUSIONS}, {f: fn(treated[f]) for f in FUSIONS})})
    wind = load_preset("asymmetric-odour", setup.base).lateral_horn.wind_direction_rad
    plume = {f: LearningWalkResult.from_payload(store.load(f"plume-{f}")) for f in FUSIONS}
    for k in range(setup.base.walks.n_walks):
        for measure, fn in (("downwind_lean_m", lambda r: downwind_lean_m(r, wind)),
                            ("max_distance_m", ms.max_distance_batch_m)):
            preds.append({"condition": "asymmetric odour (wind plume)", "measure": measure, "walk": k + 1,
                          **prediction_row({f: fn(results[f].records[k]) for f in FUSIONS},
                                           {f: fn(plume[f].records[k]) for f in FUSIONS})})
    metrics["predictions"] = {"alpha": 0.05, "power": 0.8, "rows": preds}
    ring_cfg = cfgs["ring"].ring_attractor
    metrics["settings"]["steering_gain"] = ring_cfg.steering_gain
    return {"metrics": metrics, "rows": rows, "results": results, "replays": replays, "homing": homing}


# ---------------------------------------------------------------------------------- report


def _fmt(v, f: str = ".3g") -> str:
    if v is None:
        return "–"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return format(v, f) if math.isfinite(v) else "∞"
    return str(v)


def _verdict(v: dict) -> str:
    if v["tested_walks"] == 0:
        return "not testable (the vector model's value is 0)"
    if v["all_equivalent"]:
        return "equivalent"
    return "equivalent in some walks" if v["equivalent_walks"] else "not shown equivalent"


def _report(setup: _Setup, m: dict, figs: dict[str, str], command: str) -> Path:
    """``report.md``: the run's settings, then one section per part of the test (module docstring)."""
    md = Markdown(setup.out_dir)
    _report_header(md, m, command)
    for section in (_report_static, _report_steps, _report_equivalence, _report_predictions):
        section(md, m, figs, setup.out_dir)
    return md.write(setup.out_dir / "report.md")


def _report_header(md: Markdown, m: dict, command: str) -> None:
    s = m["settings"]
    md.heading("Ring attractor versus vector sum: the paper's neural hypothesis tested")
    md.paragraph(
        f"{s['n_agents']} agents (seed {s['seed']}; both fusions share the MB wiring and the random streams: "
        f"{_fmt(s['same_agents'])}), {s['n_walks']} learning walks, world: {s['world']}"
        f"{' (quick configuration)' if s['quick'] else ''}. Command: `{command}`. "
        f"Computing the {len(m['stage_wall_all_runs_s'])} stages took {sum(m['stage_wall_all_runs_s'].values()):.0f} s "
        f"(this run computed {len(m['stage_wall_s'])} of them; its wall time: {m['wall_time_s']:.0f} s)."
    )


def _report_static(md: Markdown, m: dict, figs: dict[str, str], out: Path) -> None:
    """1. Static agreement: the two-cue sweep and the winner-take-all threshold."""
    st = m["static"]
    md.heading("1. Static agreement", 2)
    eq1 = next(x for x in st["summary"] if x["ratio"] == 1.0) if any(x["ratio"] == 1.0 for x in st["summary"]) else None
    if eq1 is not None:
        md.paragraph(f"Two cues of equal weight, conflicts 0-90 deg: the ring's angle is within "
                     f"{eq1['max_abs_error_deg_upto_90']:.2f} deg of the vector sum's.")
    md.paragraph(
        f"Winner-take-all threshold: from a conflict of {_fmt(st['wta_threshold_deg'])} deg the ring's bump sits nearer "
        f"the stronger cue than the vector sum does (ring angle < 1/2 of the vector-sum angle, with an error beyond the "
        f"ring's {st['sampling_tolerance_deg']:.2f} deg sampling tolerance) for some weight ratio; the bench's rule "
        f"(error > 15 deg, or within 10 deg of the stronger cue while the vector sum is not) flags "
        f"{_fmt(st['wta_threshold_bench_rule_deg'])} deg. Sweep step {st['step_deg']:g} deg. Per ratio:")
    md.table([{"ratio": f"{x['ratio']:g}:1", "max |err| <= 90 deg": x["max_abs_error_deg_upto_90"],
               "max |err|": x["max_abs_error_deg"], "winner-take-all from (deg)": x["halfway_from_deg"],
               "bench rule from (deg)": x["wta_from_deg"]} for x in st["summary"]])
    md.paragraph("Offset mechanism, max |θ(L) − (θ_H + L)| (deg): " + ", ".join(
        f"{e['offset_deg']:g}: {e['max_error_deg']:.2f}" for e in st["shift_errors"]))
    md.image(out / figs["static"], "static sweep")


def _report_steps(md: Markdown, m: dict, figs: dict[str, str], out: Path) -> None:
    """2. Step-level agreement along the replayed walks, and the replay check."""
    s = m["settings"]
    sa = m["steps"]
    md.heading("2. Step-level agreement along the walks", 2)
    a = sa["all"]
    if a["n_steps"]:
        md.paragraph(
            f"Over {a['n_steps']} Learning-Vector steps of both populations, the two fusions' Learning Vectors differ by a "
            f"median {a['median_deg']:.2f} deg (90th percentile {a['p90_deg']:.2f}, 99th {a['p99_deg']:.2f}, max "
            f"{a['max_deg']:.1f}); {a['frac_above_5deg']:.1%} of steps differ by more than 5 deg and "
            f"{a['frac_above_15deg']:.1%} by more than 15 deg. The ring's steering read-out turns onto its bump within "
            f"{sa['steering_max_deviation_deg']:.2g} deg (gain {s['steering_gain']:g})."
        )
    md.table(sa["by_walk"], columns=["population", "walk", "n_steps", "median_deg", "p90_deg", "p99_deg", "max_deg",
                                     "frac_above_5deg"])
    md.paragraph("By the cues' agreement |H| / Σw (low = strong conflict):")
    md.table([r for r in sa["by_resultant"] if r["n_steps"]],
             columns=["resultant_from", "resultant_to", "n_steps", "median_deg", "p90_deg", "max_deg"])
    worst = max((abs(v) for c in sa["replay_check"].values() for x in c for k, v in x.items() if k != "fusion"), default=0.0)
    md.paragraph(f"Replay check: the replayed novelty, weights and offsets match the recorded ones within {worst:.2g}.")
    md.image(out / figs["steps"], "step-level agreement")


def _report_equivalence(md: Markdown, m: dict, figs: dict[str, str], out: Path) -> None:
    """3. Behavioural equivalence: TOST verdicts, the per-walk rows, medians and homing success."""
    eq = m["equivalence"]
    md.heading("3. Behavioural equivalence", 2)
    md.paragraph(f"Paired TOST (same agents), margin ±{eq['margin_fraction']:.0%} of the vector model's mean, "
                 f"α = {eq['alpha']}; CI = 90% interval of ring − vector.")
    md.table([{"measure": k, "equivalent in": f"{v['equivalent_walks']}/{v['tested_walks']}", "verdict": _verdict(v)}
              for k, v in eq["verdicts"].items()])
    md.table([{"measure": r["measure"], "walk/stage": r["walk"], "vector": r["vector_mean"], "ring": r["ring_mean"],
               "diff %": 100 * r["diff_rel"] if r.get("diff_rel") is not None else None,
               "90% CI %": (f"[{100 * r['ci_lo_rel']:.1f}, {100 * r['ci_hi_rel']:.1f}]"
                            if r.get("ci_lo_rel") is not None else "–"),
               "TOST p": r.get("tost_p"), "equivalent": r["equivalent"], "diff p": r.get("difference_p")}
              for r in eq["rows"]])
    md.paragraph("Per-walk medians over agents:")
    md.table(m["medians"])
    if "homing" in m:
        md.paragraph("Homing success (mean over agents) after each walk:")
        md.table([{"fusion": f, "band": band, **{f"after LW{i + 1}": v for i, v in enumerate(vals)}}
                  for f, h in m["homing"].items() for band, vals in h.items() if vals is not None])
    md.image(out / figs["equivalence"], "equivalence")
    md.image(out / figs["trajectories"], "paired trajectories")
    if "homing" in figs:
        md.image(out / figs["homing"], "homing")


def _report_predictions(md: Markdown, m: dict, figs: dict[str, str], out: Path) -> None:
    """4. The manipulations that would tell the fusions apart, and the ants they need."""
    s = m["settings"]
    pr = m["predictions"]
    md.heading("4. What would tell them apart in an ant", 2)
    md.paragraph(
        "Effect of each manipulation per agent (treated − control) under each fusion; d = the difference of the two "
        "predicted effects over their pooled s.d.; n = ants a paired experiment (each ant its own control) would need to "
        f"tell the predictions apart with power {pr['power']} at two-sided α {pr['alpha']}; two-sample n per group "
        "compares the treated measure between groups. ∞ / – = no difference to detect or more than a million."
    )
    md.table([{"condition": r["condition"], "measure": r["measure"], "walk": r["walk"],
               "effect vector": r["effect_vector"], "effect ring": r["effect_ring"], "d": r["d_paired"],
               "n (paired)": r["n_paired"], "d two-sample": r["d_two_sample"],
               "n per group": r["n_two_sample_per_group"], "sim p": r["model_difference_p"]} for r in pr["rows"]])
    md.paragraph("sim p: the two fusions' effects compared on the same simulated agents (paired test); where it is "
                 "not significant, the difference, and so d and n, are poorly determined by this many agents.")
    sig = [r for r in pr["rows"] if r["n_paired"] is not None and r["model_difference_p"] is not None
           and math.isfinite(r["model_difference_p"]) and r["model_difference_p"] < 0.05]
    if sig:
        b = min(sig, key=lambda r: r["n_paired"])
        md.paragraph(f"Most discriminating of the differences significant in the simulation: {b['condition']}, "
                     f"{b['measure']} in LW{b['walk']}: d = {b['d_paired']:.2f}, {b['n_paired']} ants (paired design).")
    else:
        md.paragraph(f"No manipulation's predicted difference between the fusions is significant in this simulation "
                     f"({s['n_agents']} agents, paired, α 0.05).")
    md.image(out / figs["predictions"], "predictions")


def _figures(setup: _Setup, analysis: dict) -> dict[str, str]:
    out = setup.out_dir / "figures"
    m = analysis["metrics"]
    figs = {
        "static": plot_static_sweep(m["static"], out / "static_sweep.png"),
        "steps": plot_step_agreement(analysis["replays"], out / "step_agreement.png"),
        "equivalence": plot_equivalence(m["equivalence"], out / "equivalence.png"),
        "trajectories": plot_paired_trajectories(analysis["results"], out / "paired_trajectories.png",
                                                 agents=list(range(min(setup.n_agents, 3)))),
        "predictions": plot_predictions(m["predictions"], out / "predictions.png"),
    }
    if "homing" in m:
        figs["homing"] = plot_homing(m["homing"], out / "homing_success.png")
    return {k: str(Path(v).relative_to(setup.out_dir)) for k, v in figs.items()}


# ---------------------------------------------------------------------------------- entry point


def run_ringtest(
    out_dir: str | Path = "out/ringtest",
    world: str | None = None,
    n_agents: int | None = None,
    seed: int = 0,
    quick: bool = False,
    resume: bool = False,
    config_path: str | Path | None = None,
    rotations_deg: Sequence[float] | None = None,
    margin: float = 0.1,
    progress: bool = True,
    eye_factory: Callable[[Any, float, ModelConfig], Any] | None = None,
    command: str | None = None,
) -> dict:
    """Run the ring test and write ``figures/``, ``ringtest.json``, ``equivalence.csv``, ``report.md``.

    Args:
        world: a world file, ``'empty'``, or None for the procedural default world.
        n_agents: default 10 (``quick``: 3).
        quick: :data:`QUICK_OVERRIDES_RINGTEST` (2 short walks, a small homing test), 3 agents, one rotation.
        rotations_deg: panorama rotations tested (default 90 and 135 deg), each after the
            config's ``experiment.rotate_after_walks`` walks (1 = naive, 3 = experienced).
        margin: the TOST margin as a fraction of the vector model's mean.
        eye_factory: ``(world, grid_spacing_m, config) -> eye`` (an object with ``amplitudes(xy)``
            and ``rotated(rad)``); default :class:`neuroant.vision.WorldView`. Tests pass a synthetic eye.

    Returns the metrics (also in ``ringtest.json``).
    """
    n_agents = (QUICK_AGENTS if quick else 10) if n_agents is None else n_agents
    if not isinstance(n_agents, int) or n_agents < 2:
        raise RingTestError(f"--agents must be an int >= 2 (paired tests need two agents), got {n_agents!r}")
    if not 0 < margin < 1:
        raise RingTestError(f"--margin must lie in (0, 1), got {margin}")
    if world not in (None, "default", "empty") and not Path(world).is_file():
        raise RingTestError(f"--world {world}: no such file")
    rotations = tuple(float(r) for r in (rotations_deg if rotations_deg else
                                         (QUICK_ROTATIONS_DEG if quick else DEFAULT_ROTATIONS_DEG)))  # fmt: skip
    base = ModelConfig.from_file(config_path) if config_path else ModelConfig()
    if quick:
        base = base.replace(**QUICK_OVERRIDES_RINGTEST)
    base = base.replace(learning_vector={"fusion": "vector_sum"})
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    fingerprint = hashlib.sha256(json.dumps(
        {"config": base.to_dict(), "world": world, "world_digest": None if world in (None, "default", "empty") else file_digest(world), "agents": n_agents,
         "seed": seed, "rotations": rotations,
         "eye": None if eye_factory is None else getattr(eye_factory, "__qualname__", "custom"),
         "version": __version__}, sort_keys=True).encode()).hexdigest()[:16]  # fmt: skip
    store = StageStore(out_dir, fingerprint, resume)
    setup = _Setup(out_dir, n_agents, seed, quick, world, base, rotations, margin, progress,
                   eye_factory or _default_eye_factory)
    stages = _stages(setup, store)
    t0 = time.perf_counter()
    bar = _bar(progress, "ringtest", "stage", len(stages) + 2)
    # each stage's compute time, kept next to the stages so a resumed run still reports them
    times_path = store.dir / "wall_s.json"
    times = json.loads(times_path.read_text()) if resume and times_path.exists() else {}
    times = {k: v for k, v in times.items() if store.has(k)}
    stage_wall: dict[str, float] = {}
    for name, fn in stages:
        if bar is not None:
            bar.set_postfix_str(name)
        if not store.has(name):
            t1 = time.perf_counter()
            store.run(name, fn)
            stage_wall[name] = times[name] = time.perf_counter() - t1
            atomic_write_json(times_path, times)
        if bar is not None:
            bar.update(1)
    analysis = _analyse(setup, store)
    metrics = analysis["metrics"]
    write_csv(out_dir / "equivalence.csv", metrics["equivalence"]["rows"])
    figs = _figures(setup, analysis)
    if bar is not None:
        bar.update(1)
    metrics["figures"] = figs
    metrics["wall_time_s"] = time.perf_counter() - t0
    metrics["stage_wall_s"] = stage_wall
    metrics["stage_wall_all_runs_s"] = times
    metrics["command"] = command or _command(world, n_agents, out_dir, seed, quick)
    atomic_write_json(out_dir / "ringtest.json", metrics)
    _report(setup, metrics, figs, metrics["command"])
    if bar is not None:
        bar.update(1)
        bar.close()
    return metrics


def _command(world, n_agents, out_dir, seed, quick) -> str:
    parts = ["neuroant ringtest"]
    if world:
        parts.append(f"--world {world}")
    parts += [f"--agents {n_agents}", f"--out {out_dir}", f"--seed {seed}"]
    if quick:
        parts.append("--quick")
    return " ".join(parts)


def _cmd_ringtest(args: argparse.Namespace) -> int:
    torch.set_num_threads(args.threads)
    m = run_ringtest(
        out_dir=args.out, world=args.world, n_agents=args.agents, seed=args.seed, quick=args.quick,
        resume=args.resume, config_path=args.config, rotations_deg=args.rotation_deg, margin=args.margin,
        progress=not args.no_progress,
    )  # fmt: skip
    eq = m["equivalence"]["verdicts"]
    print(f"wrote {Path(args.out) / 'report.md'}; winner-take-all threshold: {_fmt(m['static']['wta_threshold_deg'])} deg")
    for k, v in eq.items():
        print(f"  TOST {k}: {_verdict(v)} ({v['equivalent_walks']}/{v['tested_walks']} walks or stages)")
    return 0


def add_parser(subparsers, name: str = "ringtest", help: str = "compare vector-sum and ring-attractor fusion"):
    """Register ``neuroant ringtest`` on an ``argparse`` subparsers object; returns the parser."""
    p = subparsers.add_parser(name, help=help, description=(
        "The paper's ring-attractor hypothesis as an experiment: the same agents walk and home with vector-sum and "
        "with ring-attractor fusion; writes figures, ringtest.json, equivalence.csv and report.md to --out."))
    p.add_argument("--world", default=None, help="world file; default: the built-in world (World.mat: the paper's)")
    p.add_argument("--agents", type=int, default=None, help="agents (default 10; --quick: 3)")
    p.add_argument("--out", default="out/ringtest", help="output directory")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--quick", action="store_true", help="a small configuration: first looks and tests")
    p.add_argument("--resume", action="store_true", help="continue an interrupted run from its last finished stage")
    p.add_argument("--config", default=None, help="a TOML config to start from (e.g. a fitted config)")
    p.add_argument("--rotation-deg", type=float, action="append", default=None,
                   help="panorama rotation to test (repeatable; default 90 and 135)")
    p.add_argument("--margin", type=float, default=0.1, help="TOST margin as a fraction of the vector model's mean")
    p.add_argument("--threads", type=int, default=1, help="torch threads")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.set_defaults(func=_cmd_ringtest)
    return p
