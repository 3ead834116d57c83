"""Config files that would exhaust memory, or the parser, fail at load with a named error (issue 26).

Every size-like field has an upper bound in its metadata (:mod:`neuroant.config`); a value beyond it,
an integer beyond any float, a malformed list, a file nested thousands deep: each a
:class:`~neuroant.config.ConfigError` naming the field and the file, raised before any walk.
"""

from __future__ import annotations

import dataclasses
import tracemalloc

import pytest

from neuroant.cli import main as cli_main
from neuroant.config import ConfigError, ModelConfig
from neuroant.experiments.config import load_config_file


def _toml(tmp_path, text: str, name: str = "bad.toml"):
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return p


@pytest.mark.parametrize(
    "text, field",
    [
        ("[mushroom_body]\nn_kc = 1000000000\n", r"mushroom_body.n_kc = 1000000000 must be <= 100000"),
        ("[mushroom_body]\nn_kc = 1e9\n", r"mushroom_body.n_kc = 1000000000.0 must be an integer"),
        (f"[mushroom_body]\nn_kc = {2**70}\n", r"mushroom_body.n_kc = 1180591620717411303424 must be <= 100000"),
        ("[lateral_horn]\nn_probes = 100000000\n", r"lateral_horn.n_probes = 100000000 must be <= 3600"),
        ("[learning_vector]\nwindow = 1000000000\n", r"learning_vector.window = 1000000000 must be <= 10000"),
        ("[learning_vector]\nvisual_probes = 100000\n", r"learning_vector.visual_probes = 100000 must be <= 3600"),
        ("[walks]\nfail_factor = 1e6\n", r"walks.fail_factor = 1000000.0 must be <= 10.0"),
        ("[walks]\nn_walks = 40\n", r"walks.n_walks = 40 must be <= 12"),
        ("[homing]\nmax_steps = 1000000000\n", r"homing.max_steps = 1000000000 must be <= 10000"),
        ("[homing]\ncompass_view = [36]\n", r"homing.compass_view = \[36\] must have 2 entries"),
        ("[homing]\ncompass_view = [36, 10.5]\n", r"homing.compass_view\[1\] = 10.5 must be an integer"),
        ("[homing]\ncompass_view = [3600, 10]\n", r"homing.compass_view\[0\] = 3600 must be <= 360"),
        (
            "[homing]\ncompass_n_kc = 100000\ncompass_view = [360, 90]\n",
            r"homing.compass_n_kc: 32400 inputs x 100000 KCs",
        ),
        ("[homing]\ndistances_m = [" + ", ".join(["1"] * 40) + "]\n", r"homing.distances_m has 40 entries; at most 32"),
        ("[ring_attractor]\nn_neurons = 100000\n", r"ring_attractor.n_neurons = 100000 must be <= 4096"),
        ("[experiment]\nheatmap_cells = 20000\n", r"experiment.heatmap_cells = 20000 must be <= 500"),
        ("[walks]\nstep_m = " + "9" * 400 + "\n", r"walks.step_m = 9{20}.* is out of range"),
    ],
)
def test_a_size_beyond_its_bound_is_named_with_the_file(tmp_path, text, field):
    p = _toml(tmp_path, text)
    tracemalloc.start()
    try:
        with pytest.raises(ConfigError, match=rf"^{p}: {field}"):
            load_config_file(p)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 20e6  # refused before anything is allocated (memory, not a clock: machine-independent)


def test_every_size_like_field_has_an_upper_bound():
    """The integer fields of the model config (counts and sizes) each state a ``max``."""
    free = {"first_scan_interval", "world_seed"}  # an interval (no allocation) and a seed
    for section in dataclasses.fields(ModelConfig):
        value = getattr(ModelConfig(), section.name)
        if not dataclasses.is_dataclass(value):
            continue
        for f in dataclasses.fields(value):
            if isinstance(getattr(value, f.name), int) and not isinstance(getattr(value, f.name), bool):
                assert f.name in free or f.metadata.get("max") is not None, f"{section.name}.{f.name} has no bound"


def test_the_cli_refuses_n_kc_1e9_before_importing_torch_without_a_traceback(tmp_path):
    """The issue's "fails in under a second": a bad model config is refused before the command's
    module, and so torch, is imported (its import is most of a run's start-up). Checked by what a
    fresh interpreter has imported, not by a clock (timed tests fail on a loaded machine)."""
    import subprocess
    import sys

    p = _toml(tmp_path, "[mushroom_body]\nn_kc = 1e9\n")
    for command in ("reproduce", "ringtest"):
        code = (
            "import sys; from neuroant.cli import main; "
            f"rc = main([{command!r}, '--quick', '--config', {str(p)!r}, '--out', {str(tmp_path / command)!r}]); "
            "print('torch' in sys.modules, rc)"
        )
        r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
        assert r.stdout.split() == ["False", "2"], (r.stdout, r.stderr)
        assert "Traceback" not in r.stderr and "mushroom_body.n_kc = 1000000000.0 must be an integer" in r.stderr
        assert str(p) in r.stderr and not (tmp_path / command).exists()


def test_an_unknown_cue_or_compass_is_refused_before_any_walk(tmp_path, capsys):
    for text, msg in [
        (
            "[learning_vector]\ncues = ['odour', 'pi', 'vison']\n",
            "learning_vector.cues: unknown cue 'vison'; registered: odour, pi, vision",
        ),
        ("[homing]\nvisual_compass = 'rotatonal'\n", "homing.visual_compass: unknown compass 'rotatonal'"),
        ("[learning_vector]\nfitted = ['scale_x']\n", "learning_vector.fitted: 'scale_x' is not a fittable"),
    ]:
        p = _toml(tmp_path, text)
        out = tmp_path / "out"
        assert cli_main(["reproduce", "--quick", "--config", str(p), "--out", str(out), "--no-progress"]) == 2
        err = capsys.readouterr().err
        assert msg in err and "Traceback" not in err and not out.exists()


def test_a_utf8_bom_loads(tmp_path):
    p = tmp_path / "bom.toml"
    p.write_bytes(b"\xef\xbb\xbf[walks]\nn_walks = 3\n")
    model, _ = load_config_file(p)
    assert model.walks.n_walks == 3
    assert ModelConfig.from_file(p).walks.n_walks == 3


@pytest.mark.parametrize("value", ["[" * 3000 + "]" * 3000, "{a = " * 3000 + "1" + "}" * 3000, "[" * 40 + "]" * 40])
def test_a_file_nested_thousands_deep_is_a_named_error(tmp_path, value):
    p = _toml(tmp_path, f"[walks]\nkappa = {value}\n")
    with pytest.raises(ConfigError, match=rf"^{p}: nested too deeply"):
        load_config_file(p)


def test_a_huge_file_or_a_directory_is_refused_before_reading(tmp_path):
    big = tmp_path / "big.toml"
    with open(big, "wb") as f:
        f.truncate((16 << 20) + 1)  # sparse: no disk used
    with pytest.raises(ConfigError, match=r"big.toml: 16,777,217 bytes; a config file may hold at most 16,777,216"):
        load_config_file(big)
    (tmp_path / "d.toml").mkdir()
    with pytest.raises(ConfigError, match=r"d.toml does not exist or is not a regular file"):
        load_config_file(tmp_path / "d.toml")


def test_a_config_round_trips_through_toml(tmp_path):
    cfg = ModelConfig().replace(homing={"compass_view": [18, 5]}, learning_vector={"fitted": ["cap"]})
    p = tmp_path / "c.toml"
    cfg.save(p)
    assert ModelConfig.from_file(p) == cfg


def test_an_integer_beyond_any_float_is_refused_by_its_bound_not_an_overflow():
    from neuroant.config import ConfigError, ModelConfig

    with pytest.raises(ConfigError, match=r"mushroom_body.n_kc = 1000+ must be <= 100000"):
        ModelConfig.from_dict({"mushroom_body": {"n_kc": 10**400}})
