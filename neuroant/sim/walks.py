"""Batched learning walks (spec section 5): the walk engine with the :class:`LearningWalk` policy.

``B`` agents walk in one loop over time (:func:`neuroant.sim.driver.run`); agents that have
finished are masked, not dropped. One step of walk k, for every agent still walking (``t`` = steps taken so far):

1. the view at the agent is encoded and its MBON novelty ``r_mbon`` recorded (it enters the
   visual offset map's sliding window);
2. a **pirouette** when ``(N_k - t) % count_k == 0``: the view is learned (the novelty used for
   this step's weights was read before learning), then a Learning-Vector step is taken;
3. otherwise, with probability p_k (not in the homing phase), a **random step**: the heading
   turns by von Mises(0, kappa_k) noise;
4. otherwise a **Learning-Vector step**: heading = theta_LV + von Mises(0, kappa_k);
5. the agent moves one step U, and the path integrator accumulates the (noisy) step.

The walk ends at the nest (r < 0.02 m once fewer than 20% of the planned steps remain) or fails
after twice the planned steps. The homing phase starts once fewer than rho_k N_k steps remain.

Every random draw comes from :mod:`neuroant.sim.random`'s counter-based streams keyed per agent,
so a batch gives each agent exactly what it would get alone, and a seed fixes the walks bit for
bit.

The population's modules are a :class:`~neuroant.brain.build.Brain` (re-exported here), built by
:func:`~neuroant.brain.build.build_brain`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import torch

from neuroant.brain import MushroomBody
from neuroant.brain.build import Brain, build_brain, build_learning_vector
from neuroant.config import ModelConfig
from neuroant.sim import compass as compasses
from neuroant.sim import random as rng
from neuroant.sim import snapshot_walks
from neuroant.sim.driver import run
from neuroant.sim.policies import LearningWalk, WalkValues
from neuroant.sim.records import (
    SimError,
    WalkRecord,
)
from neuroant.sim.schedule import planned_schedule
from neuroant.vision import WorldView


@dataclass
class LearningWalkResult:
    """Walks 1..K of a population: one :class:`WalkRecord` and one MB snapshot per walk."""

    records: list[WalkRecord]
    mb_snapshots: list[dict]
    keys: torch.Tensor
    extras: dict = field(default_factory=dict)

    def to_payload(self) -> dict:
        """Plain dicts and tensors (records, MB snapshots, keys) for ``torch.save``; extras are dropped."""
        return {"records": [r.to_dict() for r in self.records], "mb_snapshots": self.mb_snapshots, "keys": self.keys}

    @classmethod
    def from_payload(cls, payload: dict) -> LearningWalkResult:
        """The inverse of :meth:`to_payload`."""
        return cls(
            records=[WalkRecord.from_dict(d) for d in payload["records"]],
            mb_snapshots=payload["mb_snapshots"],
            keys=payload["keys"],
        )

    def to_dataframe(self, preset: str | None = None):
        """One row per agent x walk: the columns of ``walks.csv`` (``preset`` first, only when given).

        The rows are :func:`neuroant.analysis.measures.walk_table`'s, the function ``reproduce``
        writes ``walks.csv`` with (imported here, at call time: the table is the analysis layer's).
        Needs pandas (installed with statsmodels).
        """
        import pandas as pd

        from neuroant.analysis.measures import walk_table

        rows = walk_table(self.records)
        if preset is not None:
            rows = [{"preset": preset, **r} for r in rows]
        return pd.DataFrame.from_records(rows)


def resolve_names(config: ModelConfig) -> None:
    """Resolve every name ``config`` gives a registry, after importing its plugins: the cues, their
    settings and the fitted constants (by building the Learning-Vector layer: cheap, no MB) and the
    homing compass. A :class:`~neuroant.config.ConfigError` names the first bad one; experiments
    call this before any walk, so a typo fails in the first second, not after the walks."""
    build_learning_vector(config)
    compasses.for_config(config)
    walk_compass = compasses.get(config.walks.visual_compass, "walks.visual_compass")
    if config.walks.visual_familiarity == "normalised" and walk_compass.familiarity is None:
        raise compasses.CompassError(
            f"walks.visual_familiarity = 'normalised' needs a walks.visual_compass that "
            f"offers it; {walk_compass.name!r} does not"
        )


def _progress_bar(progress: bool, desc: str):
    if not progress:
        return None
    from tqdm.auto import tqdm

    return tqdm(total=None, unit="agent-step", desc=desc, leave=False)


def walk_record(trace, planned: torch.Tensor, cue_names) -> WalkRecord:
    """The :class:`WalkRecord` of a driver trace."""
    st = trace.state
    return WalkRecord(
        **trace.records,
        n_steps=st.n_steps,
        n_scans=st.n_scans,
        planned_steps=planned.clone(),
        success=st.success,
        cue_names=cue_names,
    )


def learning_walk(
    walk: int,
    brain: Brain,
    eye: WorldView,
    config: ModelConfig,
    keys: torch.Tensor,
    planned: torch.Tensor,
    interval: torch.Tensor,
    on_step: Callable[[int], None] | None = None,
    values: WalkValues | None = None,
) -> WalkRecord:
    """Walk ``walk`` (0-based) of ``B = keys.shape[0]`` agents; the MB learns in place.

    Args:
        walk: index into the per-walk table (D_k, kappa_k, sigma_k, p_k, rho_k) and the RNG counter.
        brain: the agents' modules; ``brain.mb`` must hold ``B`` agents.
        eye: the world as the agents see it.
        keys: ``(B,)`` per-agent random keys.
        planned, interval: ``(B,)`` planned steps N_k and pirouette interval count_k.
        on_step: called with the number of agent-steps taken in each time step (progress bars).
        values: the per-walk table, ``(K,)`` or per agent ``(K, B)`` (default: the config's).
    """
    policy = LearningWalk(walk, config, keys, planned, interval, values)
    eye = snapshot_walks.SharedRenderEye.wrap(eye, brain.nest, policy.senses)  # snapshot-walks: one render per step
    with torch.no_grad():
        trace = run(policy, brain, eye, on_step=on_step)
    return walk_record(trace, planned, brain.lv.cue_names)


def _check_values(values: WalkValues | None, K: int, B: int) -> None:
    if values is None:
        return
    if not isinstance(values, WalkValues):
        raise SimError(f"values must be a WalkValues, got {type(values).__name__}")
    for name, v in values._asdict().items():
        if not isinstance(v, torch.Tensor) or tuple(v.shape) not in ((K,), (K, B)):
            got = tuple(v.shape) if isinstance(v, torch.Tensor) else type(v).__name__
            raise SimError(f"values.{name} must be ({K},) or ({K}, {B}) (walks, agents), got {got}")


def run_learning_walks(
    config: ModelConfig,
    eye: WorldView,
    n_agents: int,
    seed: int = 0,
    brain: Brain | None = None,
    keys: torch.Tensor | None = None,
    eye_for_walk: Callable[[int], WorldView] | None = None,
    progress: bool = False,
    values: WalkValues | None = None,
) -> tuple[LearningWalkResult, Brain]:
    """``config.walks.n_walks`` learning walks of ``n_agents`` agents; the MB carries over.

    Args:
        seed: seeds one ``torch.Generator`` for the MB wiring and the agents' random keys.
        brain, keys: pass both to continue an existing population (or to run a subset of one).
        eye_for_walk: optional per-walk eye (e.g. the panorama rotated after walk 1).
        progress: show a tqdm progress bar of agent-steps.
        values: the per-walk table D_k, kappa_k, sigma_k, p_k, rho_k (default: the config's), each
            ``(K,)`` or, for agents at different values (a batch of populations), ``(K, n_agents)``.

    Returns:
        The records and per-walk MB snapshots, and the brain after the last walk.
    """
    if n_agents < 1:
        raise ValueError(f"n_agents must be >= 1, got {n_agents}")
    gen = torch.Generator().manual_seed(int(seed))
    if brain is None:
        brain = build_brain(config, n_agents, gen)
    if keys is None:
        keys = rng.agent_keys(n_agents, gen)
    if keys.shape[0] != n_agents:
        raise ValueError(f"keys has {keys.shape[0]} agents, expected {n_agents}")
    _check_values(values, config.walks.n_walks, n_agents)
    if brain.nest is None:  # snapshot-walks: the nest-facing memory learns along the walks
        brain.nest = snapshot_walks.walk_memory(config, eye_for_walk(0) if eye_for_walk is not None else eye, keys)

    bar = _progress_bar(progress, "learning walks")
    records, snapshots = [], []
    prev_steps = prev_scans = None
    for k in range(config.walks.n_walks):
        planned, interval = planned_schedule(config.walks, k, n_agents, prev_steps, prev_scans)
        walk_eye = eye_for_walk(k) if eye_for_walk is not None else eye
        if bar is not None:  # the total grows walk by walk: each walk's planned agent-steps are known at its start
            bar.set_description(f"learning walk {k + 1}/{config.walks.n_walks}")
            bar.total = (bar.total or 0) + int(planned.sum())
            bar.refresh()
        rec = learning_walk(
            k,
            brain,
            walk_eye,
            config,
            keys,
            planned,
            interval,
            on_step=(bar.update if bar is not None else None),
            values=values,
        )
        records.append(rec)
        snapshots.append(brain.mb.snapshot())
        prev_steps, prev_scans = rec.n_steps, rec.n_scans
    if bar is not None:
        bar.close()
    return LearningWalkResult(records=records, mb_snapshots=snapshots, keys=keys), brain


def continue_walks(
    config: ModelConfig,
    eye_for_walk: Callable[[int], Any],
    base: LearningWalkResult,
    start_walk: int,
    progress: bool = False,
) -> LearningWalkResult:
    """Walks ``start_walk..K-1`` (0-based) of ``base``'s agents again, each in ``eye_for_walk(k)``.

    Walks before ``start_walk`` are ``base``'s; the MB starts from ``base``'s snapshot after walk
    ``start_walk - 1`` and the adaptive schedule from that walk's steps and scans. The random
    streams are keyed by (agent, walk, step), so with the same eye this reproduces ``base``
    bit for bit (a test checks it); the cost is that of the continued walks only.
    """
    K = config.walks.n_walks
    if not 1 <= start_walk < K:
        raise SimError(f"start_walk must lie in 1..{K - 1}, got {start_walk}")
    if len(base.records) != K:
        raise SimError(f"base has {len(base.records)} walks, the config {K}")
    B = base.keys.shape[0]
    nest = snapshot_walks.walk_memory(config, eye_for_walk(0), base.keys, base.records[:start_walk], eye_for_walk)
    brain = build_brain(config, mb=MushroomBody.from_snapshot(base.mb_snapshots[start_walk - 1]), nest=nest)
    records, snapshots = list(base.records[:start_walk]), list(base.mb_snapshots[:start_walk])
    bar = _progress_bar(progress, f"walks {start_walk + 1}-{K}")
    for k in range(start_walk, K):
        prev = records[-1]
        planned, interval = planned_schedule(config.walks, k, B, prev.n_steps, prev.n_scans)
        rec = learning_walk(
            k,
            brain,
            eye_for_walk(k),
            config,
            base.keys,
            planned,
            interval,
            on_step=bar.update if bar is not None else None,
        )
        records.append(rec)
        snapshots.append(brain.mb.snapshot())
    if bar is not None:
        bar.close()
    return LearningWalkResult(records=records, mb_snapshots=snapshots, keys=base.keys)
