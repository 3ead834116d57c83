"""Simulation-based inference (fit/infer): NPE recovers a known analytic posterior and its
coverage, the estimator round-trips through safetensors without pickles, and a planted pickle
or a changed file is refused by name."""

from __future__ import annotations

import csv
import json
import pickle

import numpy as np
import pytest

pytest.importorskip("sbi")

from infer_toy import BUILDER, TRAINING, S  # noqa: E402 (the shared Gaussian toy)

from fit.infer import diagnostics, estimator
from fit.infer.prior import Prior
from fit.infer.settings import InferSettingsError
from neuroant.errors import NeuroantError


def _gaussian(n: int, seed: int, prior: Prior):
    rng = np.random.default_rng(seed)
    z = prior.sample_z(rng, n)
    return z, z + S * rng.standard_normal(z.shape)


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """theta ~ U(-3, 3)^2 (wide: the posterior N(x, S^2) is truncated by less than 1e-6 at x = 0.7, -1).
    Trained in an empty working directory, which it must leave empty (sbi's default writes ./sbi-logs)."""
    import os

    prior = Prior(("a", "b"), ("uniform", "uniform"), (-3.0, -3.0), (3.0, 3.0))
    z, x = _gaussian(2000, 0, prior)
    cwd, here = os.getcwd(), tmp_path_factory.mktemp("cwd")
    os.chdir(here)
    try:
        est = estimator.train(prior, z, x, BUILDER, TRAINING, seed=1)
    finally:
        os.chdir(cwd)
    assert list(here.iterdir()) == []
    return prior, est


def test_npe_recovers_the_analytic_gaussian_posterior(trained):
    """Posterior of x_o = (0.7, -1): N(x_o, 0.4^2) per dimension. Tolerance: mean within 0.1
    (a quarter of the s.d.), s.d. within 25%; contraction 1 - 0.16 / 3 = 0.947 within 0.05."""
    prior, est = trained
    x_o = np.array([0.7, -1.0])
    z = est.sample(x_o, 4000, seed=3)
    np.testing.assert_allclose(z.mean(0), x_o, atol=0.1)
    np.testing.assert_allclose(z.std(0), S, rtol=0.25)
    rows = diagnostics.posterior_table(prior, z)
    for r, m in zip(rows, x_o):
        assert r["q05"] < m < r["q95"] and r["identified"]
        assert r["contraction"] == pytest.approx(1 - S**2 / 3.0, abs=0.05)
        assert r["q95"] - r["q05"] == pytest.approx(2 * 1.645 * S, rel=0.25)


def test_calibration_coverage_of_the_gaussian_posterior(trained):
    """SBC on 150 held-out simulations: coverage of the 50% / 90% intervals within 0.13 / 0.08 of
    nominal (about 3 binomial s.d.s at n = 150), and a miscalibrated posterior is detected."""
    prior, est = trained
    z, x = _gaussian(150, 7, prior)
    rank = diagnostics.ranks(est, z, x, 100, seed=5)
    cal = diagnostics.calibration(prior.names, rank, 100)
    for name in prior.names:
        cov = cal["parameters"][name]["coverage"]
        assert abs(cov["50%"] - 0.5) < 0.13 and abs(cov["90%"] - 0.9) < 0.08
    # Holm's adjustment of the two KS p-values, from its definition: the smaller doubled, the larger kept
    # (each capped at 1, and never below the smaller's adjusted value)
    p = sorted((v["ks_pvalue"], v["ks_pvalue_holm"]) for v in cal["parameters"].values())
    assert p[0][1] == pytest.approx(min(1.0, 2 * p[0][0]))
    assert p[1][1] == pytest.approx(max(min(1.0, 2 * p[0][0]), min(1.0, p[1][0])))
    # data twice as noisy as trained on: the posterior is too narrow and covers less
    rng = np.random.default_rng(8)
    bad = diagnostics.calibration(
        prior.names, diagnostics.ranks(est, z, z + 2 * S * rng.standard_normal(z.shape), 100, seed=5), 100
    )
    assert all(v["coverage"]["90%"] < 0.8 for v in bad["parameters"].values())


def test_saved_and_loaded_estimator_gives_the_same_samples(trained, tmp_path):
    _, est = trained
    _, side = estimator.save(est, tmp_path)
    meta = json.loads(side.read_text())
    assert meta["builder"] == BUILDER and meta["prior"]["names"] == ["a", "b"] and len(meta["sha256"]) == 64
    back = estimator.load(tmp_path)
    x_o = np.array([0.2, 0.3])
    np.testing.assert_array_equal(est.sample(x_o, 500, seed=11), back.sample(x_o, 500, seed=11))
    assert not np.array_equal(back.sample(x_o, 500, seed=11), back.sample(x_o, 500, seed=12))


class _Plant:
    """Unpickling this writes the marker file: proof that code ran."""

    def __init__(self, marker):
        self.marker = str(marker)

    def __reduce__(self):
        return (open, (self.marker, "w"))


@pytest.mark.parametrize("where", ["weights", "extra_pickle_files"])
def test_a_crafted_pickle_in_the_run_folder_never_runs(trained, tmp_path, where):
    _, est = trained
    w, side = estimator.save(est, tmp_path)
    marker = tmp_path / "MARKER"
    payload = pickle.dumps(_Plant(marker))
    if where == "weights":  # the pickle as the estimator, its hash written into the sidecar
        w.write_bytes(payload)
        meta = json.loads(side.read_text())
        meta["sha256"] = estimator._sha256(w)
        side.write_text(json.dumps(meta))
        with pytest.raises(estimator.EstimatorError, match=r"estimator\.safetensors: not a safetensors file"):
            estimator.load(tmp_path)
    else:  # sbi's pickled posterior objects and torch files beside it are never opened
        for name in ("posterior.pkl", "posterior.pt", "estimator.pt", "inference.pickle"):
            (tmp_path / name).write_bytes(payload)
        estimator.load(tmp_path)
    assert not marker.exists()


def test_a_changed_estimator_file_is_refused_by_its_hash(trained, tmp_path):
    _, est = trained
    w, _ = estimator.save(est, tmp_path)
    data = bytearray(w.read_bytes())
    data[-1] ^= 1
    w.write_bytes(bytes(data))
    with pytest.raises(estimator.EstimatorError, match=r"estimator\.safetensors: SHA-256 .* does not match") as e:
        estimator.load(tmp_path)
    assert isinstance(e.value, NeuroantError)


# ---- the command, through its entry module (not neuroant/cli.py) --------------------------------
TINY = """
[infer]
params = ["D_1"]
walks = 1
agents = 2
simulations = 20
calibration = 6
calibration_samples = 20
posterior_samples = 300
ppc_draws = 2
recovery = 3
recovery_samples = 100
learning_curve = []
statistics = ["max_distance_m", "area_m2"]
{extra}
[estimator]
hidden_features = 8
num_transforms = 1
max_num_epochs = 15
[model.vision]
grid_spacing_m = 0.02
"""


def _far_tracks(path):
    """Three ants whose first walk goes 2 m out and back: far beyond any simulated LW1."""
    lines = ["ant,walk,t,x_m,y_m,event"]
    for a in "ABC":
        xs = np.concatenate([np.arange(0, 2.0, 0.01), np.arange(2.0, 0, -0.01)])
        lines += [f"{a},1,{t},{x:.3f},{0.01 * (t % 7):.3f}," for t, x in enumerate(xs)]
    path.write_text("\n".join(lines) + "\n")
    return path


def _parse(argv):
    import argparse

    from fit.infer import cli

    p = argparse.ArgumentParser()
    sub = p.add_subparsers()
    cli.add_parser(sub, "infer", "posterior of the constants")
    return cli, p.parse_args(["infer", *argv])


def _no_pickle_in(folder):
    for f in folder.rglob("*"):
        if f.is_file():
            assert f.suffix not in (".pkl", ".pickle", ".pt", ".pth"), f
            assert f.read_bytes()[:1] != b"\x80", f"{f} starts like a pickle"


@pytest.mark.slow
def test_infer_command_runs_resumes_and_refuses_tracks_the_model_cannot_make(tmp_path, capsys):
    cfg = tmp_path / "tiny.toml"
    cfg.write_text(TINY.format(extra=""))
    out = tmp_path / "run"
    tracks = _far_tracks(tmp_path / "far.csv")
    _, args = _parse(
        [
            "--infer-config",
            str(cfg),
            "--out",
            str(out),
            "--workers",
            "1",
            "--no-progress",
            "--trajectories",
            str(tracks),
        ]
    )
    with (
        pytest.warns(UserWarning, match=r"\[3\] ant\(s\) per walk, the simulations 2 agents"),
        pytest.raises(diagnostics.ObservationError, match=r"far\.csv: .*outside every simulation") as e,
    ):
        args.func(args)
    assert isinstance(e.value, NeuroantError) and (out / "simulations.npz").is_file()

    cfg.write_text(TINY.format(extra="truth = {D_1 = 0.2}"))  # a synthetic data set: the same simulations serve
    _, args = _parse(["--infer-config", str(cfg), "--out", str(out), "--gradient-fit", str(tmp_path / "none")])
    with pytest.raises(InferSettingsError, match=r"--gradient-fit .*none: not a neuroant fit summary\.json"):
        args.func(args)
    fit_dir = tmp_path / "fit"
    fit_dir.mkdir()
    (fit_dir / "summary.json").write_text(json.dumps({"best": {"D_1": 0.15}}))
    _, args = _parse(
        [
            "--infer-config",
            str(cfg),
            "--out",
            str(out),
            "--workers",
            "1",
            "--no-progress",
            "--resume",
            "--gradient-fit",
            str(fit_dir),
        ]
    )
    assert args.func(args) == 0
    assert "0 simulations in" in capsys.readouterr().out
    for name in (
        "posterior_samples.npz",
        "posterior_summary.csv",
        "calibration.json",
        "figures/pairplot.png",
        "figures/sbc_ranks.png",
        "figures/predictive.png",
        "figures/recovery.png",
        "recovery.csv",
        "recovery.json",
        "report.md",
        "estimator.safetensors",
    ):
        assert (out / name).is_file(), name
    _no_pickle_in(out)
    with np.load(out / "posterior_samples.npz", allow_pickle=False) as f:
        first = f["z"].copy()
        assert list(f["names"]) == ["D_1"] and np.all((f["x"] >= 0.04) & (f["x"] <= 0.36))
    cal = json.loads((out / "calibration.json").read_text())
    assert cal["n_simulations"] == 6 and set(cal["parameters"]["D_1"]["coverage"]) == {"50%", "90%"}
    assert "| D_1 |" in (out / "report.md").read_text() and "## Recovery" in (out / "report.md").read_text()
    (row,) = list(csv.DictReader((out / "posterior_summary.csv").open()))
    assert float(row["gradient_fit"]) == pytest.approx(0.15) and float(row["truth"]) == pytest.approx(0.2)
    z = first[:, 0]  # the marks' quantiles: the fraction of draws below them (log-uniform prior: z = log x)
    assert float(row["gradient_fit_quantile"]) == pytest.approx(np.mean(z < np.log(0.15)))
    assert float(row["truth_quantile"]) == pytest.approx(np.mean(z < np.log(0.2)))
    rec = json.loads((out / "recovery.json").read_text())
    assert rec["datasets"] == 3 and rec["parameters"]["D_1"]["n"] == rec["used"]
    predictive = (out / "predictive.npz").read_bytes()

    (out / "posterior.pkl").write_bytes(pickle.dumps(_Plant(tmp_path / "MARKER")))  # a planted pickle
    _, args = _parse(["--infer-config", str(cfg), "--out", str(out), "--workers", "1", "--no-progress", "--resume"])
    assert args.func(args) == 0  # the stored estimator is loaded (same simulations): the same samples
    with np.load(out / "posterior_samples.npz", allow_pickle=False) as f:
        np.testing.assert_array_equal(f["z"], first)
    assert (out / "predictive.npz").read_bytes() == predictive  # the same draws: their walks reused
    assert not (tmp_path / "MARKER").exists()
    capsys.readouterr()
    _, args = _parse(
        [
            "--infer-config",
            str(cfg),
            "--out",
            str(out),
            "--workers",
            "1",
            "--no-progress",
            "--resume",
            "--simulations",
            "23",
        ]
    )
    assert args.func(args) == 0  # extended: only the 3 new simulations run
    assert "3 simulations in" in capsys.readouterr().out
    with np.load(out / "simulations.npz", allow_pickle=False) as f:
        assert sorted(f["index"].tolist()) == list(range(23))


@pytest.mark.slow
def test_simulations_are_the_same_on_one_or_two_workers_and_after_a_resume(tmp_path):
    from fit.infer.simulator import (
        TRAIN,
        SimulationStore,
        SimulationStoreError,
        SimulatorSpec,
        fill,
    )
    from neuroant.config import ModelConfig

    prior = Prior(("D_1",), ("loguniform",), (0.05,), (0.3,))
    model = ModelConfig.from_dict({"vision": {"grid_spacing_m": 0.02}, "walks": {"n_walks": 1}}).to_dict()
    spec = SimulatorSpec(("D_1",), 1, 2, ("max_distance_m", "area_m2"), model, "default", 0)
    key = {"simulator": spec.key(), "dim": 1, "x_names": spec.x_names()}
    one = fill(SimulationStore(tmp_path / "one.npz", key), spec, prior, 0, TRAIN, 4, workers=1)
    two = fill(SimulationStore(tmp_path / "two.npz", key), spec, prior, 0, TRAIN, 4, workers=2)
    part = SimulationStore(tmp_path / "part.npz", key)
    fill(part, spec, prior, 0, TRAIN, 2, workers=1)
    resumed = SimulationStore(tmp_path / "part.npz", key)
    assert resumed.load() == 2
    resumed = fill(resumed, spec, prior, 0, TRAIN, 4, workers=1)
    for got in (two, resumed):
        for k in ("index", "z", "x", "pop_seed"):
            np.testing.assert_array_equal(got[k], one[k])
    assert np.isfinite(one["x"]).all() and len(set(one["x"][:, 0])) == 4
    with pytest.raises(SimulationStoreError, match=r"one\.npz: stored by a run with other settings \(dim"):
        SimulationStore(tmp_path / "one.npz", {**key, "dim": 2}).load()


# ---- the prior: neuroant fit's names and bounds ---------------------------------------------------
def test_the_prior_uses_the_fits_names_and_bounds():
    from fit.infer.prior import PriorError, build_prior
    from neuroant.config import ModelConfig

    config = ModelConfig.from_dict({"walks": {"n_walks": 2}})
    table = {"factor": 2.0, "scale_pi": {"kind": "uniform", "low": 1.0, "high": 6.0}}
    prior = build_prior(["scale_pi", "D_*", "p_1"], 2, config, table)
    assert prior.names == ("scale_pi", "D_1", "D_2", "p_1")
    assert prior.kinds == ("uniform", "loguniform", "loguniform", "uniform")
    d1 = config.walks.per_walk("max_distance_m", 0)
    assert prior.low[1] == pytest.approx(d1 / 2) and prior.high[1] == pytest.approx(d1 * 2)
    assert (prior.low[3], prior.high[3]) == (0.02, 0.98)
    x = prior.to_x(prior.sample_z(np.random.default_rng(0), 1000))
    assert np.all((x >= np.array(prior.low)) & (x <= np.array(prior.high)))
    np.testing.assert_allclose(prior.to_x(prior.to_z(x)), x, rtol=1e-12)
    # log-uniform: log D_1 is uniform on [log(d1/2), log(2 d1)], variance (2 ln 2)^2 / 12
    assert prior.variance_z()[1] == pytest.approx((2 * np.log(2)) ** 2 / 12)
    for bad, match in [
        ({"D_1": {"low": -1.0}}, r"prior\.D_1: low = -1.0 must be > 0"),
        ({"p_1": {"high": 1.5}}, r"prior\.p_1: .* inside \(0, 1\)"),
        ({"kappa_1": {"low": 1.0}}, r"prior\.kappa_1: not a prior setting"),
        ({"factor": 1}, r"prior\.factor = 1 must be a number > 1"),
    ]:
        with pytest.raises(PriorError, match=match) as e:
            build_prior(["scale_pi", "D_*", "p_1"], 2, config, bad)
        assert isinstance(e.value, NeuroantError)
    with pytest.raises(NeuroantError, match="unknown parameter 'nope'"):
        build_prior(["nope"], 2, config, {})
