"""``neuroant reproduce``: the paper's experiments (spec section 8) as figures, tables and a report.

Each preset's TOML (``configs/<preset>.toml``) declares what it runs in ``[experiment] stages``:

- ``walks``: the learning walks (stage ``walks-<preset>``);
- ``homing``: the homing test after each walk (``homing-<preset>``, needs ``walks``);
- ``heatmaps``: MBON heat maps after each walk (``heatmaps-<preset>``, needs ``walks``);
- ``rotation``: the walks with the panorama rotated by ``rotate_world_deg`` after each of
  ``rotate_after_walks``, plus the unrotated control (stored as ``walks-<preset>``).

``control`` and ``comparisons`` name another preset of the run and what to compare with it. The
run is an :class:`~neuroant.experiments.base.Experiment` (resumable, hashed, fingerprinted, with
workers); the shared types are :mod:`.setup`'s, the inputs :mod:`.presets`', the stages
:mod:`.stages`', the analysis :mod:`.analysis`', figures and the report :mod:`.report`'s, the
trajectories and agents :mod:`.files`'.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

from neuroant.config import ModelConfig
from neuroant.experiments.base import Experiment, RunOptions, StageSpec
from neuroant.experiments.config import ExperimentConfig, load_overlay
from neuroant.experiments.reproduce.presets import build_presets, run_settings
from neuroant.experiments.reproduce.setup import (
    DEFAULT_AGENTS,
    LAYOUT,
    WALK_LABELS,
    Preset,
    ReproduceError,
    Setup,
)
from neuroant.experiments.reproduce.stages import STAGE_FUNCS, stage_specs
from neuroant.experiments.stages import Stage

__all__ = ["EXPERIMENT", "Reproduce", "add_parser", "prepare", "reproduce", "stage_list"]


class Reproduce(Experiment):
    """``neuroant reproduce`` on the experiment base (stages: :mod:`.stages`; outputs: :meth:`write`)."""

    name = "reproduce"
    description = (
        "Run the paper's experiments (presets) and write figures, tables, metrics.json and report.md to --out."
    )
    layout = LAYOUT
    default_out = "out/reproduce"
    write_steps = 3
    error = ReproduceError
    stage_funcs = STAGE_FUNCS
    flag_help = {
        "agents": "agents (unset: 10; 3 with --quick)",
        "config": "a TOML config to start from (e.g. a fitted config; model sections and an optional [experiment])",
        "quick": "apply the quick overlay (neuroant/experiments/configs/quick.toml): first looks and tests",
    }

    def add_arguments(self, p: argparse.ArgumentParser) -> None:
        p.add_argument(
            "--preset",
            action="append",
            default=None,
            help="experiment preset (repeatable): a TOML in neuroant/experiments/configs/, or presets joined by '+' "
            "(snapshot-walks+panorama-rotation: the second's TOML laid over the first's); unset: the paper's",
        )

    def own_options(self, args: argparse.Namespace) -> dict[str, Any]:
        return {"presets": args.preset}

    # its own options as keywords (Experiment.own_options): its own signature, not the base's **own
    def prepare(  # type: ignore[override]
        self,
        opts: RunOptions,
        presets: list[str] | None = None,
        overrides: dict[str, Any] | None = None,
        figures: bool = True,
    ) -> Setup:
        """Check the inputs (the one place), build the configs and the runner (refusing a mismatched resume).

        ``--out`` is checked first and the runner (which creates it, or clears it with ``overwrite``)
        is built last, so bad inputs neither compute nor delete anything, nor leave a folder behind.
        """
        self.check_inputs(opts)
        n_agents = opts.agents
        if n_agents is None:
            n_agents = (load_overlay("quick").agents or DEFAULT_AGENTS) if opts.quick else DEFAULT_AGENTS
        built = build_presets(presets, opts.quick, opts.config, overrides)
        from neuroant.world import resolve_world_name

        for p in built.values():
            if p.model.walks.n_walks > len(WALK_LABELS):  # the analysis labels walks LW1..LW8: fail before simulating
                raise ReproduceError(
                    f"preset {p.name!r}: walks.n_walks = {p.model.walks.n_walks}: reproduce analyses "
                    f"at most {len(WALK_LABELS)} walks"
                )
            self.check_world(resolve_world_name(opts.world, p.experiment.world), f"preset {p.name!r}: experiment.world")
        settings = run_settings(
            built, opts.world, n_agents, opts.seed, opts.quick, lambda w: resolve_world_name(opts.world, w)
        )
        runner = self.make_runner(opts, settings)
        return Setup(opts.out_dir, n_agents, opts.seed, opts.quick, opts.world, built, runner, figures)

    def stages(self, setup: Setup) -> list[StageSpec]:
        return stage_specs(setup)

    def inputs_to_load(self, setup: Setup) -> list[tuple[str, int]]:
        r = setup.runner
        return list(
            dict.fromkeys((r.world_name(p.experiment.world), p.experiment.world_seed) for p in setup.presets.values())
        )

    def preflight(self, setup: Setup) -> None:
        super().preflight(setup)
        from neuroant.analysis.targets import load_targets

        load_targets()  # the analysis' targets file: checked before the stages, not after them

    def run_stage(self, setup: Setup, kind: str, args: tuple) -> Any:
        return self.stage_funcs[kind](setup, setup.presets[args[0]])

    def worker_inputs(self, setup: Setup) -> dict[str, Any]:
        """The run's validated inputs: the presets' resolved configs (no config file is read again),
        agents, seed, world option, run folder."""
        return {
            "out_dir": str(setup.out_dir),
            "n_agents": setup.n_agents,
            "seed": setup.seed,
            "quick": setup.quick,
            "world_spec": setup.world_spec,
            "presets": [[n, p.model.to_dict(), p.experiment.to_dict()] for n, p in setup.presets.items()],
        }

    def from_inputs(self, d: dict[str, Any]) -> Setup:
        presets = {n: Preset(n, ModelConfig.from_dict(m), ExperimentConfig.from_dict(e)) for n, m, e in d["presets"]}
        return Setup(Path(d["out_dir"]), d["n_agents"], d["seed"], d["quick"], d["world_spec"], presets, None)

    def write(self, setup: Setup, bar, t0: float) -> dict[str, Any]:
        # here, not at the top: a worker process imports this module for its stages only
        from neuroant.experiments.reproduce.analysis import HOMING_COLUMNS, analyse
        from neuroant.experiments.reproduce.files import write_agent_files, write_trajectories_table
        from neuroant.experiments.reproduce.report import figures as draw_figures
        from neuroant.experiments.reproduce.report import report

        runner = setup.runner
        analysis = analyse(setup)
        runner.write_csv("walks.csv", analysis["walk_rows"])
        runner.write_csv("homing.csv", analysis["homing_rows"], columns=HOMING_COLUMNS)
        bar.update(1)
        files = {"trajectories": write_trajectories_table(setup), **write_agent_files(setup)}
        figs = draw_figures(setup, analysis) if setup.figures else {}
        runner.record(*(setup.out_dir / f for f in figs.values()))
        runner.record(*(setup.out_dir / f for f in files.values()))
        bar.update(1)
        wall = time.perf_counter() - t0
        metrics = analysis["metrics"]
        metrics["figures"] = figs
        metrics["files"] = files
        metrics["wall_time_s"] = wall
        metrics["stage_wall_s"] = runner.stage_wall_all_runs_s
        runner.write_json("metrics.json", metrics)
        runner.record(report(setup, analysis, figs, wall, files))
        bar.update(1)
        return metrics


EXPERIMENT = Reproduce()


def add_parser(subparsers, name: str = "reproduce", help: str | None = None) -> argparse.ArgumentParser:
    """Register ``neuroant reproduce`` (the command table's entry)."""
    return EXPERIMENT.add_parser(subparsers, name, help)


def stage_list(setup: Setup) -> list[Stage]:
    """The run's stages as the runner runs them (with what each needs and its worker task)."""
    return EXPERIMENT.stage_objects(setup, stage_specs(setup))


def prepare(
    out_dir: str | Path,
    world: str | None,
    n_agents: int | None,
    presets: list[str] | None,
    seed: int,
    quick: bool,
    resume: bool,
    config_path: str | Path | None,
    progress: bool,
    overwrite: bool = False,
    overrides: dict[str, Any] | None = None,
) -> Setup:
    """:meth:`Reproduce.prepare` with the inputs as arguments: the checked setup and its runner."""
    opts = RunOptions.from_call(out_dir, world, n_agents, seed, quick, resume, overwrite, config_path, progress)
    return EXPERIMENT.prepare(opts, presets=presets, overrides=overrides)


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
    overwrite: bool = False,
    workers: int = 1,
    overrides: dict[str, Any] | None = None,
    figures: bool = True,
    scheduler: Any = None,
) -> dict:
    """Run the experiments and write ``figures/``, ``metrics.json``, ``walks.csv``, ``homing.csv``, ``report.md``,
    ``trajectories.csv.gz`` (``.parquet`` with pyarrow) and ``agents/<preset>.safetensors`` (+ ``.json``).

    Args:
        world: a world file, 'default' or 'empty'; None: each preset's ``experiment.world``.
        n_agents: default 10 (``quick``: the overlay's ``run.agents``, 3).
        presets: preset names (default: the paper's, :data:`~neuroant.experiments.config.PAPER_PRESETS`;
            the model variants run only when named); ``A+B`` joins two (B's TOML laid over A's, e.g.
            ``snapshot-walks+panorama-rotation``: the rotation experiment on the variant's model).
        quick: apply the ``configs/quick.toml`` overlay.
        resume: continue the finished stages of an interrupted run with the same inputs.
        overwrite: delete a previous run's outputs in ``out_dir`` first (without it and without
            ``resume`` a non-empty ``out_dir`` is refused).
        config_path: a TOML/YAML config to start from (model sections, optional ``[experiment]``).
        workers: worker processes for independent stages (``--workers``); 1: every stage in this
            process, as before. The outputs are the same for any number (stages are keyed by the
            seed and read only the stages they need), apart from the timing fields.
        scheduler: a Dask scheduler address (``--scheduler tcp://HOST:8786``), ``Client`` or
            ``LocalCluster``: the stages run on its workers instead (``workers`` is then unused;
            they must see ``out_dir`` and the world and config files).
        figures: draw ``figures/`` (False: the tables, metrics and a report without images, e.g.
            for the many runs of a sweep).
        overrides: dotted config fields (``{"mushroom_body.eta": 0.005}``) set on every preset after
            its TOML (what a sweep varies); part of the fingerprint.

    Returns the metrics dict (also in ``metrics.json``).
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
    )
    return EXPERIMENT.run(opts, presets=presets, overrides=overrides, figures=figures)
