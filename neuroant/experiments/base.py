"""The experiment base: what every experiment shares, so that a new one is its stages, analysis and a TOML.

An experiment is a subclass of :class:`Experiment` in its own subpackage of
``neuroant/experiments/`` (``reproduce/``, ``ringtest/``; or a module outside the package), one
instance of it, and one line in the command table (:data:`.commands.COMMANDS`, or
:func:`.commands.register` from outside the package). It implements:

========================  =================================================================
``name``, ``layout``      the subcommand, and its output files (globs under ``--out``)
``stage_funcs``           stage kind -> ``fn(setup, *args) -> plain payload`` (the stages'
                          work, looked up when a stage runs, in this process or a worker)
``prepare(opts, **own)``  check the inputs (:meth:`Experiment.check_inputs` does the common
                          ones), build the configs and the runner (:meth:`Experiment.make_runner`,
                          whose settings are the fingerprint); return the *setup*, a dataclass
                          with a ``runner`` field
``stages(setup)``         the run's stages as :class:`StageSpec` (name, kind, args, needs, cost)
``worker_inputs(setup)``  the validated inputs as a JSON-able dict (``world_spec``: --world), from
``from_inputs(d)``        which a worker rebuilds the setup once per process (runner None)
``inputs_to_load(setup)`` the worlds the stages will see (``preflight`` loads them, and any
                          other input file, before any stage or worker starts)
``write(setup, bar, t0)`` analyse the finished stages and write the outputs (advancing
                          ``bar`` ``write_steps`` times); return the metrics
``add_arguments(p)``,     its own flags (beyond :data:`RUN_FLAGS`) and their values as
``own_options(args)``     keyword arguments of ``run``
``summary(args, m)``      what the command prints at the end (default: where the report is)
========================  =================================================================

and gets from the base: the common flags (:func:`add_run_flags`: ``--out``, ``--seed``,
``--quick``, ``--resume``/``--overwrite``, ``--workers``, ``--scheduler``, ``--agents``, ``--world``,
``--config``, ``--no-progress``), the input checks, the runner (output-folder check,
fingerprint, resume), the worker tasks (:class:`StageTask`: the stage runs the same in a local
process pool or on Dask, and the files do not depend on the number of workers), and the run
skeleton :meth:`Experiment.run` (inputs read -> progress bar -> stages -> analyse and write,
Ctrl-C -> the resume command). Settings TOMLs live in ``configs/`` and are read with :func:`read_packaged`.
"""

from __future__ import annotations

import abc
import argparse
import dataclasses
import json
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

from neuroant.config import MAX_AGENTS
from neuroant.errors import NeuroantError
from neuroant.experiments.config import read_packaged
from neuroant.experiments.executor import (
    add_scheduler_option,
    add_workers_option,
    check_scheduler,
    check_workers,
)
from neuroant.experiments.memory import check_memory, model_configs
from neuroant.experiments.outputs import check_out_dir
from neuroant.experiments.parallel import WorkerRunner, worker_state
from neuroant.experiments.runner import Runner, WorldsAndEyes
from neuroant.experiments.stages import Stage
from neuroant.world.load import world_file

__all__ = [
    "RUN_FLAGS",
    "Experiment",
    "ExperimentError",
    "RunOptions",
    "StageSpec",
    "StageTask",
    "add_run_flags",
    "read_packaged",
]

#: The common flags an experiment may take (:func:`add_run_flags`).
RUN_FLAGS = (
    "world",
    "agents",
    "config",
    "out",
    "seed",
    "quick",
    "resume",
    "overwrite",
    "no_progress",
    "workers",
    "scheduler",
)


#: Largest seed: torch.Generator.manual_seed takes a 64-bit value; a signed 63-bit one fits every stream.
MAX_SEED = 2**63 - 1


def check_finite_options(own: Mapping[str, Any], error: type[NeuroantError]) -> None:
    """Refuse a NaN or infinite float among an experiment's own options (or in a list of them),
    naming the option (the CLI checks its parsed flags the same way, naming the flag)."""
    import math

    for key, value in own.items():
        values = value if isinstance(value, list | tuple) else [value]
        bad = [v for v in values if isinstance(v, float) and not math.isfinite(v)]
        if bad:
            raise error(f"{key}={bad[0]}: must be a finite number")


class ExperimentError(NeuroantError, ValueError):
    """Bad arguments to an experiment (the message names the argument)."""


@dataclass(frozen=True)
class RunOptions:
    """The common options of a run (the flags of :data:`RUN_FLAGS`), checked by :meth:`Experiment.check_inputs`.

    ``eye_factory``: ``(world, grid_spacing_m, config) -> eye`` (tests pass a synthetic eye); with
    local workers it must pickle (a top-level function or class).
    """

    out_dir: Path
    world: str | None = None
    agents: int | None = None
    seed: int = 0
    quick: bool = False
    resume: bool = False
    overwrite: bool = False
    config: str | Path | None = None
    progress: bool = True
    workers: int | None = 1
    scheduler: Any = None
    eye_factory: Callable[[Any, float, Any], Any] | None = None

    @classmethod
    def from_args(cls, args: argparse.Namespace) -> RunOptions:
        """The options of a parsed command line (flags an experiment does not take keep their defaults)."""
        get = vars(args).get
        return cls(
            Path(args.out),
            world=get("world"),
            agents=get("agents"),
            seed=get("seed", 0),
            quick=bool(get("quick", False)),
            resume=bool(get("resume", False)),
            overwrite=bool(get("overwrite", False)),
            config=get("config"),
            progress=not get("no_progress", False),
            workers=get("workers", 1),
            scheduler=get("scheduler"),
        )

    @classmethod
    def from_call(
        cls,
        out_dir: str | Path,
        world: str | None,
        n_agents: int | None,
        seed: int,
        quick: bool,
        resume: bool,
        overwrite: bool,
        config_path: str | Path | None,
        progress: bool,
        /,
        **fields: Any,
    ) -> RunOptions:
        """The options every scripting call takes (``reproduce(...)``, ``run_ringtest(...)`` and their
        ``prepare``), named as those functions name them (``n_agents``, ``config_path``); the callers pass
        them by position, in this order, and any other field (``workers``, ``scheduler``,
        ``eye_factory``) by name."""
        return cls(
            Path(out_dir),
            world=world,
            agents=n_agents,
            seed=seed,
            quick=quick,
            resume=resume,
            overwrite=overwrite,
            config=config_path,
            progress=progress,
            **fields,
        )


@dataclass(frozen=True)
class StageSpec:
    """One stage as an experiment declares it: ``stage_funcs[kind](setup, *args)`` computes its
    payload, saved as ``stages/<name>.pt``; it runs once the stages it ``needs`` have finished;
    ``cost`` is a relative duration (workers take the longest remaining chain first)."""

    name: str
    kind: str
    args: tuple = ()
    needs: tuple[str, ...] = ()
    cost: float = 1.0


def _factory_key(f: Callable | None) -> Any:
    return None if f is None else (getattr(f, "__module__", ""), getattr(f, "__qualname__", repr(f)))


@dataclass(frozen=True)
class StageTask:
    """One stage for a worker (picklable): the experiment (by its class), the run's inputs as JSON
    (:meth:`Experiment.worker_inputs`), the stage kind and arguments, the eye factory.

    Called with the reader of the stages it needs; returns the payload. The worker rebuilds the
    setup and its worlds and eyes once per process (:func:`~.parallel.worker_state`), as a serial
    run builds them once.
    """

    experiment: Experiment
    inputs: str
    kind: str
    args: tuple = ()
    eye_factory: Callable | None = None

    def __call__(self, reader) -> Any:
        exp, f = self.experiment, self.eye_factory
        key = (type(exp).__module__, type(exp).__qualname__, self.inputs, _factory_key(f))
        setup, resources = worker_state(
            key, self.inputs, lambda d: (exp.from_inputs(d), WorldsAndEyes(d.get("world_spec"), f))
        )
        setup = dataclasses.replace(setup, runner=WorkerRunner(resources, reader))
        return exp.run_stage(setup, self.kind, self.args)


# --------------------------------------------------------------------------------------------
# Common flags
# --------------------------------------------------------------------------------------------


def add_run_flags(
    p: argparse.ArgumentParser,
    flags: Sequence[str] = RUN_FLAGS,
    *,
    default_out: str | None = None,
    what: str = "independent stages",
    helps: Mapping[str, str] | None = None,
) -> None:
    """Add the common flags ``flags`` (of :data:`RUN_FLAGS`) to ``p``; ``helps`` replaces a flag's help.

    ``default_out`` None: ``--out`` is required. ``what``: what ``--workers`` and ``--scheduler`` run.
    """
    h = {
        "world": "world file; default: the built-in world (World.mat: the paper's)",
        "agents": "agents",
        "config": "a TOML config to start from (e.g. a fitted config)",
        "out": "output folder",
        "seed": "seed of the agents' random streams (>= 0)",
        "quick": "a small configuration: first looks and tests",
        "resume": "continue an interrupted run from its last finished stage",
        "overwrite": "delete the outputs of a previous run in --out and start afresh",
        "no_progress": "no progress bars (the final line still says where the report is)",
        **(helps or {}),
    }
    unknown = sorted(set(flags) - set(RUN_FLAGS))
    if unknown:
        raise ValueError(f"unknown run flags {unknown} (known: {', '.join(RUN_FLAGS)})")
    for flag in flags:
        if flag == "world":
            p.add_argument("--world", default=None, help=h["world"])
        elif flag == "agents":
            p.add_argument("--agents", type=int, default=None, help=h["agents"])
        elif flag == "config":
            p.add_argument("--config", default=None, help=h["config"])
        elif flag == "out":
            p.add_argument("--out", required=default_out is None, default=default_out, help=h["out"])
        elif flag == "seed":
            p.add_argument("--seed", type=int, default=0, help=h["seed"])
        elif flag == "workers":
            add_workers_option(p, what)
        elif flag == "scheduler":
            add_scheduler_option(p, f"the {what}")
        else:  # quick, resume, overwrite, no_progress: switches
            p.add_argument(f"--{flag.replace('_', '-')}", action="store_true", help=h[flag])


# --------------------------------------------------------------------------------------------
# The base
# --------------------------------------------------------------------------------------------


class Experiment(abc.ABC):
    """The base of every experiment (module docstring: what a subclass implements, what it gets).

    The five abstract methods are what an experiment is; a subclass missing one cannot be made
    (``TypeError`` naming them). ``prepare`` takes the experiment's own options as keywords
    (:meth:`own_options`), so each subclass declares its own signature."""

    name: ClassVar[str] = "experiment"
    description: ClassVar[str] = ""
    #: the files a run writes besides the runner's own (what ``--overwrite`` may delete)
    layout: ClassVar[tuple[str, ...]] = ()
    default_out: ClassVar[str] = "out/experiment"
    #: the common flags it takes, and help texts of its own for some of them
    flags: ClassVar[tuple[str, ...]] = RUN_FLAGS
    flag_help: ClassVar[Mapping[str, str]] = {}
    #: steps of the progress bar after the stages (:meth:`write` advances it)
    write_steps: ClassVar[int] = 1
    min_agents: ClassVar[int] = 1
    error: ClassVar[type[NeuroantError]] = ExperimentError
    stage_funcs: ClassVar[Mapping[str, Callable[..., Any]]] = {}

    # ---- what an experiment implements -------------------------------------------------------
    @abc.abstractmethod
    def prepare(self, opts: RunOptions, **own: Any) -> Any:
        """The run's setup (a dataclass with a ``runner``): checks, presets, the runner."""

    @abc.abstractmethod
    def stages(self, setup: Any) -> list[StageSpec]:
        """Every stage, with what it needs, in the serial run's order."""

    @abc.abstractmethod
    def worker_inputs(self, setup: Any) -> dict[str, Any]:
        """Plain data a worker rebuilds the setup from (:meth:`from_inputs`)."""

    @abc.abstractmethod
    def from_inputs(self, d: dict[str, Any]) -> Any:
        """The setup in a worker, from :meth:`worker_inputs`' data."""

    @abc.abstractmethod
    def write(self, setup: Any, bar: Any, t0: float) -> dict[str, Any]:
        """Analyse the stored stages and write the outputs; returns the metrics."""

    def add_arguments(self, p: argparse.ArgumentParser) -> None:
        """The experiment's own flags (none by default)."""

    def own_options(self, args: argparse.Namespace) -> dict[str, Any]:
        """The experiment's own flags as keyword arguments of :meth:`run` (none by default)."""
        return {}

    def summary(self, args: argparse.Namespace, metrics: dict[str, Any]) -> None:
        print(f"wrote {Path(args.out) / 'report.md'}")  # the one line a script needs, bars or not

    def check_run(self, opts: RunOptions, **own: Any) -> None:
        """Checks before :meth:`prepare` (none by default)."""

    def inputs_to_load(self, setup: Any) -> list[tuple[str, int]]:
        """The worlds ``(name, seed)`` the stages will see: loaded by :meth:`preflight` (none by default)."""
        return []

    def preflight(self, setup: Any) -> None:
        """Read every input file the run needs (the worlds of :meth:`inputs_to_load`; an experiment
        adds its own, e.g. targets) once, before any stage or worker starts: a bad file fails the run
        here, once, naming the file, instead of in every stage. The worlds stay in the runner's cache."""
        for name, seed in self.inputs_to_load(setup):
            setup.runner.world(name, seed)

    def run_stage(self, setup: Any, kind: str, args: tuple) -> Any:
        """Stage ``kind``'s payload: ``stage_funcs[kind](setup, *args)``, looked up now (tests swap one)."""
        return self.stage_funcs[kind](setup, *args)

    # ---- what the base provides --------------------------------------------------------------
    def check_inputs(self, opts: RunOptions) -> None:
        """The common checks, before anything is computed or deleted: the flags, ``--out``, the world file."""
        if isinstance(opts.seed, bool) or not isinstance(opts.seed, int) or not 0 <= opts.seed <= MAX_SEED:
            raise self.error(f"--seed must be an integer >= 0 and <= {MAX_SEED} (2**63 - 1), got {opts.seed!r}")
        a = opts.agents
        if a is not None and (isinstance(a, bool) or not isinstance(a, int) or not self.min_agents <= a <= MAX_AGENTS):
            raise self.error(
                f"--agents must be an integer >= {self.min_agents} and <= {MAX_AGENTS} (config.MAX_AGENTS), got {a!r}"
            )
        check_out_dir(opts.out_dir, opts.resume, opts.overwrite)
        self.check_world(opts.world, "--world")

    def check_memory(self, setup: Any) -> None:
        """Refuse a run whose estimated memory exceeds the limit (:func:`.memory.check_memory`), before
        any stage runs; an experiment whose setup holds no ``configs``/``base`` model config is not checked."""
        agents = getattr(setup, "n_agents", None)
        if isinstance(agents, int):
            check_memory(model_configs(setup), agents, f"{self.name} run")

    def check_world(self, name: str | None, what: str) -> None:
        """Refuse a world that is neither built in nor a file (``what``: the flag or field naming it)."""
        file = world_file(name)
        if file is not None and not file.is_file():
            raise self.error(
                f"{what} {name}: no such file" if what.startswith("--") else f"{what} = {name!r}: no such file"
            )

    def make_runner(self, opts: RunOptions, settings: Mapping[str, Any]) -> Runner:
        """The run's :class:`~.runner.Runner`; ``settings`` (every input) are its fingerprint."""
        return Runner(
            opts.out_dir,
            settings,
            resume=opts.resume,
            progress=opts.progress,
            world_spec=opts.world,
            overwrite=opts.overwrite,
            eye_factory=opts.eye_factory,
            layout=self.layout,
        )

    def stage_objects(self, setup: Any, specs: Sequence[StageSpec], eye_factory: Callable | None = None) -> list[Stage]:
        """The runner's stages for ``specs``: each runs ``stage_funcs[kind](setup, *args)`` here, or
        its :class:`StageTask` in a worker."""
        inputs = json.dumps(self.worker_inputs(setup))

        def fn(kind: str, args: tuple) -> Callable[[], Any]:
            return lambda: self.run_stage(setup, kind, args)

        return [
            Stage(
                s.name,
                fn(s.kind, s.args),
                needs=s.needs,
                cost=s.cost,
                task=StageTask(self, inputs, s.kind, s.args, eye_factory),
            )
            for s in specs
        ]

    def run(self, opts: RunOptions, **own: Any) -> dict[str, Any]:
        """The run skeleton: check, prepare, then with a progress bar the stages (resumable; with
        workers, in worker processes), then :meth:`write`. Returns the metrics."""
        opts = dataclasses.replace(
            opts,
            out_dir=Path(opts.out_dir),
            workers=check_workers(opts.workers),
            scheduler=check_scheduler(opts.scheduler),
        )
        check_finite_options(own, self.error)
        self.check_run(opts, **own)
        setup = self.prepare(opts, **own)
        runner = setup.runner
        stages = self.stage_objects(setup, self.stages(setup), opts.eye_factory)
        t0 = time.perf_counter()
        bar = runner.bar(len(stages) + self.write_steps, self.name)
        with runner, bar:  # Ctrl-C: RunInterrupted (what finished); a failed start: no folder left
            self.check_memory(setup)  # in the run's context: a refused start leaves no folder behind
            self.preflight(setup)
            runner.run_stages(stages, bar, workers=opts.workers, scheduler=opts.scheduler)
            return self.write(setup, bar, t0)

    def add_parser(self, subparsers, name: str | None = None, help: str | None = None) -> argparse.ArgumentParser:
        """Register the experiment's subcommand (common flags, then its own); returns the parser."""
        p = subparsers.add_parser(name or self.name, help=help, description=self.description)
        add_run_flags(p, self.flags, default_out=self.default_out, helps=self.flag_help)
        self.add_arguments(p)
        p.set_defaults(func=self.command)
        return p

    def command(self, args: argparse.Namespace) -> int:
        """The subcommand: :meth:`run` with the parsed flags, then :meth:`summary`."""
        metrics = self.run(RunOptions.from_args(args), **self.own_options(args))
        self.summary(args, metrics)
        return 0
