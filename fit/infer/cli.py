"""``neuroant infer``: the posterior of neuroant fit's constants by simulation-based inference (sbi NPE).

Simulates populations with constants drawn from the prior, trains a neural posterior estimator on
them, and writes the posterior of the data (the shipped targets, --targets, or tracked walks with
--trajectories), its predictive check, its calibration (SBC), a recovery of known constants and
a learning curve to --out. Simulations run on --workers or a Dask --scheduler. Settings: --infer-config
(default fit/configs/infer.toml); --quick lays fit/configs/infer_quick.toml over it (a few
minutes); the flags below override both. Registered into the neuroant command by add_parser;
also runnable as python -m fit.infer.cli.
"""

from __future__ import annotations

import argparse
import sys


def _add_arguments(p: argparse.ArgumentParser) -> None:
    from fit.cli import add_track_arguments
    from neuroant.experiments.executor import add_scheduler_option, add_workers_option

    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--infer-config", default=None, help="inference TOML (default fit/configs/infer.toml)")
    p.add_argument(
        "--quick",
        action="store_true",
        help="lay fit/configs/infer_quick.toml over the settings: 3 constants, 2 walks, 120 simulations, a few minutes",
    )
    p.add_argument("--targets", default=None, help="targets CSV (default: the shipped Melophorus bagoti file)")
    p.add_argument(
        "--trajectories",
        default=None,
        help="tracked learning walks (CSV: ant, walk, t, x_m, y_m[, event]): infer from their statistics",
    )
    add_track_arguments(p)
    p.add_argument("--params", default=None, help="comma-separated constants, as neuroant fit's --params")
    p.add_argument("--walks", type=int, default=None, help="walks 1..K")
    p.add_argument("--agents", type=int, default=None, help="agents a simulation")
    p.add_argument(
        "--moments",
        default=None,
        help="per walk and statistic, the moments over ants compared: 'mean' (default) or 'mean,sd'",
    )
    p.add_argument(
        "--batch", type=int, default=None, help="simulations walked as one batch of agents (speed only; default 16)"
    )
    p.add_argument("--simulations", type=int, default=None, help="training simulations (more with --resume: extend)")
    p.add_argument("--world", default=None, help="'default' (procedural), 'empty' or a world file")
    p.add_argument("--seed", type=int, default=None, help="seed of the prior draws, populations and training")
    p.add_argument("--gradient-fit", default=None, help="a neuroant fit output folder: mark its estimate")
    p.add_argument("--resume", action="store_true", help="continue the run in --out (stored simulations reused)")
    p.add_argument("--overwrite", action="store_true", help="delete a previous run's files in --out first")
    g = p.add_mutually_exclusive_group()
    g.add_argument(
        "--calibrate",
        dest="calibrate",
        action="store_true",
        default=True,
        help="simulation-based calibration on held-out simulations (default)",
    )
    g.add_argument("--no-calibrate", dest="calibrate", action="store_false", help="skip the calibration")
    p.add_argument("--calibration", type=int, default=None, metavar="N", help="held-out simulations of the calibration")
    p.add_argument(
        "--recovery",
        type=int,
        default=None,
        metavar="N",
        help="N synthetic data sets from known constants through the trained estimator (0: none)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    add_workers_option(p, "simulations")
    add_scheduler_option(p, "the simulations")


def settings_from_args(args: argparse.Namespace):
    """The :class:`fit.infer.settings.InferSettings` of a parsed command line."""
    from fit.infer.settings import InferSettings

    s = InferSettings.load(args.infer_config, quick=args.quick)
    return s.updated(
        targets=args.targets,
        trajectories=args.trajectories,
        params=args.params,
        walks=args.walks,
        agents=args.agents,
        batch=args.batch,
        moments=args.moments,
        simulations=args.simulations,
        calibration=args.calibration,
        recovery=args.recovery,
        world=args.world,
        seed=args.seed,
        gradient_fit=args.gradient_fit,
        track_step_m=args.step_m,
        track_columns=args.track_columns,
        nest_xy_m=list(args.nest_xy) if args.nest_xy is not None else None,
    )


def run(args: argparse.Namespace) -> int:
    """Run ``neuroant infer`` from parsed arguments; prints the posterior table."""
    import torch

    from fit.infer.run import run_infer
    from neuroant.experiments.executor import check_scheduler, check_workers

    threads = getattr(args, "threads", None)
    torch.set_num_threads(threads if threads else 1)
    workers = check_workers(getattr(args, "workers", None))
    scheduler = check_scheduler(getattr(args, "scheduler", None))
    settings = settings_from_args(args)
    settings.__post_init__()  # the overrides checked as the file's values are
    result = run_infer(
        settings,
        args.out,
        workers=workers,
        scheduler=scheduler,
        resume=args.resume,
        calibrate=args.calibrate,
        overwrite=args.overwrite,
        progress=not args.no_progress,
    )
    print(f"{'parameter':16s} {'median':>10s} {'5%':>10s} {'95%':>10s} contraction")
    for r in result.summary:
        print(
            f"{r['parameter']:16s} {r['median']:10.4g} {r['q05']:10.4g} {r['q95']:10.4g} {r['contraction']:6.2f}"
            + ("  identified" if r["identified"] else "")
        )
    if result.calibration:
        cov = ", ".join(
            f"{n} {v['coverage']['50%']:.2f}/{v['coverage']['90%']:.2f}"
            for n, v in result.calibration["parameters"].items()
        )
        print(f"coverage of the 50%/90% intervals: {cov}")
    if result.recovery:
        rec = ", ".join(f"{n} {v['inside']:.2f}" for n, v in result.recovery["parameters"].items())
        print(f"recovery, truth inside the 90% interval: {rec}")
    t = result.timings
    print(f"{t.get('simulations_run', 0)} simulations in {t['simulate_s']:.0f} s; total {t['total_s']:.0f} s")
    print(f"report: {result.files['report']}")
    return 0


def add_parser(sub, name: str, help_: str) -> argparse.ArgumentParser:
    """Register ``infer`` on the ``neuroant`` command's subparsers (the command table, ``neuroant.experiments.commands``)."""
    from neuroant.experiments.commands import HelpFormatter, plain_text

    p = sub.add_parser(name, help=help_, description=plain_text(__doc__), formatter_class=HelpFormatter)
    _add_arguments(p)
    p.set_defaults(func=run)
    return p


def main(argv: list[str] | None = None) -> int:
    """``python -m fit.infer.cli [flags]``: the command without the ``neuroant`` wrapper."""
    from neuroant.errors import NeuroantError
    from neuroant.experiments.commands import HelpFormatter, plain_text

    p = argparse.ArgumentParser(
        prog="python -m fit.infer.cli", description=plain_text(__doc__), formatter_class=HelpFormatter
    )
    _add_arguments(p)
    args = p.parse_args(argv)
    try:
        return run(args)
    except (NeuroantError, ValueError, FileNotFoundError) as e:
        print(f"neuroant infer: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("neuroant infer: interrupted; the finished simulations are stored: rerun with --resume", file=sys.stderr)
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
