"""``neuroant ringtest``: the paper's ring-attractor hypothesis (spec section 4, last bullet) as an experiment.

The same agents (same seed: the same VPN->KC wiring and the same per-agent random streams) do
their learning walks and the homing test twice, once with the paper's vector-sum fusion and once
with the CX ring attractor (``LearningVectorConfig.fusion = 'ring_attractor'``), whose bump is
shifted by the offset L to give the Learning Vector. The report has five parts:

1. **Static agreement**: two cues, conflict 0..180 deg x weight ratios, the ring's decoded angle
   against the vector sum's (the table of :func:`neuroant.analysis.ring_conflict.conflict_table`), and where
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
5. **Cue conflict** (:mod:`.conflict`, settings ``configs/conflict.toml``, ``--quick``: its
   ``[quick]`` table): the vector population's agents after walk k (``walks-vector``) released with
   their path integrator set ``Delta`` from the visual home direction, once per fusion (vector sum,
   ring, optimal ML integration: one stage each); per fusion and angle the circular mean, mean
   vector length, the mixture test, the paired difference and TOST, the ants a field experiment
   needs (:func:`neuroant.analysis.conflict.conflict_summary`), the heading-vs-vector-length figure.

The analyses are :mod:`neuroant.analysis.agreement`'s and :mod:`neuroant.analysis.statistics`'s,
the figures :mod:`neuroant.analysis.figures.ring`'s, the report :mod:`neuroant.analysis.ring_report`'s.
In this subpackage: the shared types :mod:`.setup`, the settings :mod:`.configs`, the stages
:mod:`.stages`, the analysis of the stored stages :mod:`.analysis`; this module runs the experiment.

The run is an :class:`~neuroant.experiments.base.Experiment`: resumable stage by stage
(``--resume``; a resume with other settings is refused naming them), ``--overwrite`` to start a
used ``--out`` afresh, ``--workers N`` (or ``--scheduler tcp://HOST:8786``, a Dask cluster) for
its independent stages (the same files for any N), and it writes ``figures/*.png``,
``ringtest.json``, ``equivalence.csv`` and ``report.md`` atomically. Its settings are TOML: ``configs/ringtest.toml`` (``[ringtest]``: agents,
rotations, margin), and for ``--quick`` reproduce's ``quick.toml`` then ``ringtest_quick.toml``.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from neuroant._version import __version__
from neuroant.analysis.ring_report import fmt, verdict, write_report
from neuroant.config import ModelConfig
from neuroant.experiments.base import Experiment, RunOptions, StageSpec
from neuroant.experiments.config import ExperimentConfig
from neuroant.experiments.ringtest.configs import RingTestSettings, ringtest_configs
from neuroant.experiments.ringtest.conflict import ConflictSettings
from neuroant.experiments.ringtest.conflict_report import conflict_section
from neuroant.experiments.ringtest.setup import LAYOUT, RingSetup, RingTestError
from neuroant.experiments.ringtest.stages import STAGE_FUNCS, check_eye_factory, stage_specs
from neuroant.experiments.stages import Stage, world_identity

__all__ = ["EXPERIMENT", "RingTest", "add_parser", "prepare", "run_ringtest", "stage_list"]


class RingTest(Experiment):
    """``neuroant ringtest`` on the experiment base (stages: :mod:`.stages`; analysis: :mod:`.analysis`)."""

    name = "ringtest"
    description = (
        "The paper's ring-attractor hypothesis as an experiment: the same agents walk and home with "
        "vector-sum and with ring-attractor fusion; writes figures, ringtest.json, equivalence.csv and "
        "report.md to --out."
    )
    layout = LAYOUT
    default_out = "out/ringtest"
    write_steps = 2
    min_agents = 2
    error = RingTestError
    stage_funcs = STAGE_FUNCS
    flag_help = {"agents": "agents (default: configs/ringtest.toml's, 10; --quick: 3)", "out": "output directory"}

    def add_arguments(self, p: argparse.ArgumentParser) -> None:
        p.add_argument(
            "--rotation-deg",
            type=float,
            action="append",
            default=None,
            help="panorama rotation to test (repeatable; default 90 and 135)",
        )
        p.add_argument(
            "--margin",
            type=float,
            default=None,
            help="TOST margin as a fraction of the vector model's mean (default: configs/ringtest.toml's, 0.1)",
        )

    def own_options(self, args: argparse.Namespace) -> dict[str, Any]:
        return {"rotations_deg": args.rotation_deg, "margin": args.margin}

    def summary(self, args: argparse.Namespace, m: dict[str, Any]) -> None:
        eq = m["equivalence"]["verdicts"]
        print(
            f"wrote {Path(args.out) / 'report.md'}; winner-take-all threshold: "
            f"{fmt(m['static']['wta_threshold_deg'])} deg"
        )
        for k, v in eq.items():
            print(f"  TOST {k}: {verdict(v)} ({v['equivalent_walks']}/{v['tested_walks']} walks or stages)")

    def check_run(self, opts: RunOptions, **own: Any) -> None:
        check_eye_factory(opts.eye_factory, opts.workers, opts.scheduler)

    # its own options as keywords (Experiment.own_options): its own signature, not the base's **own
    def prepare(  # type: ignore[override]
        self,
        opts: RunOptions,
        rotations_deg: Sequence[float] | None = None,
        margin: float | None = None,
        command: str | None = None,
        conflict: ConflictSettings | str | Path | None = None,
    ) -> RingSetup:
        """Check every input (the flags and ``--out`` first), then build the runner: bad inputs compute
        and delete nothing. ``conflict``: the cue-conflict settings (or a TOML with a ``[conflict]``
        table); default the packaged ``conflict.toml`` (with ``--quick``: and its ``[quick]`` table)."""
        if opts.agents is not None:  # the flags' own checks first: cheap, and they name the flag
            RingTestSettings(opts.agents, (0.0,), 0.5)
        if margin is not None:
            RingTestSettings(2, (0.0,), margin)
        self.check_inputs(opts)
        base, experiment, rs = ringtest_configs(opts.config, opts.quick, opts.agents, rotations_deg, margin)
        from neuroant.world import resolve_world_name

        world_name = resolve_world_name(opts.world, experiment.world)
        self.check_world(world_name, "experiment.world")
        cs = conflict if isinstance(conflict, ConflictSettings) else ConflictSettings.load(conflict, quick=opts.quick)
        cs.walk_after(base.walks.n_walks)  # released after a walk the agents make (names conflict.walk)
        settings = {
            "config": base.to_dict(),
            "experiment": experiment.to_dict(),
            "world": world_identity(world_name),
            "world_option": opts.world,
            "agents": rs.agents,
            "seed": opts.seed,
            "quick": opts.quick,
            "rotations_deg": list(rs.rotations_deg),
            "conflict": cs.to_dict(),
            "version": __version__,
        }
        runner = self.make_runner(opts, settings)
        return RingSetup(
            opts.out_dir,
            rs.agents,
            opts.seed,
            opts.quick,
            opts.world,
            base,
            rs.rotations_deg,
            rs.margin,
            opts.progress,
            experiment,
            runner,
            command,
            cs,
        )

    def stages(self, setup: RingSetup) -> list[StageSpec]:
        return stage_specs(setup)

    def inputs_to_load(self, setup: RingSetup) -> list[tuple[str, int]]:
        return [(setup.runner.world_name(setup.experiment.world), setup.experiment.world_seed)]

    def worker_inputs(self, setup: RingSetup) -> dict[str, Any]:
        """The run's validated inputs (no config file is read again): the resolved model and experiment
        configs, agents, seed, rotations, world option."""
        return {
            "out_dir": str(setup.out_dir),
            "n_agents": setup.n_agents,
            "seed": setup.seed,
            "quick": setup.quick,
            "world_spec": setup.world_spec,
            "base": setup.base.to_dict(),
            "experiment": setup.experiment.to_dict(),
            "rotations_deg": list(setup.rotations_deg),
            "margin": setup.margin,
            "conflict": setup.conflict.to_dict(),
        }

    def from_inputs(self, d: dict[str, Any]) -> RingSetup:
        return RingSetup(
            Path(d["out_dir"]),
            d["n_agents"],
            d["seed"],
            d["quick"],
            d["world_spec"],
            ModelConfig.from_dict(d["base"]),
            tuple(d["rotations_deg"]),
            d["margin"],
            False,
            ExperimentConfig.from_dict(d["experiment"]),
            None,
            conflict=ConflictSettings.from_dict(d["conflict"]),
        )

    def write(self, setup: RingSetup, bar, t0: float) -> dict[str, Any]:
        from neuroant.experiments.ringtest.analysis import analyse, figures  # not in workers: they run stages only

        runner = setup.runner
        analysis = analyse(setup)
        metrics = analysis["metrics"]
        runner.write_csv("equivalence.csv", metrics["equivalence"]["rows"])
        figs = figures(setup, analysis)
        runner.record(*(setup.out_dir / f for f in figs.values()))
        bar.update(1)
        metrics["figures"] = figs
        metrics["wall_time_s"] = time.perf_counter() - t0
        metrics["stage_wall_s"] = dict(runner.stage_wall_s)
        metrics["stage_wall_all_runs_s"] = runner.stage_wall_all_runs_s
        metrics["command"] = setup.command or _command(
            setup.world_spec, setup.n_agents, setup.out_dir, setup.seed, setup.quick
        )
        if "conflict" in metrics:  # its stages' compute time (across resumes) and its summary's: a timing field
            metrics["conflict_wall_s"] = analysis["conflict_analysis_s"] + sum(
                v for k, v in runner.stage_wall_all_runs_s.items() if k.startswith("conflict-")
            )
        runner.write_json("ringtest.json", metrics)
        report = write_report(setup.out_dir, metrics, figs, metrics["command"])
        if "conflict" in metrics:  # ring_report's four parts, then the conflict part's section
            section = conflict_section(setup.out_dir, metrics["conflict"], figs, metrics["conflict_wall_s"])
            report = runner.write_text("report.md", report.read_text() + "\n" + section)
        runner.record(report)
        bar.update(1)
        return metrics


EXPERIMENT = RingTest()


def _command(world, n_agents, out_dir, seed, quick) -> str:
    parts = ["neuroant ringtest"]
    if world:
        parts.append(f"--world {world}")
    parts += [f"--agents {n_agents}", f"--out {out_dir}", f"--seed {seed}"]
    if quick:
        parts.append("--quick")
    return " ".join(parts)


def add_parser(subparsers, name: str = "ringtest", help: str = "compare vector-sum and ring-attractor fusion"):
    """Register ``neuroant ringtest`` on an ``argparse`` subparsers object (the command table's entry)."""
    return EXPERIMENT.add_parser(subparsers, name, help)


def stage_list(setup: RingSetup, eye_factory: Callable | None = None) -> list[Stage]:
    """The run's stages as the runner runs them (with what each needs and its worker task, whose
    workers build their eyes with ``eye_factory``)."""
    return EXPERIMENT.stage_objects(setup, stage_specs(setup), eye_factory)


def prepare(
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
    overwrite: bool = False,
    conflict: ConflictSettings | str | Path | None = None,
) -> RingSetup:
    """:meth:`RingTest.prepare` with the inputs as arguments: the checked setup and its runner."""
    opts = RunOptions.from_call(
        out_dir, world, n_agents, seed, quick, resume, overwrite, config_path, progress, eye_factory=eye_factory
    )
    return EXPERIMENT.prepare(opts, rotations_deg=rotations_deg, margin=margin, conflict=conflict)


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
    conflict: ConflictSettings | str | Path | None = None,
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
        conflict: the cue-conflict part's settings (:class:`~.conflict.ConflictSettings`, or a TOML
            with a ``[conflict]`` table); default the packaged ``conflict.toml`` (``quick``: with its
            ``[quick]`` table).

    Returns the metrics (also in ``ringtest.json``).
    """
    opts = RunOptions.from_call(
        out_dir,
        world,
        n_agents,
        seed,
        quick,
        resume,
        overwrite,
        config_path,
        progress,
        workers=workers,
        scheduler=scheduler,
        eye_factory=eye_factory,
    )
    return EXPERIMENT.run(opts, rotations_deg=rotations_deg, margin=margin, command=command, conflict=conflict)
