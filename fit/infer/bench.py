"""``python -m fit.infer.bench``: the inference simulator's CPU seconds per simulation, walked one
population at a time against batches of populations (``infer.batch``), and whether the summaries
are the same bit for bit.

The simulations are the default run's first ``--draws`` training draws (prior and population
seeds of ``fit/configs/infer.toml``), in this process at one torch thread; each batch size is
timed ``--repeats`` times (CPU seconds: the figure does not depend on other load, unlike wall
time) and the median is printed, after one untimed pass that fills the eye's view cache.
"""

from __future__ import annotations

import argparse
import statistics
import time


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m fit.infer.bench", description=__doc__.splitlines()[0])
    p.add_argument("--world", default="paper", help="world name or file (default: paper, World.mat)")
    p.add_argument("--draws", type=int, default=32, help="prior draws (default 32)")
    p.add_argument("--batches", default="1,16", help="comma-separated batch sizes (default 1,16)")
    p.add_argument("--repeats", type=int, default=3, help="timings per batch size (default 3)")
    args = p.parse_args(argv)
    import numpy as np
    import torch

    from fit.infer.observation import simulator_spec
    from fit.infer.prior import build_prior
    from fit.infer.settings import InferSettings
    from fit.infer.simulator import TRAIN, _state, draw, run_many

    torch.set_num_threads(1)
    s = InferSettings.load(None).updated(world=args.world)
    model = s.model_config()
    prior = build_prior(s.params, s.walks, model, s.prior)
    spec = simulator_spec(s, ("max_distance_m", "area_m2"), model, prior)
    _state(spec)  # the world and eye built once, outside the timings
    jobs = []
    for i in range(args.draws):
        z, seed = draw(prior, s.seed, TRAIN, i)
        jobs.append((i, prior.to_x(z), seed))
    sizes = [int(v) for v in args.batches.split(",")]
    run_many(spec, jobs, 1, lambda *_: None, batch=max(sizes))  # untimed: fills the view cache every size reads
    summaries: dict = {}
    print(f"{args.draws} simulations of {s.agents} agents x {s.walks} walks, world {args.world!r}, one thread")
    for b in sizes:
        cpu = []
        for _ in range(args.repeats):
            got: dict = {}

            def keep(i, x, _agents, _seconds, into=got):
                into[i] = x

            c0 = time.process_time()
            run_many(spec, jobs, 1, keep, batch=b)
            cpu.append((time.process_time() - c0) / args.draws)
        summaries[b] = got
        print(
            f"batch {b:>3}: {statistics.median(cpu):.2f} s CPU a simulation (median of {args.repeats}: "
            f"{', '.join(f'{c:.2f}' for c in cpu)})"
        )
    first = next(iter(summaries.values()))
    same = all(np.array_equal(first[i], other[i], equal_nan=True) for other in summaries.values() for i in first)
    print(f"summaries identical across batch sizes: {same}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
