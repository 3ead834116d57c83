"""The simulator of the inference: constants -> a population's walks -> summary statistics, stored as plain data.

One simulation is a population of ``N`` agents walking ``K`` learning walks on the batched
engine (:func:`neuroant.sim.walks.run_learning_walks`) at the constants ``x``, mapped onto the
model by ``neuroant fit``'s own :meth:`fit.params.FitParameters.assign` (several populations walk
as one batch, each with its own constants: :func:`simulate_populations`), measured exactly
(:func:`neuroant.analysis.measures.walk_table`: maximum distance, union area, tortuosity, scans,
steps). Its summary statistics are, per walk ``k`` and statistic ``s``, the mean and s.d. (ddof 1)
over the agents: ``x (K * S * M,)`` ordered walk, statistic, moment (``moments``: mean, and sd
unless left out) -- the shape of the targets.

Simulation ``i`` of stream ``s`` draws its constants from the prior and its population seed from
``numpy.random.default_rng([seed, s, i])``, so it is the same whatever the order, the workers or
the number of runs it took: a store (:class:`SimulationStore`, ``.npz`` with
``allow_pickle=False`` plus a JSON key) is resumed and extended by simulating only the missing
indices. Streams: 0 training, 1 calibration (held out), 2 posterior predictive, 3 a synthetic
observation, 4 recovery (synthetic data sets from known constants). ``workers`` > 1 runs them on a
local process pool, ``scheduler`` on a Dask cluster: the same results either way.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from fit.infer.settings import MOMENTS
from neuroant.errors import NeuroantError

LOG = logging.getLogger("neuroant.fit.infer")
TRAIN, CALIBRATION, PREDICTIVE, OBSERVATION, RECOVERY = 0, 1, 2, 3, 4


class SimulationStoreError(NeuroantError, ValueError):
    """A stored simulation file does not belong to this run or is not plain data; the message names it."""


@dataclass(frozen=True)
class SimulatorSpec:
    """What a simulation needs, as plain data (sent to worker processes as JSON).

    ``model`` is :meth:`ModelConfig.to_dict`; ``names`` the fitted constants; ``statistics`` the
    measured statistics; ``world``/``world_seed`` the world :func:`neuroant.world.load_world` reads.
    """

    names: tuple
    walks: int
    agents: int
    statistics: tuple
    model: dict
    world: str
    world_seed: int
    moments: tuple = MOMENTS

    def key(self) -> str:
        """A digest of everything that shapes a simulation (and, for a file world, its bytes)."""
        d = asdict(self)
        p = Path(self.world)
        if self.world not in ("default", "empty", "") and p.is_file():
            d["world_sha256"] = hashlib.sha256(p.read_bytes()).hexdigest()
        return hashlib.sha256(json.dumps(d, sort_keys=True, default=list).encode()).hexdigest()

    def x_names(self) -> list[str]:
        return [f"LW{k + 1}.{s}.{m}" for k in range(self.walks) for s in self.statistics for m in self.moments]


# ---- one simulation ------------------------------------------------------------------------------
_STATE: dict = {}
_STATE_LOCK = threading.Lock()  # a Dask worker with threads (processes=False) shares this process


def _state(spec: SimulatorSpec):
    """The model, eye and parameter map of ``spec``, built once per process."""
    key = json.dumps(asdict(spec), sort_keys=True, default=list)
    with _STATE_LOCK:
        if key not in _STATE:
            from fit.params import FitParameters
            from neuroant.config import ModelConfig
            from neuroant.vision import WorldView
            from neuroant.world import load_world

            config = ModelConfig.from_dict(spec.model)
            world = load_world(spec.world or None, spec.world_seed)
            eye = WorldView(world, eye_height_m=config.vision.eye_height_m, grid_spacing_m=config.vision.grid_spacing_m)
            _STATE.clear()
            _STATE[key] = (config, eye, FitParameters(list(spec.names), config))
        return _STATE[key]


def simulate_populations(spec: SimulatorSpec, xs: np.ndarray, pop_seeds: Sequence[int]) -> np.ndarray:
    """``(M, K, S, N)`` the exact measures of ``M`` populations, population ``i`` at constants
    ``xs[i] (P,)`` (natural units) seeded by ``pop_seeds[i]``, walked as one batch of ``M N`` agents.

    Population ``i`` is wired and keyed from its own seed exactly as
    :func:`neuroant.sim.walks.run_learning_walks` does for ``N`` agents alone, and its constants
    enter as per-agent values (Learning-Vector constants ``(B,)``, the per-walk table ``(K, B)``).
    The engine is batch-invariant and these maps are elementwise, so each population's walks are
    those it walks alone, whatever it is batched with (a test checks it bit for bit); one batch
    amortises the engine's fixed cost per time step over the populations, until its slowest agent
    ends (``python -m fit.infer.bench`` measures the gain).
    """
    import torch

    from neuroant.analysis import measures
    from neuroant.brain import MushroomBody
    from neuroant.brain.build import build_brain, build_learning_vector
    from neuroant.sim import random as rng
    from neuroant.sim.policies import WalkValues
    from neuroant.sim.walks import run_learning_walks

    config, eye, params = _state(spec)
    xs = np.asarray(xs, dtype=np.float64).reshape(len(pop_seeds), -1)
    M, N, K = xs.shape[0], spec.agents, spec.walks
    mbs, keys, tables, constants = [], [], [], []
    for x, seed in zip(xs, pop_seeds):
        gen = torch.Generator().manual_seed(int(seed))  # the draws' order of run_learning_walks: wiring, then keys
        mbs.append(MushroomBody(n_agents=N, generator=gen, config=config.mushroom_body))
        keys.append(rng.agent_keys(N, gen))
        table, lv = params.assign(torch.tensor(x, dtype=torch.float64), config, K)
        tables.append(table)
        constants.append(lv)
    per_agent = {f: torch.stack([getattr(t, f) for t in tables], 1).repeat_interleave(N, 1) for f in WalkValues._fields}
    lv_values = {n: torch.stack([c[n] for c in constants]).repeat_interleave(N) for n in constants[0]}
    brain = build_brain(
        config, mb=MushroomBody.concat(mbs), lv=build_learning_vector(config).with_agent_constants(lv_values)
    )
    res, _ = run_learning_walks(config, eye, M * N, brain=brain, keys=torch.cat(keys), values=WalkValues(**per_agent))
    out = np.full((M, K, len(spec.statistics), N), np.nan)
    for r in measures.walk_table(res.records):
        m, a = divmod(int(r["agent"]), N)
        for j, s in enumerate(spec.statistics):
            out[m, r["walk"] - 1, j, a] = float(r[s])
    return out


def simulate_population(spec: SimulatorSpec, x: Sequence[float] | np.ndarray, pop_seed: int) -> np.ndarray:
    """``(K, S, N)`` the exact measures of every agent's walks at constants ``x (P,)`` (natural units)."""
    return simulate_populations(spec, np.asarray([x], dtype=np.float64), [pop_seed])[0]


def select_moments(x: np.ndarray, moments: Sequence[str]) -> np.ndarray:
    """``(..., K * S * 2)`` summaries (mean, sd) -> ``(..., K * S * M)`` with only ``moments``."""
    x = np.asarray(x)
    idx = [MOMENTS.index(m) for m in moments]
    return x.reshape(*x.shape[:-1], -1, 2)[..., idx].reshape(*x.shape[:-1], -1)


def summarise(per_agent: np.ndarray, moments: Sequence[str] = MOMENTS) -> np.ndarray:
    """``(K, S, N)`` measures -> ``(K * S * M,)`` per walk and statistic the mean and s.d. (ddof 1)
    over the agents with finite values (NaN where fewer than two), the ``moments`` kept."""
    finite = np.isfinite(per_agent)
    n = finite.sum(-1)
    v = np.where(finite, per_agent, 0.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = v.sum(-1) / n
        var = (np.where(finite, (per_agent - mean[..., None]) ** 2, 0.0)).sum(-1) / (n - 1)
    mean, sd = np.where(n >= 2, mean, np.nan), np.where(n >= 2, np.sqrt(var), np.nan)
    return select_moments(np.stack([mean, sd], -1).reshape(-1), moments)


def draw(prior, seed: int, stream: int, index: int) -> tuple[np.ndarray, int]:
    """Simulation ``index`` of ``stream``: its constants in prior coordinates ``z (P,)`` and population seed."""
    rng = np.random.default_rng([seed, stream, index])
    return prior.sample_z(rng), int(rng.integers(0, 2**31 - 1))


def population_seed(seed: int, stream: int, index: int) -> int:
    return int(np.random.default_rng([seed, stream, index]).integers(0, 2**31 - 1))


def _task(spec_json: str, xs: list, pop_seeds: list, keep_agents: bool):
    """What a worker runs: a chunk of simulations as one batch -> per simulation (summary,
    per-agent measures or None, (wall s, CPU s): the chunk's divided evenly)."""
    from neuroant.experiments.executor import single_thread

    single_thread()
    t0, c0 = time.perf_counter(), time.process_time()
    d = json.loads(spec_json)
    spec = SimulatorSpec(**{**d, **{k: tuple(d[k]) for k in ("names", "statistics", "moments")}})
    per_agent = simulate_populations(spec, np.asarray(xs, dtype=np.float64), pop_seeds)
    seconds = ((time.perf_counter() - t0) / len(xs), (time.process_time() - c0) / len(xs))
    return [(summarise(p, spec.moments), (p if keep_agents else None), seconds) for p in per_agent]


def _chunks(jobs: Sequence[tuple[int, np.ndarray, int]], batch: int) -> list[tuple[list, list, list]]:
    """``jobs`` in chunks of at most ``batch``: (indices, constants, population seeds)."""
    jobs = list(jobs)
    return [
        ([i for i, _, _ in c], [[float(v) for v in x] for _, x, _ in c], [int(s) for _, _, s in c])
        for c in (jobs[k : k + batch] for k in range(0, len(jobs), batch))
    ]


def run_many(
    spec: SimulatorSpec,
    jobs: Sequence[tuple[int, np.ndarray, int]],
    workers: int,
    on_done: Callable[[int, np.ndarray, np.ndarray | None, tuple], None],
    keep_agents: bool = False,
    progress: bool = False,
    desc: str = "simulations",
    scheduler: Any = None,
    batch: int = 1,
) -> None:
    """Run ``jobs`` = ``(index, x natural (P,), population seed)``; ``on_done(index, summary, per_agent,
    (wall_s, cpu_s))`` as each finishes (in completion order; every result is keyed by its index, so
    the outputs do not depend on the order). ``batch``: simulations walked as one batch of agents
    (:func:`simulate_populations`; at most an equal share of the jobs per worker, so no worker idles
    at the end; the results do not depend on it). ``scheduler`` (a Dask address
    ``tcp://HOST:8786``, Client or cluster): on its workers; else ``workers`` > 1: a spawn-started
    pool of one-thread processes (:func:`neuroant.experiments.executor.make_executor`); 1: this
    process."""
    from tqdm.auto import tqdm

    spec_json = json.dumps(asdict(spec), default=list)
    share = -(-len(jobs) // max(1, workers))
    chunks = _chunks(jobs, max(1, min(int(batch), share)))
    bar = tqdm(total=len(jobs), desc=desc, disable=not progress, leave=False)

    def finished(indices, results):
        for i, r in zip(indices, results):
            on_done(i, *r)
        bar.update(len(indices))

    try:
        if workers <= 1 and scheduler is None:
            for indices, xs, seeds in chunks:
                finished(indices, _task(spec_json, xs, seeds, keep_agents))
            return
        _run_pool(spec_json, chunks, workers, scheduler, finished, keep_agents)
    finally:
        bar.close()


def _run_pool(spec_json: str, chunks, workers: int, scheduler: Any, finished, keep_agents: bool) -> None:
    """:func:`run_many` on an executor: at most two chunks a local worker in flight (Dask: all at once,
    its scheduler places them); Ctrl-C or a failure stops the workers."""
    from concurrent.futures import FIRST_COMPLETED, Future, wait

    from neuroant.experiments.executor import make_executor, slots

    pending = list(chunks)[::-1]
    with make_executor(workers, scheduler) as ex:
        cap = slots(ex)
        in_flight = len(pending) if cap is None else 2 * cap
        running: dict[Future, list] = {}
        try:
            while pending or running:
                while pending and len(running) < in_flight:
                    indices, xs, seeds = pending.pop()
                    running[ex.submit(_task, spec_json, xs, seeds, keep_agents)] = indices
                done, _ = wait(running, return_when=FIRST_COMPLETED)
                for f in done:
                    finished(running.pop(f), f.result())
        except BaseException:
            ex.terminate()
            raise


# ---- the store -------------------------------------------------------------------------------------
class SimulationStore:
    """Simulations of one stream as plain arrays: ``NAME.npz`` (``index (n,)``, ``z (n, P)`` prior
    coordinates, ``x (n, D)`` summaries, ``pop_seed (n,)``, ``wall_s (n,)``, ``cpu_s (n,)``: a
    simulation's wall and CPU seconds in its worker) and ``NAME.json`` (the
    key: simulator digest, prior, seed, stream). Read with ``allow_pickle=False``."""

    FIELDS = ("index", "z", "x", "pop_seed", "wall_s", "cpu_s")

    def __init__(self, path: Path, key: dict) -> None:
        self.path, self.meta_path, self.key = Path(path), Path(path).with_suffix(".json"), key
        self.data = {
            "index": np.zeros(0, np.int64),
            "z": np.zeros((0, key["dim"])),
            "x": np.zeros((0, len(key["x_names"]))),
            "pop_seed": np.zeros(0, np.int64),
            "wall_s": np.zeros(0),
            "cpu_s": np.zeros(0),
        }

    def load(self) -> int:
        """Read what a previous run stored (refusing another run's file); returns how many."""
        if not self.path.is_file():
            return 0
        meta = json.loads(self.meta_path.read_text()) if self.meta_path.is_file() else None
        if meta != self.key:
            diff = sorted(k for k in self.key if (meta or {}).get(k) != self.key[k])
            raise SimulationStoreError(
                f"{self.path}: stored by a run with other settings ({', '.join(diff) or 'no key'}); "
                "use another --out, or --overwrite"
            )
        try:
            with np.load(self.path, allow_pickle=False) as f:
                data = {k: np.asarray(f[k]) for k in self.FIELDS if k != "cpu_s"}
                n = data["index"].shape[0]
                data["cpu_s"] = np.asarray(f["cpu_s"]) if "cpu_s" in f.files else np.full(n, np.nan)
        except (ValueError, KeyError, OSError) as e:
            raise SimulationStoreError(
                f"{self.path}: not a plain-data simulation store ({type(e).__name__}: {e})"
            ) from None
        self.data = data
        return int(data["index"].shape[0])

    def have(self) -> set[int]:
        return {int(i) for i in self.data["index"]}

    def add(self, index: int, z: np.ndarray, x: np.ndarray, pop_seed: int, seconds: tuple) -> None:
        new = {
            "index": [index],
            "z": [z],
            "x": [x],
            "pop_seed": [pop_seed],
            "wall_s": [seconds[0]],
            "cpu_s": [seconds[1]],
        }
        self.data = {
            k: np.concatenate([self.data[k], np.asarray(new[k], dtype=self.data[k].dtype)]) for k in self.FIELDS
        }

    def save(self) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        tmp = self.path.with_name(self.path.stem + f".tmp{os.getpid()}.npz")
        np.savez(tmp, **self.data)  # type: ignore[arg-type]  # numpy's stub: **arrays might name allow_pickle
        os.replace(tmp, self.path)
        self.meta_path.write_text(json.dumps(self.key, indent=1) + "\n")

    def first(self, n: int) -> dict:
        """The stored simulations with index < n, sorted by index."""
        sel = self.data["index"] < n
        order = np.argsort(self.data["index"][sel])
        return {k: v[sel][order] for k, v in self.data.items()}


def fill(
    store: SimulationStore,
    spec: SimulatorSpec,
    prior,
    seed: int,
    stream: int,
    n: int,
    workers: int,
    progress: bool = False,
    save_every: int = 20,
    scheduler: Any = None,
    batch: int = 1,
) -> dict:
    """Simulate the indices ``0..n-1`` of ``stream`` the store lacks, saving as they come (a Ctrl-C
    keeps what finished); returns :meth:`SimulationStore.first` ``(n)``."""
    missing = sorted(set(range(n)) - store.have())
    jobs = []
    zs = {}
    for i in missing:
        z, s = draw(prior, seed, stream, i)
        zs[i] = (z, s)
        jobs.append((i, prior.to_x(z), s))
    count = [0]

    def done(i, x, _per_agent, seconds):
        store.add(i, zs[i][0], x, zs[i][1], seconds)
        count[0] += 1
        if count[0] % save_every == 0:
            store.save()

    if jobs:
        LOG.info("%s: %d simulation(s) to run (%d stored)", store.path.name, len(jobs), n - len(jobs))
        try:
            run_many(
                spec, jobs, workers, done, progress=progress, desc=store.path.stem, scheduler=scheduler, batch=batch
            )
        finally:
            store.save()
    return store.first(n)
