"""``reproduce``'s figures (``figures/*.png``) and ``report.md``.

What is drawn follows each preset's declared stages and comparisons, never its name.
"""

from __future__ import annotations

from pathlib import Path

import torch

from neuroant.analysis import figures as fig
from neuroant.analysis import measures as ms
from neuroant.analysis.report import Markdown
from neuroant.analysis.targets import load_targets
from neuroant.experiments.against_paper import write_section
from neuroant.experiments.reproduce import WALK_LABELS, Preset, Setup, _records
from neuroant.experiments.reproduce_analysis import control_of, homing_table
from neuroant.sim.homing import HomingResult
from neuroant.sim.records import WalkRecord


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


def _walk_figures(setup: Setup, p: Preset, rows: list[dict], out: Path, add, targets) -> None:
    runner = setup.runner
    recs = _records(runner.load(f"walks-{p.name}"))
    k = p.name.replace("-", "_")
    add(f"{k}_trajectories", fig.plot_trajectories(recs, out / f"{k}_trajectories.png",
                                                   agents=list(range(min(setup.n_agents, 4)))))
    add(f"{k}_distance", fig.plot_distance_over_steps(recs, out / f"{k}_distance.png"))
    add(f"{k}_measures", fig.plot_measures_vs_targets(rows, out / f"{k}_measures_vs_biology.png", targets=targets))
    add(f"{k}_mbon", fig.plot_mbon_traces(recs, out / f"{k}_mbon_traces.png"))
    w = min(1, len(recs) - 1)
    add(f"{k}_weights_within", fig.plot_cue_weights_within_walk(recs[w], out / f"{k}_cue_weights_lw{w + 1}.png",
                                                               title=WALK_LABELS[w]))
    add(f"{k}_weights_across", fig.plot_cue_weights_across_walks(rows, out / f"{k}_cue_weights_across.png"))
    if runner.has(f"heatmaps-{p.name}"):
        maps = [ms.HeatMap(**{n: v.numpy() for n, v in m.items()}) for m in runner.load(f"heatmaps-{p.name}")["heatmaps"]]
        add(f"{k}_heatmaps", fig.plot_mbon_heatmaps(maps, out / f"{k}_mbon_heatmaps.png",
                                                    titles=[f"after {WALK_LABELS[i]}" for i in range(len(maps))]))
    if runner.has(f"homing-{p.name}"):
        h = HomingResult(**runner.load(f"homing-{p.name}"))
        _, S, R = h.success.shape
        labels = [f"after {WALK_LABELS[s]}" for s in range(S)]
        add(f"{k}_success_grid", fig.plot_success_grid(h.success, h.release_xy_m, out / f"{k}_homing_success_grid.png",
                                                       stage_labels=labels))
        add(f"{k}_success_by_stage", fig.plot_success_by_stage(homing_table(h, p.model.homing.near_max_m),
                                                               out / f"{k}_homing_success.png",
                                                               stage_labels=list(WALK_LABELS[:S])))
        for s in (0, S - 1):
            add(f"{k}_homing_traj_s{s + 1}", fig.plot_homing_trajectories(
                _homing_record(h, agent=0, stage=s), out / f"{k}_homing_agent0_after_lw{s + 1}.png",
                title=f"agent 0 after {WALK_LABELS[s]}: {int(h.success[0, s].sum())}/{R} home"))


def figures(setup: Setup, analysis: dict) -> dict[str, str]:
    """Draw every figure; ``{key: path relative to the output directory}``."""
    out = setup.out_dir / "figures"
    out.mkdir(parents=True, exist_ok=True)
    made: dict[str, str] = {}
    walk_rows = analysis["walk_rows"]
    targets = load_targets()

    def add(key: str, path: Path) -> None:
        made[key] = str(Path(path).relative_to(setup.out_dir))

    for p in setup.presets.values():
        if "walks" in p.experiment.stages and setup.runner.has(f"walks-{p.name}"):
            _walk_figures(setup, p, [r for r in walk_rows if r["preset"] == p.name], out, add, targets)
    for p in setup.presets.values():
        control = control_of(setup, p)
        if "vision" in p.experiment.comparisons and control is not None and "walks" in p.experiment.stages:
            a = [r for r in walk_rows if r["preset"] == control.name]
            b = [r for r in walk_rows if r["preset"] == p.name]
            add("vision_comparison", fig.plot_vision_comparison(a, b, out / "normal_vs_reduced_vision.png"))
    for p in setup.presets.values():
        if "rotation" not in p.experiment.stages or not setup.runner.has(f"walks-{p.name}"):
            continue
        for after, payload in setup.runner.load(f"walks-{p.name}")["conditions"].items():
            recs = _records(payload)
            add(f"rotation_after_{after}", fig.plot_trajectories(
                recs, out / f"panorama_rotation_after_lw{after}.png", agents=list(range(min(setup.n_agents, 4))),
                walk_labels=[f"{WALK_LABELS[k]}{' (rotated)' if k >= after else ''}" for k in range(len(recs))]))
    return made


def _homing_section(md: Markdown, setup: Setup, name: str, pm: dict, figs: dict[str, str]) -> None:
    k = name.replace("-", "_")
    hm = pm["homing"]
    md.heading("Homing test", 3)
    hc = setup.presets[name].model.homing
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
    for key in (f"{k}_success_by_stage", f"{k}_success_grid", *sorted(f for f in figs if f.startswith(f"{k}_homing_traj_"))):
        if key in figs:
            md.image(setup.out_dir / figs[key], key)


def report(setup: Setup, analysis: dict, figs: dict[str, str], wall_s: float) -> Path:
    """Write ``report.md``: a section per preset, then the comparisons and the rotation."""
    m = analysis["metrics"]
    md = Markdown(setup.out_dir)
    md.heading("neuroant: reproduction of Xiang, Sun & Peng (2025)")
    md.paragraph(
        f"{setup.n_agents} agents, seed {setup.seed}, world: {m['world']}"
        f"{' (quick configuration)' if setup.quick else ''}; presets: {', '.join(setup.presets)}. "
        f"Wall time of this run's computed stages: {wall_s:.0f} s."
    )
    for name, pm in m["presets"].items():
        k = name.replace("-", "_")
        md.heading(f"Preset `{name}`", 2)
        md.paragraph("Per-walk medians over agents:")
        md.table(pm["medians"])
        ins = pm["inside_biological_range"]
        md.paragraph(
            "Walks inside the biological range (mean ± s.d.): maximum distance "
            f"{ins['max_distance_m']['all']:.0%}, area {ins['area_m2']['all']:.0%}. "
            f"Median maximum distance grows every walk: {pm['checks']['max_distance_grows']}; "
            f"area grows: {pm['checks']['area_grows']}; end-of-walk MBON falls: {pm['checks']['mbon_falls']}."
        )
        for key in (f"{k}_trajectories", f"{k}_distance", f"{k}_measures", f"{k}_mbon", f"{k}_heatmaps",
                    f"{k}_weights_within", f"{k}_weights_across"):
            if key in figs:
                md.image(setup.out_dir / figs[key], key)
        if "homing" in pm:
            _homing_section(md, setup, name, pm, figs)
        if "downwind_lean_m" in pm:
            md.paragraph("Mean downwind position per walk (m), plume vs baseline: " + ", ".join(
                f"LW{w}: {v:+.3f}" + (f" vs {pm['baseline_downwind_lean_m'][w]:+.3f}" if "baseline_downwind_lean_m" in pm else "")
                for w, v in pm["downwind_lean_m"].items()))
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
    write_section(md, m)
    return md.write(setup.out_dir / "report.md")
