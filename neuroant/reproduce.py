"""``neuroant reproduce``: the paper's experiments (spec section 8) as figures, tables and a report.

The run is a list of stages: the learning walks of each preset, the homing tests, the MBON heat
maps, then analysis, figures and the report. Each finished stage is saved to
``DIR/stages/<name>.pt`` and recorded in ``DIR/state.json``; every file is written to a
temporary name and renamed, so an interrupt never leaves a half-written file that looks
finished, and ``--resume`` continues from the last finished stage with the same result as an
uninterrupted run.
"""

from __future__ import annotations

import hashlib
import json
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np
import torch

from neuroant import __version__
from neuroant.analysis import figures as fig
from neuroant.analysis import measures as ms
from neuroant.analysis.report import (
    Markdown,
    atomic_write_bytes,
    atomic_write_json,
    file_digest,
    write_csv,
)
from neuroant.analysis.statistics import pairwise_paired
from neuroant.analysis.targets import load_targets
from neuroant.brain import MushroomBody
from neuroant.config import ModelConfig
from neuroant.errors import NeuroantError
from neuroant.presets import PRESETS, load_preset
from neuroant.sim.homing import HomingResult, homing_test
from neuroant.sim.records import WalkRecord
from neuroant.sim.walks import run_learning_walks
from neuroant.vision import WorldView
from neuroant.world import World, load_world, resolve_world_name

#: Overrides of ``--quick``: a small configuration for tests and first looks.
QUICK_OVERRIDES: dict[str, dict[str, Any]] = {
    "walks": {"n_walks": 2},
    "homing": {"distances_m": [1, 2, 5, 6], "directions_deg": [0, 90, 180, 270], "max_steps": 40},
}
QUICK_AGENTS = 3
WALK_LABELS = ("LW1", "LW2", "LW3", "LW4", "LW5", "LW6", "LW7", "LW8")


class ReproduceError(NeuroantError, ValueError):
    """Bad arguments to ``reproduce`` or an output directory that cannot be resumed."""


# --------------------------------------------------------------------------------------------
# Stage bookkeeping
# --------------------------------------------------------------------------------------------


class StageStore:
    """Finished stages of one run, saved atomically under ``out_dir/stages``."""

    def __init__(self, out_dir: Path, fingerprint: str, resume: bool):
        self.dir = out_dir / "stages"
        self.dir.mkdir(parents=True, exist_ok=True)
        self.state_path = out_dir / "state.json"
        self.fingerprint = fingerprint
        self.done: dict[str, str] = {}
        if resume and self.state_path.exists():
            state = json.loads(self.state_path.read_text())
            if state.get("fingerprint") != fingerprint:
                raise ReproduceError(
                    f"{out_dir} holds a run with other settings; use another --out or run without --resume"
                )
            self.done = {k: v for k, v in state.get("done", {}).items() if (self.dir / v).exists()}
        self._write_state()

    def _write_state(self) -> None:
        atomic_write_json(self.state_path, {"fingerprint": self.fingerprint, "done": self.done, "version": __version__})

    def has(self, name: str) -> bool:
        return name in self.done

    def load(self, name: str) -> Any:
        return torch.load(self.dir / self.done[name], weights_only=False)

    def save(self, name: str, payload: Any) -> None:
        import io

        buf = io.BytesIO()
        torch.save(payload, buf)
        fname = f"{name}.pt"
        atomic_write_bytes(self.dir / fname, buf.getvalue())
        self.done[name] = fname
        self._write_state()

    def run(self, name: str, fn: Callable[[], Any]) -> Any:
        if self.has(name):
            return self.load(name)
        payload = fn()
        self.save(name, payload)
        return payload


# --------------------------------------------------------------------------------------------
# Experiment set-up
# --------------------------------------------------------------------------------------------


@dataclass
class Setup:
    out_dir: Path
    n_agents: int
    seed: int
    quick: bool
    world_spec: str | None
    configs: dict[str, ModelConfig]
    progress: bool


def _load_world(spec: str | None, config: ModelConfig) -> World:
    return load_world(resolve_world_name(spec, config.experiment.world), config.experiment.world_seed)


def _eye(world: World, config: ModelConfig, spacing: float | None = None) -> WorldView:
    s = config.vision.grid_spacing_m if spacing is None else spacing
    return WorldView(world, eye_height_m=config.vision.eye_height_m, grid_spacing_m=s)


def _records(payload: dict) -> list[WalkRecord]:
    return [WalkRecord.from_dict(d) for d in payload["records"]]


def _mbs(config: ModelConfig, payload: dict) -> list[MushroomBody]:
    return [MushroomBody.from_snapshot(s) for s in payload["mb_snapshots"]]


def _same_model(a: ModelConfig, b: ModelConfig) -> bool:
    da, db = a.to_dict(), b.to_dict()
    da.pop("experiment"), db.pop("experiment")
    return da == db


# --------------------------------------------------------------------------------------------
# Stages
# --------------------------------------------------------------------------------------------


def _stage_walks(setup: Setup, preset: str) -> dict:
    cfg = setup.configs[preset]
    world = _load_world(setup.world_spec, cfg)
    result, _ = run_learning_walks(cfg, _eye(world, cfg), setup.n_agents, setup.seed, progress=setup.progress)
    return result.to_payload()


def _stage_rotation(setup: Setup, store: StageStore, preset: str) -> dict:
    """Rotated-panorama conditions plus their unrotated control (the same agents and seed)."""
    cfg = setup.configs[preset]
    world = _load_world(setup.world_spec, cfg)
    eye = _eye(world, cfg)
    base = setup.configs.get("baseline")
    if base is not None and _same_model(base, cfg) and store.has("walks-baseline"):
        control = store.load("walks-baseline")
    else:
        control = run_learning_walks(cfg, eye, setup.n_agents, setup.seed, progress=setup.progress)[0].to_payload()
    angle = math.radians(cfg.experiment.rotate_world_deg)
    conditions = {}
    for after in cfg.experiment.rotate_after_walks:
        after = int(after)
        if after >= cfg.walks.n_walks:
            continue  # no walk left to see the rotated world (e.g. --quick's two walks)
        result, _ = run_learning_walks(
            cfg, eye, setup.n_agents, setup.seed, progress=setup.progress,
            eye_for_walk=lambda k, after=after: eye.rotated(angle) if k >= after else eye,
        )
        conditions[after] = result.to_payload()
    return {"control": control, "conditions": conditions, "angle_deg": cfg.experiment.rotate_world_deg}


def _stage_homing(setup: Setup, store: StageStore, preset: str) -> dict:
    cfg = setup.configs[preset]
    walks = store.load(f"walks-{preset}")
    world = _load_world(setup.world_spec, cfg)
    eye = _eye(world, cfg, spacing=cfg.homing.grid_spacing_m)
    res = homing_test(_mbs(cfg, walks), eye, cfg, walks["keys"], progress=setup.progress)
    return res.to_dict()


def _stage_heatmaps(setup: Setup, store: StageStore, preset: str) -> dict:
    cfg = setup.configs[preset]
    walks = store.load(f"walks-{preset}")
    recs = _records(walks)
    world = _load_world(setup.world_spec, cfg)
    eye = _eye(world, cfg, spacing=cfg.homing.grid_spacing_m)
    reach = max(float(ms.max_distance_batch_m(r).max()) for r in recs)
    half = max(0.3, 1.15 * reach)
    cell = half / (12 if setup.quick else 30)
    maps = []
    amp_cache: dict[tuple, torch.Tensor] = {}  # the same grid for every stage: encode it once

    for mb in _mbs(cfg, walks):
        def r_mbon_fn(pts: np.ndarray, mb=mb) -> np.ndarray:
            key = (pts.shape[0], pts[0].tobytes(), pts[-1].tobytes())
            if key not in amp_cache:
                amp_cache[key] = eye.amplitudes(torch.as_tensor(pts)).clamp_min(0.0).to(mb.w_kc2mbon.dtype)
            amp = amp_cache[key]
            r = mb.novelty(amp[None].expand(mb.n_agents, -1, -1))  # (A, N)
            return r.mean(0).detach().numpy()

        maps.append(ms.mbon_heatmap(r_mbon_fn, (-half, half, -half, half), cell)._asdict())
    return {"heatmaps": maps}


# --------------------------------------------------------------------------------------------
# Analysis
# --------------------------------------------------------------------------------------------


def _medians(rows: list[dict], keys: tuple[str, ...]) -> list[dict]:
    walks = sorted({r["walk"] for r in rows})
    return [{"walk": w, **{k: float(np.median(ms.column(rows, k, w))) for k in keys}} for w in walks]


def _paired_table(samples: np.ndarray, labels: list[str]) -> list[dict]:
    out = []
    for p in pairwise_paired(samples, labels=labels):
        r = p["result"]
        out.append({"pair": f"{p['label_i']} vs {p['label_j']}", "test": r.test, "statistic": r.statistic,
                    "p": r.p, "effect": r.effect_name, "effect_size": r.effect, "n": r.n, "note": r.note})
    return out


def _analyse(setup: Setup, store: StageStore) -> dict:
    targets = load_targets()
    metrics: dict[str, Any] = {"n_agents": setup.n_agents, "seed": setup.seed, "quick": setup.quick,
                               "world": setup.world_spec or "default", "presets": {}}
    walk_rows: list[dict] = []
    homing_rows: list[dict] = []
    for preset, cfg in setup.configs.items():
        if preset == "panorama-rotation":
            continue
        recs = _records(store.load(f"walks-{preset}"))
        rows = ms.walk_table(recs)
        for r in rows:
            r["preset"] = preset
        walk_rows += rows
        pm: dict[str, Any] = {"medians": _medians(rows, ("n_steps", "n_scans", "max_distance_m", "area_m2",
                                                         "tortuosity_rad", "r_mbon_final", "alpha_odour",
                                                         "beta_pi", "gamma_vision"))}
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
        if cfg.lateral_horn.field == "plume":
            pm["downwind_lean_m"] = {str(k + 1): float(np.mean(ms.downwind_lean_m(r, cfg.lateral_horn.wind_direction_rad)))
                                     for k, r in enumerate(recs)}
            if "baseline" in setup.configs:
                base = _records(store.load("walks-baseline"))
                pm["baseline_downwind_lean_m"] = {
                    str(k + 1): float(np.mean(ms.downwind_lean_m(r, cfg.lateral_horn.wind_direction_rad))) for k, r in enumerate(base)}
        if store.has(f"homing-{preset}"):
            h = HomingResult(**store.load(f"homing-{preset}"))
            table = ms.homing_success_table(h.success, h.release_dist_m, near_m=(0.0, cfg.homing.near_max_m),
                                            far_m=(cfg.homing.near_max_m + 1e-9, float("inf")))
            labels = [f"after {WALK_LABELS[s]}" for s in range(table.all.shape[1])]
            pm["homing"] = {
                "success_mean": {band: [float(v) for v in np.nanmean(getattr(table, band), 0)] for band in ("near", "far", "all")},
                "stats": {band: _paired_table(getattr(table, band), labels) for band in ("near", "far", "all")},
            }
            A, S, R = h.success.shape
            for a in range(A):
                for s in range(S):
                    for r in range(R):
                        homing_rows.append({
                            "preset": preset, "agent": a, "stage": s + 1, "release": r,
                            "release_x_m": float(h.release_xy_m[r, 0]), "release_y_m": float(h.release_xy_m[r, 1]),
                            "release_dist_m": float(h.release_dist_m[r]), "success": bool(h.success[a, s, r]),
                            "steps": int(h.steps[a, s, r]), "final_dist_m": float(h.final_dist_m[a, s, r]),
                        })
        metrics["presets"][preset] = pm
    if "panorama-rotation" in setup.configs and store.has("walks-panorama-rotation"):
        rot = store.load("walks-panorama-rotation")
        ctrl = _records(rot["control"])
        res = {"angle_deg": rot["angle_deg"], "conditions": {}}
        for after, payload in rot["conditions"].items():
            recs = _records(payload)
            k = after  # the first walk in the rotated world (0-based)
            c_rows, r_rows = ms.walk_table(ctrl), ms.walk_table(recs)
            res["conditions"][str(after)] = {
                "label": "naive" if after <= 1 else "experienced",
                "walk": k + 1,
                "inward_index_control": float(np.mean(ms.inward_index(ctrl[k]))),
                "inward_index_rotated": float(np.mean(ms.inward_index(recs[k]))),
                "max_distance_control_m": float(np.median(ms.column(c_rows, "max_distance_m", k + 1))),
                "max_distance_rotated_m": float(np.median(ms.column(r_rows, "max_distance_m", k + 1))),
                "area_control_m2": float(np.median(ms.column(c_rows, "area_m2", k + 1))),
                "area_rotated_m2": float(np.median(ms.column(r_rows, "area_m2", k + 1))),
            }
        metrics["panorama_rotation"] = res
    if "baseline" in setup.configs and "reduced-vision" in setup.configs:
        a = [r for r in walk_rows if r["preset"] == "baseline"]
        b = [r for r in walk_rows if r["preset"] == "reduced-vision"]
        metrics["vision_comparison"] = {
            k: {"normal": float(np.mean(ms.column(a, k))), "reduced": float(np.mean(ms.column(b, k)))}
            for k in ("tortuosity_rad", "n_scans", "alpha_odour", "beta_pi", "gamma_vision")
        }
    return {"metrics": metrics, "walk_rows": walk_rows, "homing_rows": homing_rows}


# --------------------------------------------------------------------------------------------
# Figures and report
# --------------------------------------------------------------------------------------------


def _figures(setup: Setup, store: StageStore, analysis: dict) -> dict[str, str]:
    out = setup.out_dir / "figures"
    out.mkdir(parents=True, exist_ok=True)
    made: dict[str, str] = {}
    walk_rows = analysis["walk_rows"]
    targets = load_targets()

    def add(key: str, path: Path) -> None:
        made[key] = str(Path(path).relative_to(setup.out_dir))

    for preset in setup.configs:
        if preset == "panorama-rotation" or not store.has(f"walks-{preset}"):
            continue
        recs = _records(store.load(f"walks-{preset}"))
        rows = [r for r in walk_rows if r["preset"] == preset]
        p = preset.replace("-", "_")
        show = list(range(min(setup.n_agents, 4)))
        add(f"{p}_trajectories", fig.plot_trajectories(recs, out / f"{p}_trajectories.png", agents=show))
        add(f"{p}_distance", fig.plot_distance_over_steps(recs, out / f"{p}_distance.png"))
        add(f"{p}_measures", fig.plot_measures_vs_targets(rows, out / f"{p}_measures_vs_biology.png", targets=targets))
        add(f"{p}_mbon", fig.plot_mbon_traces(recs, out / f"{p}_mbon_traces.png"))
        k = min(1, len(recs) - 1)
        add(f"{p}_weights_within", fig.plot_cue_weights_within_walk(recs[k], out / f"{p}_cue_weights_lw{k + 1}.png",
                                                                   title=WALK_LABELS[k]))
        add(f"{p}_weights_across", fig.plot_cue_weights_across_walks(rows, out / f"{p}_cue_weights_across.png"))
        if store.has(f"heatmaps-{preset}"):
            maps = [ms.HeatMap(**m) for m in store.load(f"heatmaps-{preset}")["heatmaps"]]
            add(f"{p}_heatmaps", fig.plot_mbon_heatmaps(maps, out / f"{p}_mbon_heatmaps.png",
                                                        titles=[f"after {WALK_LABELS[i]}" for i in range(len(maps))]))
        if store.has(f"homing-{preset}"):
            h = HomingResult(**store.load(f"homing-{preset}"))
            A, S, R = h.success.shape
            labels = [f"after {WALK_LABELS[s]}" for s in range(S)]
            add(f"{p}_success_grid", fig.plot_success_grid(h.success, h.release_xy_m, out / f"{p}_homing_success_grid.png",
                                                           stage_labels=labels))
            cfg = setup.configs[preset]
            table = ms.homing_success_table(h.success, h.release_dist_m, near_m=(0.0, cfg.homing.near_max_m),
                                            far_m=(cfg.homing.near_max_m + 1e-9, float("inf")))
            add(f"{p}_success_by_stage", fig.plot_success_by_stage(table, out / f"{p}_homing_success.png",
                                                                   stage_labels=list(WALK_LABELS[:S])))
            for s in (0, S - 1):
                add(f"{p}_homing_traj_s{s + 1}", fig.plot_homing_trajectories(
                    _homing_record(h, agent=0, stage=s), out / f"{p}_homing_agent0_after_lw{s + 1}.png",
                    title=f"agent 0 after {WALK_LABELS[s]}: {int(h.success[0, s].sum())}/{R} home"))
    if "baseline" in setup.configs and "reduced-vision" in setup.configs:
        a = [r for r in walk_rows if r["preset"] == "baseline"]
        b = [r for r in walk_rows if r["preset"] == "reduced-vision"]
        add("vision_comparison", fig.plot_vision_comparison(a, b, out / "normal_vs_reduced_vision.png"))
    if store.has("walks-panorama-rotation"):
        rot = store.load("walks-panorama-rotation")
        for after, payload in rot["conditions"].items():
            recs = _records(payload)
            add(f"rotation_after_{after}", fig.plot_trajectories(
                recs, out / f"panorama_rotation_after_lw{after}.png", agents=list(range(min(setup.n_agents, 4))),
                walk_labels=[f"{WALK_LABELS[k]}{' (rotated)' if k >= after else ''}" for k in range(len(recs))]))
    return made


def _homing_record(h: HomingResult, agent: int, stage: int) -> WalkRecord:
    """One agent-stage's homing runs as a :class:`WalkRecord` (batch = release points)."""
    xy = h.xy_m[:, agent, stage].to(torch.float64)
    T, R = xy.shape[:2]
    z = torch.zeros(T, R, dtype=torch.float64)
    return WalkRecord(
        xy_m=xy, heading_rad=z, step_kind=torch.zeros(T, R, dtype=torch.int8), active=torch.ones(T, R, dtype=torch.bool),
        weights=torch.zeros(T, R, 3, dtype=torch.float64), offset_rad=z, offset_v_rad=z, r_mbon=z,
        pi_xy_m=torch.zeros(T, R, 2, dtype=torch.float64), n_steps=h.steps[agent, stage].clamp_max(T - 1),
        n_scans=torch.zeros(R, dtype=torch.int64), planned_steps=torch.zeros(R, dtype=torch.int64),
        success=h.success[agent, stage],
    )


def _report(setup: Setup, analysis: dict, figs: dict[str, str], wall_s: float) -> Path:
    m = analysis["metrics"]
    md = Markdown(setup.out_dir)
    md.heading("neuroant: reproduction of Xiang, Sun & Peng (2025)")
    md.paragraph(
        f"{setup.n_agents} agents, seed {setup.seed}, world: {m['world']}"
        f"{' (quick configuration)' if setup.quick else ''}; presets: {', '.join(setup.configs)}. "
        f"Wall time of this run's computed stages: {wall_s:.0f} s."
    )
    for preset, pm in m["presets"].items():
        p = preset.replace("-", "_")
        md.heading(f"Preset `{preset}`", 2)
        md.paragraph("Per-walk medians over agents:")
        md.table(pm["medians"])
        ins = pm["inside_biological_range"]
        md.paragraph(
            "Walks inside the biological range (mean ± s.d.): maximum distance "
            f"{ins['max_distance_m']['all']:.0%}, area {ins['area_m2']['all']:.0%}. "
            f"Median maximum distance grows every walk: {pm['checks']['max_distance_grows']}; "
            f"area grows: {pm['checks']['area_grows']}; end-of-walk MBON falls: {pm['checks']['mbon_falls']}."
        )
        for key in (f"{p}_trajectories", f"{p}_distance", f"{p}_measures", f"{p}_mbon", f"{p}_heatmaps",
                    f"{p}_weights_within", f"{p}_weights_across"):
            if key in figs:
                md.image(setup.out_dir / figs[key], key)
        if "homing" in pm:
            hm = pm["homing"]
            md.heading("Homing test", 3)
            hc = setup.configs[preset].homing
            md.paragraph(
                f"Releases at {len(hc.distances_m)} distances ({min(hc.distances_m):g}-{max(hc.distances_m):g} m) x "
                f"{len(hc.directions_deg)} directions; steps of {hc.step_m:g} m, at most {hc.max_steps}; success within "
                f"{hc.success_radius_m:g} m of the nest; visual probes at {', '.join(f'{d:g}' for d in hc.probe_distances_m)} m "
                f"({hc.visual_signal}); near = up to {hc.near_max_m:g} m. Reasons: `neuroant.sim.homing`."
            )
            md.table([{"stage": f"after {WALK_LABELS[s]}", **{b: hm["success_mean"][b][s] for b in ("near", "far", "all")}}
                      for s in range(len(hm["success_mean"]["all"]))])
            md.paragraph("Paired comparisons of success between stages (all releases):")
            md.table(hm["stats"]["all"])
            for key in (f"{p}_success_by_stage", f"{p}_success_grid",
                        *sorted(k for k in figs if k.startswith(f"{p}_homing_traj_"))):
                if key in figs:
                    md.image(setup.out_dir / figs[key], key)
        if "downwind_lean_m" in pm:
            md.paragraph("Mean downwind position per walk (m), plume vs baseline: " + ", ".join(
                f"LW{k}: {v:+.3f}" + (f" vs {pm['baseline_downwind_lean_m'][k]:+.3f}" if "baseline_downwind_lean_m" in pm else "")
                for k, v in pm["downwind_lean_m"].items()))
    if "vision_comparison" in m:
        md.heading("Normal versus reduced vision", 2)
        md.table([{"measure": k, **v} for k, v in m["vision_comparison"].items()])
        if "vision_comparison" in figs:
            md.image(setup.out_dir / figs["vision_comparison"], "normal vs reduced vision")
    if "panorama_rotation" in m:
        md.heading(f"Panorama rotation by {m['panorama_rotation']['angle_deg']:g} deg", 2)
        md.table([{"rotated after": f"LW{k}", **v} for k, v in m["panorama_rotation"]["conditions"].items()])
        for key in figs:
            if key.startswith("rotation_after_"):
                md.image(setup.out_dir / figs[key], key)
    return md.write(setup.out_dir / "report.md")


# --------------------------------------------------------------------------------------------
# Entry point
# --------------------------------------------------------------------------------------------


def build_configs(presets: list[str] | None, quick: bool, config_path: str | Path | None) -> dict[str, ModelConfig]:
    base = ModelConfig.from_file(config_path) if config_path else ModelConfig()
    if quick:
        base = base.replace(**QUICK_OVERRIDES)
    names = list(presets) if presets else list(PRESETS)
    for n in names:
        if n not in PRESETS:
            raise ReproduceError(f"unknown preset {n!r}; choose from {', '.join(PRESETS)}")
    return {n: load_preset(n, base) for n in dict.fromkeys(names)}


def reproduce(
    out_dir: str | Path = "out/reproduce",
    world: str | None = None,
    n_agents: int | None = None,
    presets: list[str] | None = None,
    seed: int = 0,
    quick: bool = False,
    resume: bool = False,
    config_path: str | Path | None = None,
    progress: bool = True,
) -> dict:
    """Run the experiments and write figures, ``metrics.json``, CSVs and ``report.md`` to ``out_dir``.

    Returns the metrics dict (also in ``metrics.json``).
    """
    if n_agents is None:
        n_agents = QUICK_AGENTS if quick else 10
    if n_agents < 1:
        raise ReproduceError(f"--agents must be >= 1, got {n_agents}")
    if world not in (None, "default", "empty") and not Path(world).is_file():
        raise ReproduceError(f"--world {world}: no such file")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    configs = build_configs(presets, quick, config_path)
    fingerprint = hashlib.sha256(json.dumps(
        {"configs": {k: c.to_dict() for k, c in configs.items()}, "world": world,
         "world_digest": _world_digest(world), "agents": n_agents, "seed": seed, "version": __version__},
        sort_keys=True).encode()).hexdigest()[:16]
    store = StageStore(out_dir, fingerprint, resume)
    setup = Setup(out_dir, n_agents, seed, quick, world, configs, progress)

    stages: list[tuple[str, Callable[[], Any]]] = []
    for preset, cfg in configs.items():
        if preset == "panorama-rotation":
            stages.append((f"walks-{preset}", lambda p=preset: _stage_rotation(setup, store, p)))
            continue
        stages.append((f"walks-{preset}", lambda p=preset: _stage_walks(setup, p)))
        if cfg.experiment.homing:
            stages.append((f"homing-{preset}", lambda p=preset: _stage_homing(setup, store, p)))
        if preset == "baseline":
            stages.append((f"heatmaps-{preset}", lambda p=preset: _stage_heatmaps(setup, store, p)))
    t0 = time.perf_counter()
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=len(stages) + 3, unit="stage", desc="reproduce")
    for name, fn in stages:
        if bar is not None:
            bar.set_postfix_str(name)
        store.run(name, fn)
        if bar is not None:
            bar.update(1)
    analysis = _analyse(setup, store)
    write_csv(out_dir / "walks.csv", analysis["walk_rows"])
    write_csv(out_dir / "homing.csv", analysis["homing_rows"], columns=_HOMING_COLUMNS)
    if bar is not None:
        bar.update(1)
    figs = _figures(setup, store, analysis)
    if bar is not None:
        bar.update(1)
    wall = time.perf_counter() - t0
    metrics = analysis["metrics"]
    metrics["figures"] = figs
    metrics["wall_time_s"] = wall
    atomic_write_json(out_dir / "metrics.json", metrics)
    _report(setup, analysis, figs, wall)
    if bar is not None:
        bar.update(1)
        bar.close()
    return metrics


_HOMING_COLUMNS = ("preset", "agent", "stage", "release", "release_x_m", "release_y_m", "release_dist_m", "success",
                   "steps", "final_dist_m")


def _world_digest(world: str | None) -> str | None:
    """Digest of a world file; None for the built-in worlds ("default", "empty")."""
    return None if world in (None, "default", "empty") else file_digest(world)
