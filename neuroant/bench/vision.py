"""Vision benchmark: views/s of render + Zernike amplitudes, and the amplitude-grid error.

``python -m neuroant.bench vision [--world PATH] [--batches 1,64,512] [--runs 5] [--threads 2]
[--backend auto|c|torch] [--grid-error] [--compile]``. Positions are uniform within 3 m of the
nest (the learning-walk area), seeded. Each figure is the median of ``--runs`` timed runs after
one warm-up run; the CPU time per view is printed too, because the machine is shared and wall
time is noisy. ``--backend`` picks the renderer (default ``auto``: the C kernel if it builds);
the one that ran is printed.

``--compile`` also builds ``Eye(world, compile=True, backend="torch")``, prints its first-call
(compile) time separately (cold or warm depending on inductor's on-disk cache,
``TORCHINDUCTOR_CACHE_DIR``), checks its amplitudes against eager, and times eager and compiled
back to back per batch.
"""

from __future__ import annotations

import argparse
import math
import statistics
import time
from pathlib import Path

import torch

PROJECT_ROOT = Path(__file__).resolve().parents[2]
DEFAULT_WORLD = PROJECT_ROOT.parent / "shared" / "worlds" / "World.mat"


def _load_world(path: str | None):
    import neuroant.world as nw

    if path is not None:
        return nw.World.from_mat(path), path
    if DEFAULT_WORLD.exists():
        return nw.World.from_mat(DEFAULT_WORLD), str(DEFAULT_WORLD)
    default = getattr(nw, "default_world", None)
    if default is None:
        raise SystemExit(f"no world: pass --world PATH ({DEFAULT_WORLD} is absent)")
    return (default() if callable(default) else default), "neuroant.world.default_world"


def _positions(n: int, radius_m: float, seed: int) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    r = radius_m * torch.rand(n, generator=g).sqrt()
    a = 2 * math.pi * torch.rand(n, generator=g)
    return torch.stack([r * torch.cos(a), r * torch.sin(a)], dim=1)


def _time(fn, runs: int) -> tuple[float, float]:
    """Median wall and CPU seconds of ``runs`` calls after one warm-up call."""
    fn()
    wall, cpu = [], []
    for _ in range(runs):
        w, c = time.perf_counter(), time.process_time()
        fn()
        wall.append(time.perf_counter() - w)
        cpu.append(time.process_time() - c)
    return statistics.median(wall), statistics.median(cpu)


def _compare_compiled(world, eye, batches: list[int], runs: int) -> None:
    """Compile time, agreement with eager, and eager vs compiled views/s (interleaved runs)."""
    from neuroant.vision import Eye

    compiled = Eye(world, compile=True, backend="torch")
    xy = _positions(64, 3.0, seed=64)
    t = time.perf_counter()
    amp = compiled.amplitudes(xy)
    first = time.perf_counter() - t
    state = "compiled" if compiled._stages.compiled else "FELL BACK TO EAGER"
    print(f"Eye(compile=True): first call (batch 64, compiles) {first:.1f} s; {state}")
    ref = eye.amplitudes(xy)
    print(f"  max |compiled - eager| amplitude: {(amp - ref).abs().max():.2e} (max |eager| {ref.abs().max():.2f})")
    for b in batches:
        xy = _positions(b, 3.0, seed=b)
        t = time.perf_counter()
        compiled.amplitudes(xy)  # a new shape: a recompile would show here
        first = time.perf_counter() - t
        rates = {"eager": [], "compiled": []}
        for _ in range(runs):
            for name, e in (("eager", eye), ("compiled", compiled)):
                t = time.perf_counter()
                e.amplitudes(xy)
                rates[name].append(b / (time.perf_counter() - t))
        e_rate, c_rate = (statistics.median(rates[k]) for k in ("eager", "compiled"))
        print(
            f"  batch {b:5d}: eager {e_rate:6.0f}  compiled {c_rate:6.0f} views/s  "
            f"(x{c_rate / e_rate:.2f}; first call at this batch {first:.2f} s)"
        )


def main(argv: list[str] | None = None) -> int:
    from neuroant.vision import AmplitudeGrid, Eye

    p = argparse.ArgumentParser(prog="python -m neuroant.bench vision", description=__doc__.splitlines()[0])
    p.add_argument("--world", default=None, help=f"World.mat path (default {DEFAULT_WORLD})")
    p.add_argument("--batches", default="1,64,512", help="comma-separated batch sizes")
    p.add_argument("--runs", type=int, default=5, help="timed runs per figure (median)")
    p.add_argument("--threads", type=int, default=2, help="torch.set_num_threads")
    p.add_argument("--backend", choices=("auto", "c", "torch"), default="auto", help="renderer (default auto)")
    p.add_argument("--grid-error", action="store_true", help="also measure AmplitudeGrid error vs direct")
    p.add_argument("--compile", action="store_true", help="also time Eye(world, compile=True)")
    args = p.parse_args(argv)
    torch.set_num_threads(args.threads)
    world, source = _load_world(args.world)
    eye = Eye(world, backend=args.backend)
    print(f"world: {source} ({world.triangles.shape[0]} triangles); threads: {args.threads}; runs: {args.runs}")
    print(f"backend: {eye.backend} ran (--backend {args.backend}; Eye's default is auto: the C kernel if it builds)")
    print("render + 81 Zernike amplitudes (Eye.amplitudes), positions within 3 m of the nest")
    best = 0.0
    for b in [int(s) for s in args.batches.split(",")]:
        xy = _positions(b, 3.0, seed=b)
        wall, cpu = _time(lambda: eye.amplitudes(xy), args.runs)
        best = max(best, b / wall)
        print(f"  batch {b:5d}: {b / wall:8.0f} views/s   ({1e6 * cpu / b:7.0f} us CPU/view)")
        heading = torch.zeros(b)
        wall, cpu = _time(lambda: eye.sky(xy, heading), args.runs)
        print(f"  batch {b:5d}: {b / wall:8.0f} views/s sky mask only ({1e6 * cpu / b:7.0f} us CPU/view)")
    print(f"best render + amplitudes: {best:.0f} views/s")
    if args.compile:
        eager = eye if eye.backend == "torch" else Eye(world, backend="torch")  # compiled vs eager torch
        _compare_compiled(world, eager, [int(s) for s in args.batches.split(",")], args.runs)

    grid = AmplitudeGrid(eye, 0.02)
    xy = _positions(512, 0.3, seed=7)
    grid(xy)  # fill the tiles
    wall, _ = _time(lambda: grid(xy), args.runs)
    print(f"AmplitudeGrid(0.02 m) cached lookup, batch 512: {512 / wall:.0f} views/s")

    if args.grid_error:
        xy = _positions(300, 3.0, seed=1)
        direct = eye.amplitudes(xy)
        print("AmplitudeGrid error vs direct amplitudes (relative L1, 300 points within 3 m):")
        for spacing in (0.005, 0.01, 0.02, 0.05, 0.1):
            approx = AmplitudeGrid(eye, spacing)(xy)
            rel = (approx - direct).abs().sum(1) / direct.abs().sum(1)
            print(f"  spacing {spacing:5.3f} m: median {rel.median():.4f}  max {rel.max():.4f}")
    return 0
