"""What an experiment runs, apart from the model: :class:`ExperimentConfig`, presets and overlays.

An experiment TOML (``neuroant/experiments/configs/<preset>.toml``) holds model sections
(overrides of :class:`~neuroant.config.ModelConfig`, e.g. ``[mushroom_body] eta = 0.005``) and an
``[experiment]`` section (:class:`ExperimentConfig`: the world, the stages to run, what to compare
with). An *overlay* (``quick.toml``) holds the same sections plus ``[run] agents``, applied on top
of the base config before the preset: ``--quick`` is that overlay, not code.

Layering of one preset's configs: ``--config FILE`` (or the defaults) -> overlay (``--quick``) ->
the preset's TOML. A *joined* preset ``A+B`` lays B's TOML over A's (model sections field by field,
``[experiment]`` key by key): ``snapshot-walks+panorama-rotation`` is the panorama-rotation
experiment on the snapshot-walks model, without a TOML of its own.
"""

from __future__ import annotations

import dataclasses
import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from neuroant.config import MAX_AGENTS, ConfigError, ModelConfig
from neuroant.config_fields import config_field, section_from_dict
from neuroant.config_io import read_table

#: Stage kinds an experiment can declare, in the order ``reproduce`` runs them.
STAGE_KINDS = ("walks", "homing", "heatmaps", "rotation")
#: Comparisons an experiment can declare with its ``control`` preset.
COMPARISONS = ("vision", "downwind_lean", "paired")

#: Preset name -> its TOML in ``configs/``. Adding a preset = one TOML and one line here.
PRESETS = {
    "baseline": "baseline.toml",
    "reduced-vision": "reduced_vision.toml",
    "empty-world": "empty_world.toml",
    "asymmetric-odour": "asymmetric_odour.toml",
    "panorama-rotation": "panorama_rotation.toml",
    # model variants: documented options beside the spec's model, run only when named (--preset)
    "snapshot-walks": "snapshot_walks.toml",
    "opponent-walks": "opponent_walks.toml",
    "continuous-walks": "continuous_walks.toml",
}
#: The presets a run without --preset runs: the paper's experiments on the spec's model.
PAPER_PRESETS = ("baseline", "reduced-vision", "empty-world", "asymmetric-odour", "panorama-rotation")
#: Joins presets: ``A+B`` is preset A with preset B's TOML laid over it (:func:`preset_parts`).
PRESET_JOIN = "+"


@dataclass
class ExperimentConfig:
    """Which experiment a preset runs on top of the model (not a model parameter)."""

    world: str = config_field("default", "'default' (procedural), 'empty', or a path to a world file")
    world_seed: int = config_field(0, "seed of the procedural default world", min=0)
    stages: list = config_field(
        ["walks", "homing"],
        f"stages to run, of {list(STAGE_KINDS)}; 'rotation' runs the walks "
        "with the panorama rotated (and their unrotated control)",
        choices=STAGE_KINDS,
    )
    rotate_world_deg: float = config_field(0.0, "panorama rotation about the nest applied between walks (0 = none)")
    rotate_after_walks: list = config_field(
        [1, 3], "rotation conditions: rotate after this many walks (1 = naive, 3 = experienced)"
    )
    control: str = config_field("", "another preset of the same run this one is compared with ('' = none)")
    comparisons: list = config_field(
        [], f"comparisons with the control preset, of {list(COMPARISONS)}", choices=COMPARISONS, allow_empty=True
    )
    # (2 cells + 1)^2 grid points, each rendered and its 81 amplitudes cached (648 B): 500 -> 650 MB
    heatmap_cells: int = config_field(30, "MBON heat maps: cells from the nest to the edge of the map", min=1, max=500)

    @classmethod
    def from_dict(cls, data: dict[str, Any], prefix: str = "experiment.") -> ExperimentConfig:
        data = dict(data)
        if "homing" in data:  # configs written before ``stages`` existed say ``homing = true/false``
            homing = data.pop("homing")
            if not isinstance(homing, bool):
                raise ConfigError(f"{prefix}homing = {homing!r} must be true or false")
            stages = [s for s in data.get("stages", cls().stages) if s != "homing"]
            data["stages"] = stages[:1] + ["homing"] + stages[1:] if homing else stages
        return section_from_dict(cls, data, prefix)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    def replace(self, **updates: Any) -> ExperimentConfig:
        return ExperimentConfig.from_dict({**self.to_dict(), **updates})


def split_sections(data: dict[str, Any], where: str) -> tuple[dict, dict]:
    """``data``'s model sections and its ``[experiment]`` table (both possibly empty)."""
    if not isinstance(data, dict):
        raise ConfigError(f"{where}: top level must be a table")
    model = {k: v for k, v in data.items() if k != "experiment"}
    exp = data.get("experiment", {})
    if not isinstance(exp, dict):
        raise ConfigError(f"{where}: [experiment] must be a table")
    return model, exp


def load_config_file(path: str | Path | None) -> tuple[ModelConfig, ExperimentConfig]:
    """A config file (``--config``; TOML or YAML) as the model and the experiment settings it names.

    ``None`` gives the defaults. Files written before the split (with ``experiment`` inside the
    model config) load unchanged.
    """
    if path is None:
        return ModelConfig(), ExperimentConfig()
    model, exp = split_sections(read_table(path), str(path))
    try:
        return ModelConfig.from_dict(model), ExperimentConfig.from_dict(exp)
    except ConfigError as e:
        raise ConfigError(f"{path}: {e}") from e


# --------------------------------------------------------------------------------------------
# Presets
# --------------------------------------------------------------------------------------------


def read_packaged(name: str, folder: str | Path | None = None) -> dict[str, Any]:
    """The TOML ``name`` of ``neuroant/experiments/configs/`` (or of ``folder``: an experiment's own
    folder outside the package) as a dict; :class:`ConfigError` naming the file if it is missing or
    not valid TOML. The one reader of an experiment's packaged settings."""
    if folder is None:
        where = f"neuroant/experiments/configs/{name}"
        path = resources.files("neuroant.experiments").joinpath("configs", name)
    else:
        path = Path(folder) / name
        where = str(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        raise ConfigError(f"{where}: cannot read the experiment's TOML ({e})") from e
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{where}: not valid TOML: {e}") from e


def preset_parts(name: str) -> list[str]:
    """The packaged presets ``name`` joins (``"snapshot-walks+panorama-rotation"`` -> both; a plain
    name -> itself); :class:`ConfigError` naming an unknown part."""
    parts = name.split(PRESET_JOIN) if isinstance(name, str) else [name]
    for part in parts:
        if part not in PRESETS:
            joined = f" (in {name!r})" if len(parts) > 1 else ""
            raise ConfigError(
                f"unknown preset {part!r}{joined}; choose from {', '.join(PRESETS)}, "
                f"or join them with {PRESET_JOIN!r} (e.g. snapshot-walks+panorama-rotation)"
            )
    return parts


def preset_file(name: str) -> str:
    """The TOML file(s) of preset ``name``, for messages (``snapshot_walks.toml+panorama_rotation.toml``)."""
    return PRESET_JOIN.join(PRESETS[part] for part in preset_parts(name))


def preset_table(name: str) -> dict[str, Any]:
    """A preset's TOML as a nested dict (model sections and ``experiment``); a joined preset's
    parts merged in order, each section key by key (the later part wins)."""
    merged: dict[str, Any] = {}
    for part in preset_parts(name):
        for section, table in read_packaged(PRESETS[part]).items():
            merged[section] = {**merged.get(section, {}), **table} if isinstance(table, dict) else table
    return merged


def preset_overrides(name: str) -> dict[str, Any]:
    """The preset's model overrides (sections of :meth:`ModelConfig.replace`)."""
    return split_sections(preset_table(name), preset_file(name))[0]


def load_preset(name: str, base: ModelConfig | None = None) -> ModelConfig:
    """``base`` (default: the baseline) with the preset's model overrides applied."""
    base = base if base is not None else ModelConfig()
    return base.replace(**preset_overrides(name))


def load_experiment(
    name: str, model: ModelConfig | None = None, experiment: ExperimentConfig | None = None
) -> tuple[ModelConfig, ExperimentConfig]:
    """Preset ``name`` on top of ``model`` and ``experiment`` (defaults: the baseline's)."""
    where = preset_file(name)
    model_o, exp_o = split_sections(preset_table(name), where)
    model = (model if model is not None else ModelConfig()).replace(**model_o)
    experiment = experiment if experiment is not None else ExperimentConfig()
    return model, ExperimentConfig.from_dict({**experiment.to_dict(), **exp_o}, prefix=f"{where}: experiment.")


# --------------------------------------------------------------------------------------------
# Overlays (--quick)
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Overlay:
    """A TOML applied on top of a base config: model sections, ``experiment``, and ``[run] agents``."""

    name: str
    model: dict[str, dict[str, Any]]
    experiment: dict[str, Any]
    agents: int | None

    def apply(self, model: ModelConfig, experiment: ExperimentConfig) -> tuple[ModelConfig, ExperimentConfig]:
        return model.replace(**self.model), experiment.replace(**self.experiment)


def load_overlay(name: str = "quick") -> Overlay:
    """The packaged overlay ``configs/<name>.toml`` (e.g. ``quick``), checked against the configs."""
    data = read_packaged(f"{name}.toml")
    run = data.pop("run", {})
    model, exp = split_sections(data, f"{name}.toml")
    unknown = sorted(set(run) - {"agents"})
    if unknown:
        raise ConfigError(f"{name}.toml: unknown key run.{unknown[0]} (known: agents)")
    agents = run.get("agents")
    bad = isinstance(agents, bool) or not isinstance(agents, int) or not 1 <= agents <= MAX_AGENTS
    if agents is not None and bad:
        raise ConfigError(f"{name}.toml: run.agents = {agents!r} must be an integer in 1..{MAX_AGENTS}")
    overlay = Overlay(name, model, exp, agents)
    try:  # fail here, naming the overlay, not later in a stage
        overlay.apply(ModelConfig(), ExperimentConfig())
    except ConfigError as e:
        raise ConfigError(f"{name}.toml: {e}") from e
    return overlay


# --------------------------------------------------------------------------------------------
# Overrides (a sweep's fields): dotted names, applied after the preset
# --------------------------------------------------------------------------------------------


def override_sections(overrides: dict[str, Any], where: str) -> tuple[dict[str, dict[str, Any]], dict[str, Any]]:
    """``{"mushroom_body.eta": 0.005, "experiment.world_seed": 1}`` as model sections and experiment fields.

    A name must be ``section.field`` (a :class:`~neuroant.config.ModelConfig` section or
    ``experiment``); :class:`ConfigError` names ``where`` and the bad name.
    """
    model: dict[str, dict[str, Any]] = {}
    exp: dict[str, Any] = {}
    sections = {f.name for f in dataclasses.fields(ModelConfig)}
    for key, value in overrides.items():
        parts = key.split(".") if isinstance(key, str) else []
        if len(parts) != 2 or not all(parts):
            raise ConfigError(f"{where}: {key!r} must be a dotted config field, section.field (e.g. mushroom_body.eta)")
        section, name = parts
        if section == "experiment":
            exp[name] = value
        elif section in sections:
            model.setdefault(section, {})[name] = value
        else:
            raise ConfigError(
                f"{where}: {key!r}: unknown config section {section!r} "
                f"(known: {', '.join(sorted(sections))}, experiment)"
            )
    return model, exp


def apply_overrides(
    model: ModelConfig, experiment: ExperimentConfig, overrides: dict[str, Any] | None, where: str = "overrides"
) -> tuple[ModelConfig, ExperimentConfig]:
    """``model`` and ``experiment`` with the dotted ``overrides`` set (checked: errors name the field)."""
    if not overrides:
        return model, experiment
    m, e = override_sections(overrides, where)
    try:
        return model.replace(**m), experiment.replace(**e)
    except ConfigError as err:
        raise ConfigError(f"{where}: {err}") from err
