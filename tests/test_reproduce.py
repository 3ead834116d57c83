"""``neuroant reproduce --quick``: every promised file, and resume after an interrupt."""

from __future__ import annotations

import json

import pytest

import neuroant.experiments.reproduce as rp
import neuroant.vision
import neuroant.world
from neuroant.cli import main as cli_main
from neuroant.experiments.config import load_overlay
from neuroant.experiments.runner import ResumeError


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("quick")
    code = cli_main(["reproduce", "--quick", "--out", str(out), "--no-progress"])
    assert code == 0
    return out


def test_quick_writes_every_promised_file(quick_run):
    out = quick_run
    for name in ("metrics.json", "walks.csv", "homing.csv", "report.md", "state.json"):
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    metrics = json.loads((out / "metrics.json").read_text())
    assert set(metrics["presets"]) == {"baseline", "reduced-vision", "empty-world", "asymmetric-odour"}
    assert "panorama_rotation" in metrics and "vision_comparison" in metrics
    figs = metrics["figures"]
    expected = {"baseline_trajectories", "baseline_distance", "baseline_measures", "baseline_mbon",
                "baseline_heatmaps", "baseline_weights_within", "baseline_weights_across",
                "baseline_success_grid", "baseline_success_by_stage", "vision_comparison"}
    assert expected <= set(figs)
    for rel in figs.values():
        p = out / rel
        assert p.is_file() and p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", rel
    report = (out / "report.md").read_text()
    for rel in figs.values():
        if rel.startswith("figures/baseline"):
            assert rel in report
    # one CSV row per agent x walk x preset
    rows = (out / "walks.csv").read_text().strip().splitlines()
    assert len(rows) - 1 == load_overlay("quick").agents * 2 * 4
    assert not list(out.rglob("*.tmp*")), "a temporary file was left behind"


def _counting(monkeypatch, module, name):
    """Count calls of ``module.name`` (still calling it)."""
    real, calls = getattr(module, name), []

    def counted(*a, **k):
        calls.append(a)
        return real(*a, **k)

    monkeypatch.setattr(module, name, counted)
    return calls


def test_resume_after_interrupt_matches_uninterrupted(tmp_path, monkeypatch):
    args = dict(n_agents=2, presets=["baseline"], quick=True, progress=False, seed=5)
    loads = _counting(monkeypatch, neuroant.world, "load_world")
    eyes = _counting(monkeypatch, neuroant.vision, "WorldView")
    full = rp.reproduce(out_dir=tmp_path / "full", **args)
    # walks, homing and heat maps share one world; homing and heat maps share one (grid) eye
    assert len(loads) == 1 and len(eyes) == 2

    def interrupted(*a, **k):
        raise KeyboardInterrupt

    with monkeypatch.context() as m:
        m.setitem(rp.STAGE_FUNCS, "homing", interrupted)
        with pytest.raises(KeyboardInterrupt):
            rp.reproduce(out_dir=tmp_path / "cut", **args)
    state = json.loads((tmp_path / "cut" / "state.json").read_text())
    assert list(state["done"]) == ["walks-baseline"]
    assert not (tmp_path / "cut" / "report.md").exists()
    resumed = rp.reproduce(out_dir=tmp_path / "cut", resume=True, **args)
    for key in ("presets",):
        assert json.dumps(resumed[key], sort_keys=True) == json.dumps(full[key], sort_keys=True)
    assert (tmp_path / "cut" / "walks.csv").read_text() == (tmp_path / "full" / "walks.csv").read_text()
    assert (tmp_path / "cut" / "homing.csv").read_text() == (tmp_path / "full" / "homing.csv").read_text()


def test_resume_refuses_other_settings(tmp_path):
    rp.reproduce(out_dir=tmp_path, n_agents=1, presets=["empty-world"], quick=True, progress=False)
    with pytest.raises(ResumeError, match=r"other settings \(agents: 1 then, 2 now\)"):
        rp.reproduce(out_dir=tmp_path, n_agents=2, presets=["empty-world"], quick=True, progress=False, resume=True)


def test_bad_arguments(tmp_path):
    assert cli_main(["reproduce", "--quick", "--preset", "nope", "--out", str(tmp_path), "--no-progress"]) == 2
    assert cli_main(["reproduce", "--quick", "--world", str(tmp_path / "missing.mat"), "--out", str(tmp_path)]) == 2
