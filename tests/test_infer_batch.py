"""The inference's batched simulator: populations at different constants walked as one batch of
agents give, population by population, the walks each gives alone through the plain engine
(``run_learning_walks`` with the constants written into the config), bit for bit.

Bit-equality is what the code guarantees: the engine is batch-invariant (tests/test_sim.py), and
per-agent constants enter only elementwise maps, so no reduction runs over a different set of
values; the measures are functions of the tracks."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from fit.infer.simulator import SimulatorSpec, _chunks, run_many, simulate_populations
from fit.params import FitParameters
from neuroant.analysis import measures
from neuroant.brain.learning_vector import LearningVector, LearningVectorError
from neuroant.config import ModelConfig
from neuroant.sim.records import SimError
from neuroant.sim.walks import run_learning_walks
from neuroant.vision import WorldView
from neuroant.world import load_world

NAMES = ("scale_pi", "weight_v_gain", "window_k", "D_1", "kappa_2", "p_2", "rho_1", "sigma_1")
STATS = ("max_distance_m", "area_m2", "tortuosity_rad", "n_scans", "n_steps")


@pytest.fixture(scope="module")
def spec():
    model = ModelConfig.from_dict(
        {
            "vision": {"grid_spacing_m": 0.02},
            "mushroom_body": {"n_kc": 500},
            "walks": {"n_walks": 2, "first_planned_steps": 40},
        }
    )
    return SimulatorSpec(NAMES, 2, 3, STATS, model.to_dict(), "default", 0)


def _alone(spec: SimulatorSpec, x, seed: int) -> np.ndarray:
    """``(K, S, N)`` from the plain engine: the constants written into the config."""
    config = ModelConfig.from_dict(spec.model)
    cfg = FitParameters(list(spec.names), config).to_config(torch.tensor(x, dtype=torch.float64), config)
    world = load_world(None, spec.world_seed)
    eye = WorldView(world, eye_height_m=cfg.vision.eye_height_m, grid_spacing_m=cfg.vision.grid_spacing_m)
    res, _ = run_learning_walks(cfg, eye, spec.agents, seed=seed)
    out = np.full((spec.walks, len(spec.statistics), spec.agents), np.nan)
    for r in measures.walk_table(res.records):
        for j, s in enumerate(spec.statistics):
            out[r["walk"] - 1, j, r["agent"]] = float(r[s])
    return out


def test_a_batch_of_populations_equals_each_walked_alone(spec):
    xs = np.array(
        [
            [3.1, 0.9, 2.0, 0.12, 30.0, 0.92, 0.23, 0.18],
            [7.5, 2.4, 0.8, 0.30, 5.0, 0.50, 0.40, 0.10],
            [1.2, 0.4, 5.0, 0.05, 60.0, 0.98, 0.10, 0.30],
        ]
    )
    seeds = [11, 12, 13]
    batch = simulate_populations(spec, xs, seeds)
    assert batch.shape == (3, 2, len(STATS), 3)
    for i in range(3):
        np.testing.assert_array_equal(batch[i], _alone(spec, xs[i], seeds[i]))
    # the constants matter: the populations' walks differ (else the test could not fail)
    assert not np.array_equal(batch[0], batch[1])
    # whatever it is batched with and in which order
    again = simulate_populations(spec, xs[::-1], seeds[::-1])
    np.testing.assert_array_equal(again[::-1], batch)


def test_run_many_results_do_not_depend_on_the_batch(spec):
    rng = np.random.default_rng(0)
    base = np.array([3.1, 0.9, 2.0, 0.12, 30.0, 0.92, 0.23, 0.18])
    jobs = [(i, base * rng.uniform(0.7, 1.3, base.shape), 100 + i) for i in range(5)]
    got: dict = {}
    for batch in (1, 4):
        got[batch] = {}
        run_many(spec, jobs, 1, lambda i, x, a, s, into=got[batch]: into.__setitem__(i, (x, a)), True, batch=batch)
    for i in range(5):
        np.testing.assert_array_equal(got[1][i][0], got[4][i][0])
        np.testing.assert_array_equal(got[1][i][1], got[4][i][1])
    assert [c[0] for c in _chunks(jobs, 2)] == [[0, 1], [2, 3], [4]]


def test_per_agent_values_are_checked_at_the_boundary():
    lv = LearningVector()
    with pytest.raises(LearningVectorError, match="'nope' is not a constant"):
        lv.with_agent_constants({"nope": torch.ones(2)})
    with pytest.raises(LearningVectorError, match=r"scale_pi must be \(B,\)"):
        lv.with_agent_constants({"scale_pi": torch.ones(2, 2)})
    with pytest.raises(LearningVectorError, match="different batch sizes"):
        lv.with_agent_constants({"scale_pi": torch.ones(2), "scale_o": torch.ones(3)})
    per = lv.with_agent_constants({"window_init_mean": torch.tensor([400.0, 300.0])})
    assert lv.window_init_mean.dim() == 0  # the original is untouched
    np.testing.assert_array_equal(per.init_state(2).window[:, 0].numpy(), [400.0, 300.0])
    from neuroant.sim.policies import WalkValues

    cfg = ModelConfig.from_dict({"walks": {"n_walks": 1}})
    v = WalkValues.from_config(cfg)
    bad = v._replace(kappa=torch.ones(1, 5))
    with pytest.raises(SimError, match=r"values.kappa must be \(1,\) or \(1, 2\)"):
        run_learning_walks(cfg, None, 2, values=bad)  # type: ignore[arg-type]


def test_moments_select_the_summary_and_are_checked():
    from fit.infer.settings import InferSettings, InferSettingsError
    from fit.infer.simulator import select_moments, summarise

    per_agent = np.arange(2 * 3 * 4, dtype=float).reshape(2, 3, 4)  # K=2 walks, S=3 statistics, N=4 agents
    full = summarise(per_agent)
    assert full.shape == (12,)
    np.testing.assert_allclose(full[0::2], per_agent.mean(-1).reshape(-1))
    np.testing.assert_allclose(full[1::2], per_agent.std(-1, ddof=1).reshape(-1))
    np.testing.assert_array_equal(summarise(per_agent, ("mean",)), full[0::2])
    np.testing.assert_array_equal(select_moments(np.stack([full, full]), ("sd",)), np.stack([full[1::2]] * 2))
    assert InferSettings(moments=["sd", "mean"]).moments == ["mean", "sd"]
    for bad in ([], ["median"], ["mean", "mean"]):
        with pytest.raises(InferSettingsError, match="infer.moments"):
            InferSettings(moments=bad)
