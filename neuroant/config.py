"""Typed configuration: dataclasses holding the spec's defaults (``../shared/spec/MODEL.md``).

Every field carries metadata (:func:`~neuroant.config_fields.config_field`): a one-line ``doc``,
and optional ``min``/``max`` bounds (every size-like field has a ``max``: what a 24 GiB machine can
hold, the reason beside it), ``choices`` and, for lists, ``max_len``/``length`` that :func:`validate`
enforces. An unknown key, a wrong type or an out-of-range value raises :class:`ConfigError` naming the
dotted field path (``walks.p_random``) and, when read from a file (:meth:`ModelConfig.from_file`), the
file. The field machinery, its checks and the size bounds are :mod:`neuroant.config_fields`'s; reading
and writing files is :mod:`neuroant.config_io`'s (the layers below). The brain's sections are here,
the walks' and the homing test's (:class:`WalkConfig`, :class:`HomingConfig`) in
:mod:`neuroant.config_protocol`. All of them, and ``config_field``, ``validate``,
``section_from_dict``, ``ConfigError`` and ``read_table``, can be imported from here.

Names that other layers resolve are checked here for their shape only: ``learning_vector.cues``
(cue names, :mod:`neuroant.brain.cues`, resolved when a brain is built),
``learning_vector.fitted`` (the fittable constants the cues declare) and
``homing.visual_compass`` (:mod:`neuroant.sim.compass`). ``plugins`` (top level) names the
modules that register user cues and compasses: :mod:`neuroant.plugins` imports them whenever a
config is made, so their names resolve.

Whether a Learning-Vector constant is *fitted* (``nn.Parameter``) or *fixed* (buffer) is chosen by
listing its name in :attr:`LearningVectorConfig.fitted`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from neuroant import plugins as plugin_modules
from neuroant.config_fields import (
    MAX_KC,
    MAX_PROBES,
    MAX_WIRING_ENTRIES,
    check_wiring_size,
    config_field,
    section_from_dict,
    validate,
)
from neuroant.config_io import (  # ConfigError and read_table are public here too
    ConfigError,
    read_table,
    to_toml,
)
from neuroant.config_protocol import HomingConfig, WalkConfig  # sections of ModelConfig: public here

#: Zernike amplitudes the eye gives the mushroom body (order 16; ``neuroant.vision.Eye`` default n_max).
ENCODER_AMPLITUDES = 81

#: Agents of a run (``--agents``, an overlay's ``run.agents``): the homing test runs 4 stages x 64
#: releases = 256 walkers per agent, ~100 B of records per walker and step: 1,000 agents x 400 steps ~ 10 GB.
MAX_AGENTS = 1_000


# --------------------------------------------------------------------------------------------
# Sensory periphery and brain
# --------------------------------------------------------------------------------------------


@dataclass
class VisionConfig:
    eye_height_m: float = config_field(
        0.01, "eye height above the ground (spec section 1)", min=0.0, min_exclusive=True
    )
    grid_spacing_m: float = config_field(
        0.0,
        "spacing of the cached amplitude grid used in walks; 0 = render every view exactly",
        min=0.0,
    )


@dataclass
class MushroomBodyConfig:
    n_vpn: int = config_field(
        81,
        "visual projection neurons: one per Zernike amplitude; in a ModelConfig it must equal the eye's 81 (order 16)",
        min=1,
        max=MAX_WIRING_ENTRIES // 1000,
    )
    n_kc: int = config_field(4000, "Kenyon cells", min=1, max=MAX_KC)
    kc_threshold: float = config_field(0.04, "KC firing threshold theta_kc", min=0.0)
    eta: float = config_field(0.01, "anti-Hebbian learning rate (reduced-vision species: 0.005)", min=0.0)
    w_kc2mbon_init: float = config_field(1.0, "initial KC->MBON weight", min=0.0)
    wiring: str = config_field(
        "reference",
        "VPN->KC wiring: 'reference' (each VPN -> U{fanout_min..fanout_max} KCs) or 'fan_in' "
        "(each KC samples kc_fan_in VPNs)",
        choices=("reference", "fan_in"),
    )
    # fan-outs and fan-ins are at most n_kc / n_vpn where used; this bound only stops a typo early
    vpn_fanout_min: int = config_field(10, "reference wiring: fewest KCs per VPN", min=1, max=MAX_KC)
    vpn_fanout_max: int = config_field(20, "reference wiring: most KCs per VPN", min=1, max=MAX_KC)
    kc_fan_in: int = config_field(10, "fan-in wiring: VPNs sampled by each KC", min=1, max=MAX_KC)
    familiarity_scale: float = config_field(
        0.1,
        "F_V = clip(1 - r_mbon / (familiarity_scale * n_kc), 0, 1); the code's 1 - r/400",
        min=0.0,
        min_exclusive=True,
    )
    surrogate_temperature: float = config_field(
        0.0, "KC step surrogate temperature for gradients (0 = hard step, no surrogate)", min=0.0
    )
    surrogate: str = config_field(
        "straight_through",
        "KC surrogate when surrogate_temperature > 0: 'straight_through' (hard forward, sigmoid gradient) or 'soft'",
        choices=("straight_through", "soft"),
    )

    def cross_check(self, prefix: str = "") -> None:
        """The rules across fields (:func:`validate` calls this once each field passed)."""
        if self.vpn_fanout_min > self.vpn_fanout_max:
            raise ConfigError(
                f"{prefix}vpn_fanout_min = {self.vpn_fanout_min} exceeds vpn_fanout_max = {self.vpn_fanout_max}"
            )
        check_wiring_size(f"{prefix}n_kc", self.n_vpn, self.n_kc)


@dataclass
class LateralHornConfig:
    field: str = config_field(
        "gaussian",
        "odour field: 'gaussian' at the nest, wind-blown 'plume', or 'none'",
        choices=("gaussian", "plume", "none"),
    )
    sigma_m: float = config_field(
        0.18, "odour spread sigma (walks override it with walks.sigma_m)", min=0.0, min_exclusive=True
    )
    wind_direction_rad: float = config_field(0.0, "plume: direction the wind blows towards (allocentric)")
    wind_strength: float = config_field(
        1.0, "plume: downwind stretch; sigma_downwind = sigma * (1 + wind_strength)", min=0.0
    )
    direction: str = config_field(
        "sampling",
        "theta_O: 'sampling' (steepest of n_probes), 'soft_argmax' (differentiable) or 'exact' bearing (the code)",
        choices=("sampling", "soft_argmax", "exact"),
    )
    n_probes: int = config_field(36, "directions sampled around the agent", min=1, max=MAX_PROBES)
    probe_distance_m: float = config_field(0.01, "sampling distance (one step length)", min=0.0, min_exclusive=True)
    soft_temperature: float = config_field(
        0.01, "soft-argmax temperature on concentration differences", min=0.0, min_exclusive=True
    )


@dataclass
class PathIntegrationConfig:
    noise_fraction: float = config_field(
        0.01, "Gaussian noise s.d. per component, as a fraction of the step length (0 = noiseless, the code)", min=0.0
    )
    bearing: str = config_field(
        "pi",
        "theta_PI from the noisy 'pi' home vector, or the 'exact' bearing to the nest (the code)",
        choices=("pi", "exact"),
    )


@dataclass
class RingAttractorConfig:
    """The CX ring attractor (``neuroant.brain.central_complex``).

    Defaults tuned with ``python -m neuroant.bench ring``.
    """

    # the ring's weights are (N, N) and each cue's input (B, N): 4,096 neurons is 128 MB of weights
    n_neurons: int = config_field(16, "neurons on the ring", min=3, max=4_096)
    # unrolled once per step and walker; 10,000 iterations is 170x the default's 60
    n_iterations: int = config_field(60, "Euler steps the dynamics are unrolled for", min=1, max=10_000)
    dt: float = config_field(
        0.2,
        "Euler step in units of the membrane time constant (<= 1 keeps rates >= 0)",
        min=0.0,
        max=1.0,
        min_exclusive=True,
    )
    excitation_gain: float = config_field(
        0.5, "recurrent excitation strength (row sum of w_ring2ring; must be < 1 for bounded rates)", min=0.0
    )
    excitation_kappa: float = config_field(
        2.0, "von Mises tuning width of recurrent excitation (larger = narrower)", min=0.0
    )
    inhibition_gain: float = config_field(2.0, "global inhibition: input -= inhibition_gain x mean rate", min=0.0)
    input_kappa: float = config_field(2.0, "von Mises width of a cue's input bump", min=0.0)
    input_gain: float = config_field(
        1.0, "scale of cue inputs (peak amplitude = weight x gain)", min=0.0, min_exclusive=True
    )
    steering_gain: float = config_field(
        1.0,
        "steering read-out: turn = gain x (bump - heading) angle from the CPU1-like comparison; 1 = onto the bump",
        min=0.0,
    )
    trainable: bool = config_field(
        False, "register the ring's gains and widths as nn.Parameter (fitting) instead of buffers"
    )


@dataclass
class LearningVectorConfig:
    fusion: str = config_field(
        "vector_sum",
        "cue fusion: the paper's 'vector_sum' or the CX 'ring_attractor'",
        choices=("vector_sum", "ring_attractor"),
    )
    scale_o: float = config_field(math.pi, "L_O = scale_o * F_O", min=0.0)
    scale_pi: float = config_field(math.pi, "L_PI = max(scale_pi - scale_pi * pi_slope * r / D_k, 0)", min=0.0)
    pi_slope: float = config_field(0.5, "slope of L_PI in units of scale_pi per D_k", min=0.0)
    scale_v: float = config_field(math.pi, "L_V at full familiarity", min=0.0)
    # the window is (B, W) float64 per walker: the homing test's 2,560 walkers x 10,000 = 205 MB
    window: int = config_field(20, "sliding window W of r_mbon values for L_V", min=1, max=10_000)
    window_k: float = config_field(2.0, "threshold multiplier: L_V ramps between m - k s and m + k s", min=0.0)
    window_init_mean: float = config_field(400.0, "window mean before any value (the code's 400)")
    cap: float = config_field(math.pi, "cap on the combined offset L", min=0.0)
    rotation_sign: float = config_field(
        -1.0, "Learning Vector = rotate(H, rotation_sign * L); -1 = clockwise (the code)", choices=(-1.0, 1.0)
    )
    weight_o_gain: float = config_field(1.0, "weight rule: alpha = weight_o_gain * F_O", min=0.0)
    weight_v_gain: float = config_field(1.0, "weight rule: gamma = weight_v_gain * F_V", min=0.0)
    weight_pi_base: float = config_field(1.0, "weight rule: beta = max(weight_pi_base - alpha - gamma, 0)", min=0.0)
    # each visual probe is a render per agent and step
    visual_probes: int = config_field(6, "P_V directions probed for theta_V", min=1, max=MAX_PROBES)
    visual_probe_distance_m: float = config_field(
        0.1, "U_probe: probe distance (the code's 0.1 m; the paper's text: one step)", min=0.0, min_exclusive=True
    )
    visual_probe_relative: bool = config_field(
        False, "probe directions relative to the heading (else allocentric 0, 60, ... deg)"
    )
    smooth_temperature: float = config_field(
        0.0, "> 0: smooth clips and ramps (softplus/sigmoid at this temperature) for fitting; 0 = the paper's hard maps"
    )
    fitted: list = config_field(
        [],
        "names of the constants registered as nn.Parameter (fitted); the rest are buffers: the "
        "fittable constants of the cues fused (neuroant.brain.build.fittable_constants) and cap",
        allow_empty=True,
    )
    cues: list = config_field(
        ["odour", "pi", "vision"], "the cues fused, by name in the cue registry (neuroant.brain.cues), in this order"
    )
    cue_settings: dict = config_field(
        {},
        "a cue's own settings, by cue name: [learning_vector.cue_settings.<cue>] "
        "(the keys the cue declares; see neuroant.brain.cues)",
    )
    homing_weight: str = config_field(
        "one",
        "the fallback (PI) weight in the homing phase: 'one' (the spec: beta = 1) or 'rule' (beta keeps its rule, "
        "max(base - alpha - gamma, 0); only the offset switches off), the reading of the paper's walk-2 weights",
        choices=("one", "rule"),
    )


@dataclass
class ModelConfig:
    """The whole model with the spec's defaults: ``ModelConfig()`` is the paper's baseline.

    ``plugins``: modules (outside the package too) imported before any name is resolved; they
    register cues and compasses (:mod:`neuroant.plugins`). In a TOML file a top-level key.
    """

    plugins: list = config_field(
        [],
        "modules (names, or .py files) that register cues and compasses (neuroant.plugins), "
        "imported in every process before names are resolved",
        allow_empty=True,
        check=plugin_modules.check_names,
    )
    vision: VisionConfig = field(default_factory=VisionConfig)
    mushroom_body: MushroomBodyConfig = field(default_factory=MushroomBodyConfig)
    lateral_horn: LateralHornConfig = field(default_factory=LateralHornConfig)
    path_integration: PathIntegrationConfig = field(default_factory=PathIntegrationConfig)
    ring_attractor: RingAttractorConfig = field(default_factory=RingAttractorConfig)
    learning_vector: LearningVectorConfig = field(default_factory=LearningVectorConfig)
    walks: WalkConfig = field(default_factory=WalkConfig)
    homing: HomingConfig = field(default_factory=HomingConfig)

    def __post_init__(self) -> None:
        validate(self)
        if self.mushroom_body.n_vpn != ENCODER_AMPLITUDES:  # the MB alone takes any n_vpn; the model's eye gives 81
            raise ConfigError(
                f"mushroom_body.n_vpn = {self.mushroom_body.n_vpn} must equal the eye's "
                f"{ENCODER_AMPLITUDES} Zernike amplitudes (order 16), which are its inputs"
            )
        hc = self.homing
        check_wiring_size("homing.compass_n_kc", hc.compass_view[0] * hc.compass_view[1], hc.compass_n_kc)
        self.plugins = plugin_modules.normalise(self.plugins)  # a file: its absolute path, for every worker
        plugin_modules.load(self.plugins)  # before any cue or compass name is resolved

    # ---- I/O --------------------------------------------------------------------------------
    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> ModelConfig:
        """Build from a nested dict; keys not given keep their defaults."""
        if isinstance(data, dict) and "experiment" in data:
            raise ConfigError(
                "[experiment] is not part of the model's config: read the file with "
                "neuroant.experiments.config.load_config_file, which splits model and experiment"
            )
        return section_from_dict(cls, data, "", self_validating=True)  # __post_init__ validates

    @classmethod
    def from_file(cls, path: str | Path) -> ModelConfig:
        """Load a TOML (``.toml``) or YAML (``.yaml``/``.yml``, needs PyYAML) file of model sections.

        A file that also says which experiment to run (an ``[experiment]`` section) is read with
        :func:`neuroant.experiments.config.load_config_file`, which splits the two. Errors name the file.
        """
        data = read_table(path)
        try:
            return cls.from_dict(data)
        except ConfigError as e:
            raise type(e)(f"{path}: {e}") from None

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    def to_toml(self) -> str:
        """A TOML text that :meth:`from_file` reads back to an equal config."""
        return to_toml(self.to_dict())

    def save(self, path: str | Path) -> None:
        Path(path).write_text(self.to_toml())

    def replace(self, **sections: Any) -> ModelConfig:
        """A copy with some fields overridden: ``cfg.replace(mushroom_body={"eta": 0.005})``
        (a section: a table of its fields; ``plugins``: the whole list)."""
        data = self.to_dict()
        for name, updates in sections.items():
            if name not in data:
                raise ConfigError(f"unknown config section {name!r}")
            if not isinstance(data[name], dict):
                data[name] = updates
                continue
            if not isinstance(updates, dict):
                raise ConfigError(f"{name}: expected a table of fields, got {type(updates).__name__}")
            data[name].update(updates)
        return ModelConfig.from_dict(data)
