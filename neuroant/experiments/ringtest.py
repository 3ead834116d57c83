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

The analyses are :mod:`neuroant.analysis.agreement`'s and :mod:`neuroant.analysis.statistics`'s,
the figures :mod:`neuroant.analysis.figures.ring`'s, the report :mod:`neuroant.analysis.ring_report`'s;
the stages (each with the stages it needs and a worker task) :mod:`.ringtest_stages`'s; this module
runs the experiment: configs, analysis of the stored stages, CLI.

The run is an experiment on :class:`neuroant.experiments.runner.Runner`: resumable stage by stage
(``--resume``; a resume with other settings is refused naming them), ``--overwrite`` to start a
used ``--out`` afresh, ``--workers N`` (or ``--scheduler tcp://HOST:8786``, a Dask cluster) for
its independent stages (the same files for any N), and it writes ``figures/*.png``,
``ringtest.json``, ``equivalence.csv`` and ``report.md`` atomically. Its settings are TOML: ``configs/ringtest.toml`` (``[ringtest]``: agents,
rotations, margin), and for ``--quick`` reproduce's ``quick.toml`` then ``ringtest_quick.toml``.
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

# Several names below are unused here: re-exported, the ring test's analyses as one namespace
# (tests and notebooks call rt.static_sweep, rt.replay_walks, rt.required_sample_size, ...).
from neuroant import __version__
from neuroant.analysis import measures as ms
from neuroant.analysis.agreement import (  # noqa: F401
    HOMING_BANDS,
    STATIC_RATIOS,
    WALK_MEASURES,
    behavioural_equivalence,
    homing_table,
    replay_check,
    resultant_ratio,
    static_sweep,
    step_agreement,
    step_disagreement_deg,
)
from neuroant.analysis.figures import (
    plot_equivalence,
    plot_homing,
    plot_paired_trajectories,
    plot_predictions,
    plot_static_sweep,
    plot_step_agreement,
)
from neuroant.analysis.measures import downwind_lean_m, inward_index
from neuroant.analysis.ring_report import fmt, verdict, write_report
from neuroant.analysis.statistics import (  # noqa: F401
    equivalence_rows,
    power_t_test,
    prediction_row,
    required_sample_size,
)
from neuroant.brain.central_complex import wrap_angle  # noqa: F401
from neuroant.config import ConfigError, ModelConfig
from neuroant.experiments.config import (
    ExperimentConfig,
    Overlay,
    _read_packaged,
    load_config_file,
    load_overlay,
    load_preset,
    split_sections,
)
from neuroant.experiments.executor import (
    add_scheduler_option,
    add_workers_option,
    check_scheduler,
    check_workers,
)
from neuroant.experiments.outputs import check_out_dir
from neuroant.experiments.ringtest_stages import (  # noqa: F401
    FUSIONS,
    RingSetup,
    RingTestError,
    check_eye_factory,
    fusion_configs,
    homing_test_fused,
    rotation_conditions,
    stage_list,
)
from neuroant.experiments.runner import Runner, world_identity
from neuroant.sim.homing import HomingResult
from neuroant.sim.replay import StepReplay, replay_walk, replay_walks  # noqa: F401
from neuroant.sim.walks import (  # noqa: F401
    Brain,
    LearningWalkResult,
    continue_walks,
    run_learning_walks,
)

#: The files a run writes besides the runner's own (what ``--overwrite`` may delete).
LAYOUT = ("figures/*.png", "ringtest.json", "equivalence.csv", "report.md")


# ============================================================================================
# Configs: configs/ringtest.toml, and for --quick quick.toml then configs/ringtest_quick.toml
# ============================================================================================


@dataclass(frozen=True)
class RingTestSettings:
    """The ``[ringtest]`` table: agents, rotations tested (deg), TOST margin (a fraction)."""

    agents: int
    rotations_deg: tuple[float, ...]
    margin: float

    def __post_init__(self) -> None:
        if isinstance(self.agents, bool) or not isinstance(self.agents, int) or self.agents < 2:
            raise RingTestError(f"--agents must be an int >= 2 (paired tests need two agents), got {self.agents!r}")
        if isinstance(self.margin, bool) or not isinstance(self.margin, int | float) or not 0 < self.margin < 1:
            raise RingTestError(f"--margin must lie in (0, 1), got {self.margin}")
        if not isinstance(self.rotations_deg, tuple) or not self.rotations_deg or not all(isinstance(r, int | float) and not isinstance(r, bool)
                                             for r in self.rotations_deg):
            raise RingTestError(f"rotations_deg must be a non-empty list of angles, got {self.rotations_deg!r}")
        object.__setattr__(self, "rotations_deg", tuple(float(r) for r in self.rotations_deg))


def load_ringtest_toml(name: str) -> tuple[Overlay, dict[str, Any]]:
    """A packaged ring-test TOML (``ringtest`` or ``ringtest_quick``): its model/experiment overlay and
    its ``[ringtest]`` table, both checked (a bad key names the file)."""
    data = _read_packaged(f"{name}.toml")
    table = data.pop("ringtest", {})
    known = {f.name for f in dataclasses.fields(RingTestSettings)}
    if not isinstance(table, dict) or set(table) - known:
        raise ConfigError(f"{name}.toml: [ringtest] keys must be among {sorted(known)}, got {table!r}")
    model, exp = split_sections(data, f"{name}.toml")
    overlay = Overlay(name, model, exp, None)
    try:
        overlay.apply(ModelConfig(), ExperimentConfig())
    except ConfigError as e:
        raise ConfigError(f"{name}.toml: {e}") from e
    return overlay, table


def ringtest_configs(config_path: str | Path | None, quick: bool, n_agents: int | None = None,
                     rotations_deg: Sequence[float] | None = None, margin: float | None = None,
                     ) -> tuple[ModelConfig, ExperimentConfig, RingTestSettings]:
    """The run's model (vector-sum fusion; the ring's is :func:`fusion_configs`), experiment and settings.

    Layering: ``--config`` (or the defaults) -> ``ringtest.toml`` -> with ``quick``: ``quick.toml``
    then ``ringtest_quick.toml``; the flags (``n_agents``, ``rotations_deg``, ``margin``) last.
    """
    model, experiment = load_config_file(config_path)
    overlay, table = load_ringtest_toml("ringtest")
    model, experiment = overlay.apply(model, experiment)
    if quick:
        model, experiment = load_overlay("quick").apply(model, experiment)
        overlay, quick_table = load_ringtest_toml("ringtest_quick")
        model, experiment = overlay.apply(model, experiment)
        table = {**table, **quick_table}
    flags = {"agents": n_agents, "rotations_deg": list(rotations_deg) if rotations_deg else None, "margin": margin}
    table = {**table, **{k: v for k, v in flags.items() if v is not None}}
    missing = sorted({f.name for f in dataclasses.fields(RingTestSettings)} - set(table))
    if missing:
        raise ConfigError(f"ringtest.toml: [ringtest] lacks {', '.join(missing)}")
    rotations = table["rotations_deg"]
    settings = RingTestSettings(table["agents"], tuple(rotations) if isinstance(rotations, list) else rotations,
                                table["margin"])
    return model.replace(learning_vector={"fusion": "vector_sum"}), experiment, settings


# ============================================================================================
# The run: stages (neuroant.experiments.ringtest_stages), analysis, figures and report
# ============================================================================================


def _analyse(setup: RingSetup) -> dict:
    runner = setup.runner
    cfgs = fusion_configs(setup.base)
    results = {f: LearningWalkResult.from_payload(runner.load(f"walks-{f}")) for f in FUSIONS}
    rows = {f: ms.walk_table(results[f].records) for f in FUSIONS}
    replays = {f: [StepReplay(**d) for d in runner.load(f"replay-{f}")] for f in FUSIONS}
    checks = {f: [replay_check(rep, rec, f) for rep, rec in zip(replays[f], results[f].records)] for f in FUSIONS}
    homing = None
    if all(runner.has(f"homing-{f}") for f in FUSIONS):
        homing = {f: HomingResult(**runner.load(f"homing-{f}")) for f in FUSIONS}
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
            table = homing_table(h, setup.base)
            # mean success over agents per stage; None for a band without release points (e.g. --quick's far band)
            metrics["homing"][f] = {band: (None if np.isnan(getattr(table, band)).all()
                                           else [float(v) for v in getattr(table, band).mean(0)]) for band in HOMING_BANDS}

    preds = []
    for angle, after in rotation_conditions(setup):
        treated = {f: LearningWalkResult.from_payload(runner.load(f"rotation-{angle:g}-after{after}-{f}")).records[after] for f in FUSIONS}
        control = {f: results[f].records[after] for f in FUSIONS}
        label = "naive" if after <= 1 else "experienced"
        cond = f"panorama rotated {angle:g} deg after LW{after} ({label})"
        for measure, fn in (("inward_index", inward_index), ("max_distance_m", ms.max_distance_batch_m),
                            ("area_m2", lambda r, w=after + 1: ms.area_batch_m2(r, ms.default_area_subsample(w)))):
            preds.append({"condition": cond, "measure": measure, "walk": after + 1,
                          **prediction_row({f: fn(control[f]) for f in FUSIONS}, {f: fn(treated[f]) for f in FUSIONS})})
    wind = load_preset("asymmetric-odour", setup.base).lateral_horn.wind_direction_rad
    plume = {f: LearningWalkResult.from_payload(runner.load(f"plume-{f}")) for f in FUSIONS}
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


def _figures(setup: RingSetup, analysis: dict) -> dict[str, str]:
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


# ============================================================================================
# Entry point
# ============================================================================================


def prepare(
    out_dir: str | Path = "out/ringtest", world: str | None = None, n_agents: int | None = None, seed: int = 0,
    quick: bool = False, resume: bool = False, config_path: str | Path | None = None,
    rotations_deg: Sequence[float] | None = None, margin: float | None = None, progress: bool = True,
    eye_factory: Callable[[Any, float, ModelConfig], Any] | None = None, overwrite: bool = False,
) -> RingSetup:
    """Check every input (``--out`` first), then build the runner: bad inputs compute and delete nothing."""
    if n_agents is not None:  # the flags' own checks first: cheap, and they name the flag
        RingTestSettings(n_agents, (0.0,), 0.5)
    if margin is not None:
        RingTestSettings(2, (0.0,), margin)
    check_out_dir(out_dir, resume, overwrite, LAYOUT)
    if world not in (None, "default", "empty") and not Path(world).is_file():
        raise RingTestError(f"--world {world}: no such file")
    base, experiment, rs = ringtest_configs(config_path, quick, n_agents, rotations_deg, margin)
    from neuroant.world import resolve_world_name

    world_name = resolve_world_name(world, experiment.world)
    if world_name not in ("default", "empty") and not Path(world_name).is_file():
        raise RingTestError(f"experiment.world = {world_name!r}: no such file")
    settings = {"config": base.to_dict(), "experiment": experiment.to_dict(), "world": world_identity(world_name),
                "world_option": world, "agents": rs.agents, "seed": seed, "quick": quick,
                "rotations_deg": list(rs.rotations_deg), "version": __version__}  # fmt: skip
    runner = Runner(out_dir, settings, resume=resume, progress=progress, world_spec=world, overwrite=overwrite,
                    eye_factory=eye_factory, layout=LAYOUT)
    return RingSetup(Path(out_dir), rs.agents, seed, quick, world, base, rs.rotations_deg, rs.margin, progress,
                  experiment, runner)


def run_ringtest(
    out_dir: str | Path = "out/ringtest",
    world: str | None = None,
    n_agents: int | None = None,
    seed: int = 0,
    quick: bool = False,
    resume: bool = False,
    config_path: str | Path | None = None,
    rotations_deg: Sequence[float] | None = None,
    margin: float | None = None,
    progress: bool = True,
    eye_factory: Callable[[Any, float, ModelConfig], Any] | None = None,
    command: str | None = None,
    overwrite: bool = False,
    workers: int = 1,
    scheduler: Any = None,
) -> dict:
    """Run the ring test and write ``figures/``, ``ringtest.json``, ``equivalence.csv``, ``report.md``.

    Args:
        world: a world file, ``'empty'``, or None for the procedural default world.
        n_agents: default ``ringtest.toml``'s (10; ``quick``: ``ringtest_quick.toml``'s, 3).
        quick: the overlays ``quick.toml`` and ``ringtest_quick.toml`` (2 short walks, a small homing
            test, 3 agents, one rotation).
        rotations_deg: panorama rotations tested (default ``ringtest.toml``'s, 90 and 135 deg), each
            after the config's ``experiment.rotate_after_walks`` walks (1 = naive, 3 = experienced).
        margin: the TOST margin as a fraction of the vector model's mean (default 0.1).
        eye_factory: ``(world, grid_spacing_m, config) -> eye`` (an object with ``amplitudes(xy)``
            and ``rotated(rad)``); default :class:`neuroant.vision.WorldView`. Tests pass a synthetic eye.
        overwrite: delete a previous run's outputs in ``out_dir`` first (without it and without
            ``resume`` a non-empty ``out_dir`` is refused).
        workers: worker processes for independent stages (``--workers``; 1: every stage in this
            process); the files are the same for any number, apart from the timing fields. With
            workers, ``eye_factory`` must pickle (a top-level function or class).
        scheduler: a Dask scheduler address (``tcp://HOST:8786``), ``Client`` or ``LocalCluster``:
            the stages run on its workers instead (``workers`` is then unused).

    Returns the metrics (also in ``ringtest.json``).
    """
    workers, scheduler = check_workers(workers), check_scheduler(scheduler)
    check_eye_factory(eye_factory, workers, scheduler)
    setup = prepare(out_dir, world, n_agents, seed, quick, resume, config_path, rotations_deg, margin, progress,
                    eye_factory, overwrite)
    runner = setup.runner
    stages = stage_list(setup, eye_factory)
    t0 = time.perf_counter()
    bar = runner.bar(len(stages) + 2, "ringtest")
    with runner, bar:  # Ctrl-C: RunInterrupted (what finished); a failed start: no folder left
        runner.run_stages(stages, bar, workers=workers, scheduler=scheduler)
        analysis = _analyse(setup)
        metrics = analysis["metrics"]
        runner.write_csv("equivalence.csv", metrics["equivalence"]["rows"])
        figs = _figures(setup, analysis)
        runner.record(*(setup.out_dir / f for f in figs.values()))
        bar.update(1)
        metrics["figures"] = figs
        metrics["wall_time_s"] = time.perf_counter() - t0
        metrics["stage_wall_s"] = dict(runner.stage_wall_s)
        metrics["stage_wall_all_runs_s"] = runner.stage_wall_all_runs_s
        metrics["command"] = command or _command(world, setup.n_agents, setup.out_dir, seed, quick)
        runner.write_json("ringtest.json", metrics)
        runner.record(write_report(setup.out_dir, metrics, figs, metrics["command"]))
        bar.update(1)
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
        progress=not args.no_progress, overwrite=args.overwrite, workers=args.workers, scheduler=args.scheduler,
    )  # fmt: skip
    eq = m["equivalence"]["verdicts"]
    print(f"wrote {Path(args.out) / 'report.md'}; winner-take-all threshold: {fmt(m['static']['wta_threshold_deg'])} deg")
    for k, v in eq.items():
        print(f"  TOST {k}: {verdict(v)} ({v['equivalent_walks']}/{v['tested_walks']} walks or stages)")
    return 0


def add_parser(subparsers, name: str = "ringtest", help: str = "compare vector-sum and ring-attractor fusion"):
    """Register ``neuroant ringtest`` on an ``argparse`` subparsers object; returns the parser."""
    p = subparsers.add_parser(name, help=help, description=(
        "The paper's ring-attractor hypothesis as an experiment: the same agents walk and home with vector-sum and "
        "with ring-attractor fusion; writes figures, ringtest.json, equivalence.csv and report.md to --out."))
    p.add_argument("--world", default=None, help="world file; default: the built-in world (World.mat: the paper's)")
    p.add_argument("--agents", type=int, default=None, help="agents (default: configs/ringtest.toml's, 10; --quick: 3)")
    p.add_argument("--out", default="out/ringtest", help="output directory")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--quick", action="store_true", help="a small configuration: first looks and tests")
    p.add_argument("--resume", action="store_true", help="continue an interrupted run from its last finished stage")
    p.add_argument("--overwrite", action="store_true", help="delete the outputs of a previous run in --out and start afresh")
    p.add_argument("--config", default=None, help="a TOML config to start from (e.g. a fitted config)")
    p.add_argument("--rotation-deg", type=float, action="append", default=None,
                   help="panorama rotation to test (repeatable; default 90 and 135)")
    p.add_argument("--margin", type=float, default=None,
                   help="TOST margin as a fraction of the vector model's mean (default: configs/ringtest.toml's, 0.1)")
    add_workers_option(p, "independent stages")
    add_scheduler_option(p, "the independent stages")
    p.add_argument("--threads", type=int, default=1, help="torch threads")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.set_defaults(func=_cmd_ringtest)
    return p
