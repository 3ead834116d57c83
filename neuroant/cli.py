"""The ``neuroant`` command.

Subcommands:

- ``neuroant world --out PATH [--seed S]``: write the procedural default world.
- ``neuroant view [--world PATH] --x X --y Y --heading RAD --out view.png``: save a panorama.
- ``neuroant reproduce [...]``: the paper's experiments as figures, tables and a report.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from pathlib import Path


def _cmd_world(args: argparse.Namespace) -> int:
    from neuroant.world import load_world

    world = load_world(None, args.seed)
    world.save(args.out)
    print(f"wrote {args.out}: {world.n_triangles} triangles (default world, seed {args.seed})")
    return 0


def _cmd_view(args: argparse.Namespace) -> int:
    import cv2
    import numpy as np
    import torch

    from neuroant.vision import render_sky
    from neuroant.world import load_world

    world = load_world(args.world, args.seed)
    xy = torch.tensor([[args.x, args.y]], dtype=torch.float64)
    heading = torch.tensor([args.heading], dtype=torch.float64)
    sky = render_sky(world, xy, heading, eye_height_m=args.eye_height)[0].numpy()
    # sky white, objects dark grey, ground below the horizon darker: like the reference panorama
    img = np.where(sky, 255, 60).astype(np.uint8)
    horizon = int(round(sky.shape[0] * 90 / 105))
    img[horizon:] = np.where(sky[horizon:], 255, 25)
    img = cv2.resize(img, (img.shape[1] * args.scale, img.shape[0] * args.scale), interpolation=cv2.INTER_NEAREST)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(out), img):
        raise SystemExit(f"could not write {out} (is the extension an image format?)")
    print(f"wrote {out}: panorama at ({args.x}, {args.y}) heading {args.heading} rad, {sky.mean():.1%} sky")
    return 0


def _cmd_reproduce(args: argparse.Namespace) -> int:
    from neuroant.experiments.reproduce import reproduce

    reproduce(
        out_dir=Path(args.out),
        world=args.world,
        n_agents=args.agents,
        presets=args.preset,
        seed=args.seed,
        quick=args.quick,
        resume=args.resume,
        config_path=args.config,
        progress=not args.no_progress,
        overwrite=args.overwrite,
    )
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="neuroant", description="The Learning-Vector model of desert-ant learning walks.")
    p.add_argument("--threads", type=int, default=1,
                   help="torch threads (default 1: the simulation is many small ops, which extra threads slow down)")
    sub = p.add_subparsers(dest="command", required=True)

    w = sub.add_parser("world", help="write the procedural default world")
    w.add_argument("--out", required=True, help="output path (.npz native, or a mesh: .obj .ply .stl .glb)")
    w.add_argument("--seed", type=int, default=0)
    w.set_defaults(func=_cmd_world)

    v = sub.add_parser("view", help="save the panorama seen at a pose")
    v.add_argument("--world", default=None, help="world file (.mat, .npz, mesh); default: the built-in world")
    v.add_argument("--seed", type=int, default=0, help="seed of the default world")
    v.add_argument("--x", type=float, default=0.0, help="x, metres")
    v.add_argument("--y", type=float, default=0.0, help="y, metres")
    v.add_argument("--heading", type=float, default=0.0, help="heading, radians CCW from +x")
    v.add_argument("--eye-height", type=float, default=0.01, help="metres")
    v.add_argument("--scale", type=int, default=3, help="pixel magnification of the saved image")
    v.add_argument("--out", required=True, help="image path (.png)")
    v.set_defaults(func=_cmd_view)

    r = sub.add_parser("reproduce", help="run the paper's experiments and write figures, tables and a report")
    r.add_argument("--world", default=None, help="world file; default: the built-in world (World.mat: the paper's)")
    r.add_argument("--agents", type=int, default=None, help="agents (default 10; 3 with --quick)")
    r.add_argument("--preset", action="append", default=None,
                   help="experiment preset (repeatable): a TOML in neuroant/experiments/configs/; default: all of them")
    r.add_argument("--config", default=None, help="a TOML config to start from (e.g. a fitted config; model sections and an optional [experiment])")
    r.add_argument("--out", default="out/reproduce")
    r.add_argument("--seed", type=int, default=0)
    r.add_argument("--quick", action="store_true", help="apply the quick overlay (neuroant/experiments/configs/quick.toml): first looks and tests, well under a minute")
    r.add_argument("--resume", action="store_true", help="continue an interrupted run from its last finished stage")
    r.add_argument("--overwrite", action="store_true", help="delete the outputs of a previous run in --out and start afresh")
    r.add_argument("--no-progress", action="store_true", help="no progress bars")
    r.set_defaults(func=_cmd_reproduce)

    for name, (module, help_) in _EXTRA_COMMANDS.items():
        importlib.import_module(module).add_parser(sub, name, help_)
    return p


# Subcommands defined next to their code: name -> (module with add_parser(sub, name, help), help)
_EXTRA_COMMANDS = {
    "fit": ("fit.cli", "fit Learning-Vector constants to ethological statistics"),
    "ringtest": ("neuroant.experiments.ringtest", "compare vector-sum and ring-attractor fusion"),
}


def main(argv: list[str] | None = None) -> int:
    import torch

    from neuroant.errors import NeuroantError

    args = build_parser().parse_args(argv)
    if args.threads < 1:
        print(f"neuroant: error: --threads must be >= 1, got {args.threads}", file=sys.stderr)
        return 2
    torch.set_num_threads(args.threads)
    try:
        return int(args.func(args) or 0)
    except (NeuroantError, ValueError, FileNotFoundError) as e:  # bad input: a clear message, not a traceback
        print(f"neuroant {args.command}: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as e:  # Ctrl-C: one line (what finished, how to continue), the shell's 130
        from neuroant.experiments.outputs import interrupt_line

        print(f"neuroant {args.command}: {interrupt_line(e, 'neuroant', sys.argv[1:] if argv is None else argv)}",
              file=sys.stderr)
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
