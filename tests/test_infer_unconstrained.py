"""sbi's ``transform_to_unconstrained`` (the prior's box mapped to the real line before a zuko
flow): on the Gaussian toy with the data near the prior's edge, the posterior is the analytic
truncated normal (scipy.stats.truncnorm), every draw lies inside the prior with no rejection
sampling, and the estimator saved and loaded (safetensors + JSON) gives the same draws."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("sbi")

from infer_toy import BUILDER, PRIOR, TRAINING, S  # noqa: E402 (the shared Gaussian toy)

from fit.infer import estimator
from fit.infer.settings import EstimatorSettings, InferSettingsError

UNCONSTRAINED = {**BUILDER, "model": "zuko_maf", "z_score_theta": "transform_to_unconstrained"}


@pytest.fixture(scope="module")
def trained():
    rng = np.random.default_rng(0)
    z = PRIOR.sample_z(rng, 2000)
    x = z + S * rng.standard_normal(z.shape)
    return estimator.train(PRIOR, z, x, UNCONSTRAINED, {**TRAINING, "max_num_epochs": 150}, seed=1)


def test_the_truncated_posterior_at_the_prior_edge_and_no_draw_outside(trained, tmp_path):
    """x_o = (2.8, 0): a is N(2.8, 0.4^2) cut at 3 (mean 2.60, s.d. 0.28), b is N(0, 0.4^2).
    Tolerance: means within 0.1 (a quarter of S), s.d.s within 25%."""
    from scipy.stats import truncnorm

    x_o = np.array([2.8, 0.0])
    z = trained.sample(x_o, 4000, seed=3)
    assert np.all((z > -3.0) & (z < 3.0))
    cut = truncnorm((-3.0 - x_o) / S, (3.0 - x_o) / S, loc=x_o, scale=S)
    np.testing.assert_allclose(z.mean(0), cut.mean(), atol=0.1)
    np.testing.assert_allclose(z.std(0), cut.std(), rtol=0.25)
    _, side = estimator.save(trained, tmp_path)
    assert json.loads(side.read_text())["builder"]["z_score_theta"] == "transform_to_unconstrained"
    back = estimator.load(tmp_path)
    np.testing.assert_array_equal(back.sample(x_o, 500, seed=11), trained.sample(x_o, 500, seed=11))


def test_the_transform_needs_a_model_sbi_implements_it_for():
    assert EstimatorSettings().builder()["z_score_theta"] == "transform_to_unconstrained"
    with pytest.raises(InferSettingsError, match=r"needs estimator.model in \['zuko_maf', 'zuko_nsf', 'mdn'\]"):
        EstimatorSettings(model="maf", z_score_theta="transform_to_unconstrained")
    with pytest.raises(InferSettingsError, match="estimator.z_score_x"):
        EstimatorSettings(z_score_x="transform_to_unconstrained")
