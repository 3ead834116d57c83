"""Neural posterior estimation with ``sbi``, saved and loaded without pickles.

:func:`train` fits ``sbi``'s NPE (a normalising flow from :func:`sbi.neural_nets.posterior_nn`)
to simulations ``(z, x)`` in the prior's coordinates, at one torch thread. ``sbi``'s own way to
keep a posterior is to pickle it; a run folder is data, never code, so :func:`save` writes the
network's ``state_dict`` as **safetensors** and a JSON sidecar (the builder's hyperparameters,
the ``sbi`` and torch versions, the prior, the shapes, the SHA-256 of the safetensors file), and
:func:`load` checks the hash, rebuilds the network with the same builder from the sidecar
(shapes from placeholder data: every statistic the builder takes from data -- the z-scoring
means and s.d.s -- is a buffer in the state dict and is overwritten) and loads the tensors with
``strict=True``. Nothing is ever unpickled.

``sbi`` draws from torch's global generator and takes no ``torch.Generator``; every draw here
(weight initialisation, the training/validation split and batches, posterior samples) runs inside
``torch.random.fork_rng()`` seeded from the caller's seed, so the caller's global state is left
alone and a seed fixes the result.
"""

from __future__ import annotations

import hashlib
import json
import warnings
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from fit.infer.prior import Prior
from neuroant.errors import NeuroantError

FORMAT = "neuroant-npe/1"
WEIGHTS, SIDECAR = "estimator.safetensors", "estimator.json"


class EstimatorError(NeuroantError, ValueError):
    """A stored estimator is not what its sidecar says (hash, format, shapes); the message names the file."""


@contextmanager
def seeded(seed: int):
    """torch's global generator forked and seeded for ``sbi``'s draws; restored on exit."""
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(int(seed))
        yield


@contextmanager
def one_thread():
    """One torch thread while training (one owner of parallelism per layer)."""
    old = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(old)


@dataclass
class Estimator:
    """A trained posterior estimator: the network, the prior, which summary columns it reads
    (``columns``: indices into the full summary vector) and the builder/training settings."""

    net: torch.nn.Module
    prior: Prior
    columns: list[int]
    builder: dict
    x_dim_full: int
    info: dict

    def posterior(self):
        from sbi.inference.posteriors import DirectPosterior

        return DirectPosterior(posterior_estimator=self.net, prior=self.prior.box_uniform())

    def condition(self, x) -> torch.Tensor:
        x = np.asarray(x, dtype=np.float64).reshape(-1, self.x_dim_full)[:, self.columns]
        return torch.tensor(x, dtype=torch.float32)

    def sample(self, x, n: int, seed: int, max_time_s: float = 120.0) -> np.ndarray:
        """``(n, P)`` posterior draws in prior coordinates given one summary ``x (D,)``; fixed by ``seed``."""
        post = self.posterior()
        with seeded(seed), warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                z = post.sample(
                    (n,),
                    x=self.condition(x),
                    show_progress_bars=False,
                    max_sampling_time=max_time_s,
                    return_partial_on_timeout=True,
                )
            except TypeError:  # sbi < 0.26 has no sampling timeout
                z = post.sample((n,), x=self.condition(x), show_progress_bars=False)
        if z.shape[0] < n:
            raise EstimatorError(
                f"posterior sampling: only {z.shape[0]} of {n} draws inside the prior in "
                f"{max_time_s:.0f} s: the observation is far outside what the simulations cover"
            )
        return z.double().numpy()


class _NoTracker:
    """sbi's ``Tracker`` protocol, recording nothing: its default writes TensorBoard logs to
    ``./sbi-logs`` (outside the run folder); the training statistics are kept from ``npe.summary``."""

    log_dir = None

    def log_metric(self, name, value, step=None) -> None:
        pass

    def log_metrics(self, metrics, step=None) -> None:
        pass

    def log_params(self, params) -> None:
        pass

    def add_figure(self, name, figure, step=None) -> None:
        pass

    def flush(self) -> None:
        pass


def _no_logs() -> dict:
    import inspect

    from sbi.inference import NPE

    return {"tracker": _NoTracker()} if "tracker" in inspect.signature(NPE.__init__).parameters else {}


def usable_columns(x: np.ndarray) -> list[int]:
    """Summary columns that vary across the simulations (a constant column carries no information
    and cannot be z-scored)."""
    sd = np.nanstd(x, axis=0)
    return [int(j) for j in np.flatnonzero(np.isfinite(sd) & (sd > 1e-12 * (1 + np.abs(np.nanmean(x, axis=0)))))]


def _network_builder(builder: dict, prior: Prior):
    """``posterior_nn`` of ``builder``; the prior's box is its support when theta is mapped to the real line."""
    from sbi.neural_nets import posterior_nn

    from fit.infer.settings import THETA_TRANSFORM

    extra = {"x_dist": prior.box_uniform()} if builder.get("z_score_theta") == THETA_TRANSFORM else {}
    return posterior_nn(**builder, **extra)


def train(prior: Prior, z: np.ndarray, x: np.ndarray, builder: dict, training: dict, seed: int) -> Estimator:
    """NPE on ``z (n, P)`` (prior coordinates) and ``x (n, D)``; simulations with a NaN summary are dropped."""
    from sbi.inference import NPE

    ok = np.isfinite(x).all(1)
    if ok.sum() < 10:
        raise EstimatorError(f"simulations: only {int(ok.sum())} of {len(x)} have finite summaries; need >= 10")
    cols = usable_columns(x[ok])
    theta = torch.tensor(z[ok], dtype=torch.float32)
    xs = torch.tensor(x[ok][:, cols], dtype=torch.float32)
    with seeded(seed), one_thread(), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        npe = NPE(
            prior=prior.box_uniform(),
            density_estimator=_network_builder(builder, prior),
            show_progress_bars=False,
            **_no_logs(),
        )
        net = npe.append_simulations(theta, xs).train(**training)
        summary = dict(getattr(npe, "summary", None) or npe._summary)  # epochs, losses (property since sbi 0.25)
    info = {
        "n_train": int(ok.sum()),
        "n_dropped_nonfinite": int((~ok).sum()),
        "epochs": int(summary["epochs_trained"][-1]) if summary.get("epochs_trained") else None,
        "best_validation_loss": float(summary["best_validation_loss"][-1])
        if summary.get("best_validation_loss")
        else None,
        "converged": (summary.get("converged") or [None])[-1],
    }
    return Estimator(net.eval(), prior, cols, dict(builder), x.shape[1], info)


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with path.open("rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def save(est: Estimator, out_dir: str | Path, extra: dict | None = None) -> tuple[Path, Path]:
    """``estimator.safetensors`` + ``estimator.json`` in ``out_dir``; returns both paths."""
    import sbi
    from safetensors.torch import save_file

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    weights, sidecar = out / WEIGHTS, out / SIDECAR
    state = {k: v.detach().contiguous().clone() for k, v in est.net.state_dict().items()}
    save_file(state, str(weights))
    meta = {
        "format": FORMAT,
        "builder": est.builder,
        "sbi_version": sbi.__version__,
        "torch_version": torch.__version__,
        "prior": est.prior.to_dict(),
        "theta_dim": est.prior.dim,
        "columns": est.columns,
        "x_dim_full": est.x_dim_full,
        "sha256": _sha256(weights),
        "training": est.info,
        **(extra or {}),
    }
    sidecar.write_text(json.dumps(meta, indent=2) + "\n")
    return weights, sidecar


def load(out_dir: str | Path) -> Estimator:
    """The estimator :func:`save` wrote: hash checked, network rebuilt from the sidecar, tensors from
    safetensors (never a pickle). Any mismatch is an :class:`EstimatorError` naming the file."""
    from safetensors import SafetensorError
    from safetensors.torch import load_file

    out = Path(out_dir)
    weights, sidecar = out / WEIGHTS, out / SIDECAR
    for p in (weights, sidecar):
        if not p.is_file():
            raise EstimatorError(f"{p}: missing (a trained estimator is {WEIGHTS} + {SIDECAR})")
    try:
        meta = json.loads(sidecar.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise EstimatorError(f"{sidecar}: not a JSON sidecar ({e})") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise EstimatorError(
            f"{sidecar}: format {meta.get('format') if isinstance(meta, dict) else None!r}, expected {FORMAT!r}"
        )
    digest = _sha256(weights)
    if digest != meta.get("sha256"):
        raise EstimatorError(
            f"{weights}: SHA-256 {digest[:16]}... does not match the sidecar's "
            f"{str(meta.get('sha256'))[:16]}...: the file was changed or replaced"
        )
    try:
        state = load_file(str(weights))
    except (SafetensorError, OSError, ValueError) as e:
        raise EstimatorError(f"{weights}: not a safetensors file ({e})") from None
    prior = Prior.from_dict(meta["prior"])
    cols = [int(c) for c in meta["columns"]]
    gen = torch.Generator().manual_seed(0)  # placeholder data for the shapes only (its statistics are overwritten)
    theta0 = torch.rand(64, prior.dim, generator=gen)  # inside the prior's box (the unconstrained map needs it)
    lo, hi = (torch.tensor(v, dtype=torch.float32) for v in (prior.z_low, prior.z_high))
    x0 = torch.rand(64, len(cols), generator=gen)
    with seeded(0), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        net = _network_builder(meta["builder"], prior)(theta0 * (hi - lo) + lo, x0)
    try:
        net.load_state_dict(state, strict=True)
    except RuntimeError as e:
        raise EstimatorError(f"{weights}: tensors do not fit the network the sidecar describes ({e})") from None
    return Estimator(net.eval(), prior, cols, meta["builder"], int(meta["x_dim_full"]), meta.get("training", {}))
