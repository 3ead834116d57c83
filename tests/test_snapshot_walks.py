"""Snapshot-walks: learning walks steered by the nest-facing snapshot memory, learning as they go."""

from __future__ import annotations

import math

import pytest
import torch
from helpers import pillars_view, same

from neuroant.brain.nest_memory import (
    OpponentMemory,
    SnapshotMemory,
    normalised_familiarity,
)
from neuroant.config import ConfigError, ModelConfig
from neuroant.sim import random as rng
from neuroant.sim.compass import (
    CompassError,
    nest_memories,
    rotational_scan,
    scan_shifts,
)
from neuroant.sim.compass import best_heading as compass_heading
from neuroant.sim.policies import walk_senses
from neuroant.sim.records import STEP_PIROUETTE
from neuroant.sim.snapshot_walks import SharedRenderEye
from neuroant.sim.state import Senses
from neuroant.sim.walks import Brain, resolve_names, run_learning_walks
from neuroant.vision import WorldView
from neuroant.vision.panorama import LowResPanorama


@pytest.fixture(scope="module")
def eye() -> WorldView:
    """Landmarks of different sizes around the nest (:func:`helpers.pillars_view`): every direction looks different."""
    return pillars_view()


def _variant(**walks) -> ModelConfig:
    """Small snapshot-walks: 2 walks, few steps, a small Zernike MB."""
    return ModelConfig().replace(
        mushroom_body={"n_kc": 400},
        walks={
            "n_walks": 2,
            "first_planned_steps": 30,
            "first_scan_interval": 7,
            "visual_compass": "rotational",
            "visual_familiarity": "normalised",
            **walks,
        },
    )


def test_a_stored_view_is_found_again_at_its_heading(eye):
    """One view stored facing 75 deg at a spot: the scan there finds 75 deg, and the place is
    fully familiar (F_V = 1, its image difference 0); elsewhere less so."""
    pan = LowResPanorama(eye.panorama_spec)
    memory = SnapshotMemory.empty(1, pan)
    xy = torch.tensor([[0.4, -0.3]], dtype=torch.float64)
    memory.learn(pan.views(eye.sky(xy, torch.tensor([math.radians(75.0)], dtype=torch.float64))), torch.tensor([True]))
    senses = Senses(compass="rotational", scan_deg=15.0)
    novelty, shifts = rotational_scan(memory, eye, xy, torch.zeros(1, dtype=torch.long), senses)
    theta, aimless = compass_heading(novelty, shifts, pan)
    assert math.degrees(float(theta[0])) == pytest.approx(75.0, abs=1e-9)
    assert not bool(aimless[0])
    # The stored view (pan.views of a render) and the scanned one (scan_blocks, turned by rolls) take
    # two float32 paths whose matmuls round by the CPU's kernels: equal to a few ulps per pixel, so
    # the image difference is 0 within 360 pixels x ~1e-7 (exactly 0 on some CPUs only).
    assert float(novelty.amin()) == pytest.approx(0.0, abs=1e-5)
    assert float(normalised_familiarity(novelty)[0]) == pytest.approx(1.0, abs=1e-5)
    far, _ = rotational_scan(
        memory, eye, torch.tensor([[1.5, 1.0]], dtype=torch.float64), torch.zeros(1, dtype=torch.long), senses
    )
    assert 0.0 <= float(normalised_familiarity(far)[0]) < 1.0


def test_familiarity_normalisation_between_references():
    """(r_novel - r) / (r_novel - r_familiar), clipped; inf (no memory) and flat scans give 0."""
    nov = torch.tensor([[2.0, 4.0, 8.0], [3.0, 3.0, 3.0], [float("inf")] * 3], dtype=torch.float64)
    assert normalised_familiarity(nov).tolist() == [pytest.approx(0.75), 0.0, 0.0]
    assert normalised_familiarity(nov, familiar_ref=1.0, novel_ref=5.0)[0] == pytest.approx(0.75)
    assert normalised_familiarity(nov, novel_ref=1.0)[0] == 0.0  # beyond the novel reference: clipped


def test_a_naive_agent_is_not_oriented(eye):
    """No snapshot yet: every heading equally (un)familiar, so no visual direction and F_V = 0;
    until its first pirouette a naive agent's vision weight is 0 on every step."""
    pan = LowResPanorama(eye.panorama_spec)
    novelty, shifts = rotational_scan(
        SnapshotMemory.empty(2, pan),
        eye,
        torch.tensor([[0.2, 0.1], [1.0, -1.0]], dtype=torch.float64),
        torch.tensor([0, 1]),
        Senses(compass="rotational"),
    )
    _, aimless = compass_heading(novelty, shifts, pan)
    assert bool(aimless.all())
    assert normalised_familiarity(novelty).tolist() == [0.0, 0.0]
    res, _ = run_learning_walks(_variant(n_walks=1), eye, 2, seed=5)
    rec = res.records[0]
    first_p = int((rec.step_kind[1:] == STEP_PIROUETTE).int().argmax(0).min())
    gamma = rec.weights[1 : first_p + 1, :, list(rec.cue_names).index("vision")]
    assert first_p > 0 and bool((gamma == 0).all())
    assert float(rec.weights[first_p + 2 :, :, list(rec.cue_names).index("vision")].max()) > 0  # it learns


def test_the_walks_memory_is_the_homing_tests(eye):
    """Learned along the walks or formed afterwards from the records: the same snapshots."""
    cfg = _variant()
    res, brain = run_learning_walks(cfg, eye, 2, seed=2)
    after = nest_memories(res.records, eye, cfg, res.keys)[-1]
    assert torch.equal(brain.nest.count, after.count) and int(after.count.min()) > 0
    for a in range(2):
        n = int(after.count[a])
        assert torch.equal(brain.nest.views[a, :n], after.views[a, :n])


def test_batch_equals_agents_one_by_one(eye):
    """Each agent's memory, scans and draws are its own: 3 agents together walk as each alone
    (bit for bit: renders, scans and the per-agent memory read do not depend on the batch)."""
    cfg = _variant()
    gen = torch.Generator().manual_seed(11)
    brain = Brain.build(cfg, 3, gen)
    keys = rng.agent_keys(3, gen)
    singles = [(brain.select(torch.tensor([b])), keys[b : b + 1].clone()) for b in range(3)]
    batch, _ = run_learning_walks(cfg, eye, 3, brain=brain, keys=keys)
    for b, (br, k) in enumerate(singles):
        alone, _ = run_learning_walks(cfg, eye, 1, brain=br, keys=k)
        for w, (rb, ra) in enumerate(zip(batch.records, alone.records)):
            n = int(rb.n_steps[b])
            assert n == int(ra.n_steps[0]), (b, w)
            for name in ("xy_m", "heading_rad", "step_kind", "weights", "offset_rad", "r_mbon", "pi_xy_m"):
                assert same(getattr(rb, name)[: n + 1, b], getattr(ra, name)[: n + 1, 0]), (b, w, name)


def test_the_spec_walks_are_unchanged():
    """By default the walks sense as before the variant existed: the probe compass, the spec's
    F_V, no nest memory learned (the quick World.mat baseline's walks.csv is byte-identical too)."""
    cfg = ModelConfig()
    assert walk_senses(cfg) == Senses(probe_distances_m=(0.1,), probe_count=6, probe_relative=False)
    assert cfg.walks.visual_compass == "probe" and cfg.walks.visual_familiarity == "spec"


def test_bad_variant_settings_are_named():
    with pytest.raises(ConfigError, match="walks.visual_familiarity"):
        ModelConfig().replace(walks={"visual_familiarity": "fixed"})
    with pytest.raises(CompassError, match="walks.visual_compass"):
        resolve_names(ModelConfig().replace(walks={"visual_compass": "nope"}))
    with pytest.raises(CompassError, match="visual_familiarity"):
        resolve_names(ModelConfig().replace(walks={"visual_familiarity": "normalised"}))  # the probe offers none


# ---------------------------------------------------------------------------------- opponent memory


def test_an_anti_view_repels(eye):
    """One spot, the nest-facing view (75 deg) stored attractive and its anti-view repulsive: there
    the repulsive memory alone is most familiar facing 255 deg, the opponent signal is exactly
    antisymmetric (c(h + 180) = -c(h)), lowest at 75 deg and highest at the anti-nest heading."""
    pan = LowResPanorama(eye.panorama_spec)
    memory = OpponentMemory(SnapshotMemory.empty(1, pan), SnapshotMemory.empty(1, pan))
    xy = torch.tensor([[0.4, -0.3]], dtype=torch.float64)
    memory.learn(pan.views(eye.sky(xy, torch.tensor([math.radians(75.0)], dtype=torch.float64))), torch.tensor([True]))
    senses, agent = Senses(compass="rotational", scan_deg=15.0), torch.zeros(1, dtype=torch.long)
    rep, _ = rotational_scan(memory.repulsive, eye, xy, agent, senses)
    c, known, shifts = rotational_scan(memory, eye, xy, agent, senses, familiar=True)
    assert int(shifts[rep.argmin()]) == 255
    assert int(shifts[c.argmin()]) == 75 and int(shifts[c.argmax()]) == 255
    # 12 x 15 deg = 180 deg; the tolerance is the float32 expansion |x|^2 + |s|^2 - 2 x.s of the
    # memory's differences (values ~1e-2, float32 eps x |x|^2 ~ 1e-7)
    assert float(c.abs().max()) > 1e-3
    torch.testing.assert_close(torch.roll(c, -12, dims=1), -c, rtol=0, atol=1e-6)
    # the attractive memory's; within the float32 tolerance of the test above (two render paths)
    assert float(normalised_familiarity(known)[0]) == pytest.approx(1.0, abs=1e-5)


def test_opponent_walks_run_and_homing_forms_the_same_memory(eye):
    cfg = _variant(n_walks=1).replace(homing={"compass_opponent": True})
    res, brain = run_learning_walks(cfg, eye, 2, seed=2)
    assert isinstance(brain.nest, OpponentMemory)
    after = nest_memories(res.records, eye, cfg, res.keys)[-1]
    for part in ("attractive", "repulsive"):
        mine, ref = getattr(brain.nest, part), getattr(after, part)
        assert torch.equal(mine.count, ref.count) and int(ref.count.min()) > 0
        assert torch.equal(mine.views[:, : int(ref.count.max())], ref.views[:, : int(ref.count.max())])


def test_the_shared_render_gives_the_eyes_views(eye):
    """One render for the MB and the scan: the amplitudes are the eye's bit for bit; the heading-0
    block rows may put a pixel edge one float32 rounding apart (the allocentric render's azimuths
    are not wrapped through +-pi as a turned view's are), so they differ by at most one fine
    pixel's weight (1 / 10.5 of a coarse row) in a few entries."""
    pan = LowResPanorama(eye.panorama_spec)
    shifts = scan_shifts(pan, 15.0)
    shared = SharedRenderEye.wrap(eye, SnapshotMemory.empty(1, pan), Senses(compass="rotational"))
    assert isinstance(shared, SharedRenderEye)
    xy = torch.rand(64, 2, dtype=torch.float64, generator=torch.Generator().manual_seed(0)) * 6 - 3
    amp, rows = shared.amplitudes(xy), shared.scan_blocks(pan, xy, shifts)
    assert torch.equal(amp, eye.amplitudes(xy))
    diff = (rows - eye.scan_blocks(pan, xy, shifts)).abs()
    assert float(diff.max()) <= 1 / 10.5 + 1e-6 and float((diff > 0).double().mean()) < 1e-3
    rotated = eye.rotated(0.5)  # a rotated world renders the scan itself
    assert SharedRenderEye.wrap(rotated, SnapshotMemory.empty(1, pan), Senses(compass="rotational")) is rotated
