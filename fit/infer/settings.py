"""Inference settings: ``fit/configs/infer.toml`` (the default run), ``--quick`` overlays
``fit/configs/infer_quick.toml`` on it, then the command-line flags.

Tables::

    [infer]      # the run: params, walks, agents, simulations, calibration, ppc_draws, recovery,
                 # learning_curve, seed, data
    [prior]      # the prior (fit.infer.prior.build_prior): kinds and boxes
    [estimator]  # sbi's neural posterior estimator: builder hyperparameters and training
    [model]      # overrides of ModelConfig() (the model simulated)
"""

from __future__ import annotations

import copy
import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from neuroant.config import ConfigError, ModelConfig

CONFIGS = Path(__file__).resolve().parent.parent / "configs"
DEFAULT = CONFIGS / "infer.toml"
QUICK = CONFIGS / "infer_quick.toml"
MODELS = ("maf", "nsf", "mdn", "made", "zuko_maf", "zuko_nsf")
Z_SCORES = ("independent", "structured", "none")
# theta only: sbi maps the prior's box onto the real line before the flow (zuko flows and mdn): no
# posterior mass outside the prior, so no rejection sampling
THETA_TRANSFORM = "transform_to_unconstrained"
UNCONSTRAINED_MODELS = ("zuko_maf", "zuko_nsf", "mdn")
MOMENTS = ("mean", "sd")  # a summary's moments per walk and statistic, in this order
STATISTICS = ("max_distance_m", "area_m2", "tortuosity_rad", "n_scans", "n_steps")


class InferSettingsError(ConfigError):
    """An inference setting is unknown or out of range; the message names it."""


def _split(value: Any) -> Any:
    """A comma-separated string (a command-line flag) as a list of its non-empty items; else ``value``."""
    return [v.strip() for v in value.split(",") if v.strip()] if isinstance(value, str) else value


@dataclass(frozen=True)
class EstimatorSettings:
    """``sbi.neural_nets.posterior_nn`` builder arguments and ``NPE.train`` arguments."""

    model: str = "zuko_maf"
    hidden_features: int = 50
    num_transforms: int = 5
    z_score_x: str = "independent"
    z_score_theta: str = THETA_TRANSFORM
    training_batch_size: int = 100
    learning_rate: float = 5e-4
    validation_fraction: float = 0.1
    stop_after_epochs: int = 20
    max_num_epochs: int = 1000

    def __post_init__(self) -> None:
        if self.model not in MODELS:
            raise InferSettingsError(f"estimator.model = {self.model!r} must be one of {list(MODELS)}")
        if self.z_score_x not in Z_SCORES:
            raise InferSettingsError(f"estimator.z_score_x = {self.z_score_x!r} must be one of {list(Z_SCORES)}")
        if self.z_score_theta not in (*Z_SCORES, THETA_TRANSFORM):
            raise InferSettingsError(
                f"estimator.z_score_theta = {self.z_score_theta!r} must be one of {[*Z_SCORES, THETA_TRANSFORM]}"
            )
        if self.z_score_theta == THETA_TRANSFORM and self.model not in UNCONSTRAINED_MODELS:
            raise InferSettingsError(
                f"estimator.z_score_theta = {THETA_TRANSFORM!r} needs estimator.model in "
                f"{list(UNCONSTRAINED_MODELS)} (sbi implements it there), not {self.model!r}"
            )
        for n in ("hidden_features", "num_transforms", "training_batch_size", "stop_after_epochs", "max_num_epochs"):
            v = getattr(self, n)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise InferSettingsError(f"estimator.{n} = {v!r} must be an integer >= 1")
        if not (isinstance(self.learning_rate, (int, float)) and 0 < self.learning_rate < 1):
            raise InferSettingsError(f"estimator.learning_rate = {self.learning_rate!r} must lie in (0, 1)")
        if not (isinstance(self.validation_fraction, (int, float)) and 0 < self.validation_fraction < 0.5):
            raise InferSettingsError(
                f"estimator.validation_fraction = {self.validation_fraction!r} must lie in (0, 0.5)"
            )

    def builder(self) -> dict:
        """The ``posterior_nn`` keyword arguments (what the sidecar records to rebuild the network)."""
        return {
            "model": self.model,
            "hidden_features": self.hidden_features,
            "num_transforms": self.num_transforms,
            "z_score_x": self.z_score_x,
            "z_score_theta": self.z_score_theta,
        }

    def training(self) -> dict:
        return {
            "training_batch_size": self.training_batch_size,
            "learning_rate": float(self.learning_rate),
            "validation_fraction": float(self.validation_fraction),
            "stop_after_epochs": self.stop_after_epochs,
            "max_num_epochs": self.max_num_epochs,
        }


@dataclass
class InferSettings:
    """Everything an inference run needs (see the module docstring for the file layout)."""

    params: list = field(default_factory=lambda: ["D_*"])
    walks: int = 4
    agents: int = 8
    batch: int = 16  # simulations walked as one batch of agents (speed only: the results do not change)
    simulations: int = 500
    calibration: int = 200
    calibration_samples: int = 200
    posterior_samples: int = 4000
    ppc_draws: int = 100
    recovery: int = 20  # synthetic data sets from known constants (0: none)
    recovery_samples: int = 1000  # posterior draws per recovery data set
    learning_curve: list = field(default_factory=lambda: [0.25, 0.5])  # budgets retrained on ([]: none)
    seed: int = 0
    world: str = "default"
    world_seed: int = 0
    targets: str = ""
    trajectories: str = ""
    statistics: list = field(default_factory=list)  # empty: the data's (targets: max distance, area)
    # per walk and statistic, the moments over ants the inference compares: "mean" and/or "sd"
    moments: list = field(default_factory=lambda: ["mean"])
    truth: dict = field(default_factory=dict)  # synthetic data: the observation simulated at these values
    gradient_fit: str = ""  # a `neuroant fit` output folder (summary.json): its estimate is marked
    track_step_m: float = 0.0
    track_columns: str = ""
    nest_xy_m: list = field(default_factory=lambda: [0.0, 0.0])
    prior: dict = field(default_factory=dict)
    estimator: EstimatorSettings = field(default_factory=EstimatorSettings)
    model: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        mins = {
            "walks": 1,
            "agents": 2,
            "batch": 1,
            "simulations": 20,
            "calibration": 0,
            "calibration_samples": 10,
            "posterior_samples": 100,
            "ppc_draws": 0,
            "recovery": 0,
            "recovery_samples": 100,
            "seed": 0,
            "world_seed": 0,
        }
        for name, lo in mins.items():
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < lo:
                raise InferSettingsError(f"infer.{name} = {v!r} must be an integer >= {lo}")
        self.params = _split(self.params)
        if not isinstance(self.params, list) or not self.params or not all(isinstance(p, str) for p in self.params):
            raise InferSettingsError(f"infer.params = {self.params!r} must be a non-empty list of parameter names")
        self._check_learning_curve()
        self.moments = _split(self.moments)
        ok = isinstance(self.moments, list) and self.moments and all(m in MOMENTS for m in self.moments)
        if not ok or len(set(self.moments)) != len(self.moments):
            raise InferSettingsError(
                f"infer.moments = {self.moments!r} must be a non-empty list of distinct moments from {list(MOMENTS)}"
            )
        self.moments = [m for m in MOMENTS if m in self.moments]  # the summaries' order
        bad = [s for s in self.statistics if s not in STATISTICS]
        if bad:
            raise InferSettingsError(f"infer.statistics: {bad[0]!r} is not one of {list(STATISTICS)}")
        if self.targets and self.trajectories:
            raise InferSettingsError("give --targets or --trajectories, not both")
        if not isinstance(self.truth, dict) or not all(
            isinstance(v, (int, float)) and math.isfinite(v) for v in self.truth.values()
        ):
            raise InferSettingsError(f"infer.truth = {self.truth!r} must be a table of parameter = number")
        if not isinstance(self.estimator, EstimatorSettings):
            raise InferSettingsError("estimator: expected an [estimator] table")

    def _check_learning_curve(self) -> None:
        lc = self.learning_curve
        if not isinstance(lc, list) or not all(
            isinstance(f, (int, float)) and not isinstance(f, bool) and 0 < f < 1 for f in lc
        ):
            raise InferSettingsError(f"infer.learning_curve = {lc!r} must be a list of fractions in (0, 1)")
        small = [f for f in lc if round(f * self.simulations) < 20]
        if small:
            raise InferSettingsError(
                f"infer.learning_curve: {small[0]} of {self.simulations} simulations is under 20 (too few to train on)"
            )

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> InferSettings:
        tables = {"infer", "prior", "estimator", "model"}
        unknown = sorted(set(data) - tables)
        if unknown:
            raise InferSettingsError(f"unknown infer-config table [{unknown[0]}] (known: {sorted(tables)})")
        run = dict(data.get("infer", {}))
        known = {f.name for f in dataclasses.fields(cls)} - {"prior", "estimator", "model"}
        bad = sorted(set(run) - known)
        if bad:
            raise InferSettingsError(f"unknown key infer.{bad[0]} (known: {', '.join(sorted(known))})")
        est = dict(data.get("estimator", {}))
        bad = sorted(set(est) - {f.name for f in dataclasses.fields(EstimatorSettings)})
        if bad:
            raise InferSettingsError(f"unknown key estimator.{bad[0]}")
        try:
            return cls(
                **run,
                prior=dict(data.get("prior", {})),
                estimator=EstimatorSettings(**est),
                model=dict(data.get("model", {})),
            )
        except TypeError as e:
            raise InferSettingsError(str(e)) from e

    @classmethod
    def load(cls, path: str | Path | None = None, quick: bool = False) -> InferSettings:
        """``path`` (default :data:`DEFAULT`), with the :data:`QUICK` overlay when ``quick``."""
        data = _read(Path(path) if path else DEFAULT)
        if quick:
            data = merge(data, _read(QUICK))
        try:
            return cls.from_dict(data)
        except InferSettingsError as e:
            raise InferSettingsError(f"{path or DEFAULT}{' + ' + QUICK.name if quick else ''}: {e}") from None

    def updated(self, **overrides: Any) -> InferSettings:
        """A copy with the given fields replaced (``None``: an unset flag, ignored)."""
        return dataclasses.replace(self, **{k: v for k, v in overrides.items() if v is not None})

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["estimator"] = dataclasses.asdict(self.estimator)
        return d

    def model_config(self) -> ModelConfig:
        """The model simulated: ``ModelConfig()`` with [model] and ``walks.n_walks = walks``."""
        data = copy.deepcopy(self.model)
        data.setdefault("walks", {})["n_walks"] = self.walks
        return ModelConfig.from_dict(data)


def _read(path: Path) -> dict:
    if not path.is_file():
        raise InferSettingsError(f"infer config {path} does not exist")
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except UnicodeDecodeError as e:
        raise InferSettingsError(f"{path}: not UTF-8 text (byte {e.start}: {e.reason})") from None
    except tomllib.TOMLDecodeError as e:
        raise InferSettingsError(f"{path}: not valid TOML: {e}") from e


def merge(base: dict, over: dict) -> dict:
    """``over`` laid on ``base`` table by table (a table merges, any other value replaces)."""
    out = copy.deepcopy(base)
    for k, v in over.items():
        out[k] = merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else copy.deepcopy(v)
    return out
