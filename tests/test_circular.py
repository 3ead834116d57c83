"""Circular statistics of the released agents' initial headings, against their definitions."""

from __future__ import annotations

import math

import numpy as np
from scipy import stats

from neuroant.analysis.circular import (
    initial_heading_table,
    initial_headings,
    mean_vector_length,
    v_test,
)


def test_v_test_on_known_samples():
    n = 20
    u, p = v_test(np.zeros(n))
    assert math.isclose(u, math.sqrt(2 * n)) and p < 1e-9  # all straight home: V = n
    u, p = v_test(np.linspace(-math.pi, math.pi, n, endpoint=False))
    assert abs(u) < 1e-9 and math.isclose(p, 0.5, abs_tol=1e-9)  # evenly spread: V = 0
    assert v_test(np.full(n, math.pi))[1] > 1 - 1e-9  # all away from home
    # towards another direction: rotating the sample and mu together changes nothing
    a = np.random.default_rng(0).vonmises(0.3, 2.0, 50)
    assert np.allclose(v_test(a, 0.3), v_test(a + 1.0, 1.3))


def test_v_test_p_values_are_uniform_under_the_null():
    rng = np.random.default_rng(1)
    p = np.array([v_test(rng.uniform(-math.pi, math.pi, 40))[1] for _ in range(2000)])
    assert stats.kstest(p, "uniform").pvalue > 0.01


def test_mean_vector_length():
    assert math.isclose(mean_vector_length(np.array([0.0, math.pi])), 0.0, abs_tol=1e-12)
    assert math.isclose(mean_vector_length(np.full(5, 1.234)), 1.0)
    assert math.isnan(mean_vector_length(np.array([])))


def test_initial_headings_of_straight_paths():
    # four releases at 2 m: one walks home, one away, one each way across; steps of 0.05 m
    start = np.array([[2.0, 0.0], [0.0, 2.0], [-2.0, 0.0], [0.0, -2.0]])
    direction = np.array([[-1.0, 0.0], [0.0, 1.0], [0.0, 1.0], [0.0, -1.0]])  # home, away, across (left), away
    t = np.arange(11)[:, None, None] * 0.05
    xy = start[None] + t * direction[None]
    rel = initial_headings(xy, 0.3, 0.05)
    np.testing.assert_allclose(rel, [0.0, -math.pi, math.pi / 2, -math.pi], atol=1e-12)
    table = initial_heading_table(xy[:, None, None], np.array([2.0, 2.0, 2.0, 2.0]), 0.3, 0.05)
    assert table["1"]["2"]["n"] == 4 and set(table) == {"1"}
