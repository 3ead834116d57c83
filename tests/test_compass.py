"""The rotational compass: coarse panoramas, scans by rolling, nest-facing memories, homing on it."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from helpers import pillars_view

from neuroant.brain.nest_memory import NestMemory, SnapshotMemory
from neuroant.config import ModelConfig
from neuroant.sim import random as rng
from neuroant.sim.compass import nest_memories, rotational_compass, scan_shifts
from neuroant.sim.homing import homing_test
from neuroant.sim.records import STEP_LV, STEP_PIROUETTE, SimError, WalkRecord
from neuroant.sim.state import Senses
from neuroant.sim.walks import Brain
from neuroant.vision import VisionInputError, WorldView
from neuroant.vision.panorama import LowResPanorama, resize


@pytest.fixture(scope="module")
def eye() -> WorldView:
    """Landmarks of different sizes around the nest (:func:`helpers.pillars_view`): every direction looks different."""
    return pillars_view()


def test_a_rolled_panorama_is_the_rerendered_one(eye):
    xy = torch.tensor([[0.5, -0.7], [1.2, 2.0]], dtype=torch.float64)
    h0 = torch.tensor([0.3, -2.0], dtype=torch.float64)
    sky0 = eye.sky(xy, h0)
    for d in (1, 15, 90, 359):
        assert torch.equal(torch.roll(sky0, -d, dims=2), eye.sky(xy, h0 + math.radians(d)))


@pytest.mark.parametrize("interpolation", ["area", "linear"])
def test_scan_equals_cv2_resize_of_the_turned_view(eye, interpolation):
    pan = LowResPanorama(eye.panorama_spec, interpolation=interpolation)
    xy = torch.tensor([[0.5, -0.7], [1.2, 2.0]], dtype=torch.float64)
    h0 = torch.tensor([0.3, -2.0], dtype=torch.float64)
    shifts = torch.tensor([0, 5, 15, 210, 359])
    views = pan.scan(eye.sky(xy, h0), shifts)
    assert views.shape == (2, 5, 360)
    for k, d in enumerate(shifts.tolist()):
        sky = eye.sky(xy, h0 + math.radians(d)).numpy()
        ref = np.stack([resize(1.0 - sky[b], 36, 10, interpolation).ravel() for b in range(2)])
        np.testing.assert_allclose(views[:, k].numpy(), ref, atol=1e-6)


@pytest.mark.parametrize(
    "interpolation, step, block", [("area", 15, 5), ("area", 10, 10), ("linear", 10, 2), ("linear", 15, 1)]
)
def test_every_scan_step_has_a_block_width(eye, interpolation, step, block):
    """The block width divides the scan step and the stride; a 10-deg linear scan once failed here."""
    pan = LowResPanorama(eye.panorama_spec, interpolation=interpolation)
    shifts = scan_shifts(pan, step)
    assert pan.block(shifts) == block
    xy = torch.tensor([[0.5, -0.7]], dtype=torch.float64)
    sky = eye.sky(xy, torch.zeros(1, dtype=torch.float64))
    ref = np.stack(
        [resize(1.0 - torch.roll(sky, -d, dims=2)[0].numpy(), 36, 10, interpolation).ravel() for d in shifts.tolist()]
    )
    np.testing.assert_allclose(pan.scan(sky, shifts)[0].numpy(), ref, atol=1e-6)


def test_bad_panoramas_are_refused(eye):
    with pytest.raises(VisionInputError, match="width 7 must divide"):
        LowResPanorama(eye.panorama_spec, width=7)
    with pytest.raises(VisionInputError, match="interpolation"):
        LowResPanorama(eye.panorama_spec, interpolation="cubic")
    with pytest.raises(SimError, match="scan step"):
        scan_shifts(LowResPanorama(eye.panorama_spec), 7.5)


def _memories(eye, kind: str, n_agents: int = 1):
    pan = LowResPanorama(eye.panorama_spec)
    if kind == "snapshots":
        return SnapshotMemory.empty(n_agents, pan)
    return NestMemory.wired(list(range(n_agents)), NestMemory.mb_config(360, 40000, 0.015, 0.04), pan)


@pytest.mark.parametrize("kind", ["snapshots", "mushroom_body"])
def test_the_compass_picks_the_stored_views_heading(eye, kind):
    """Analytic: one view stored at a pose; scanned from the same place, that heading is the most familiar."""
    memory = _memories(eye, kind)
    xy = torch.tensor([[1.5, -0.5]], dtype=torch.float64)
    for stored_deg in (45.0, 210.0):
        m = memory.clone()
        m.learn(
            m.panorama.views(eye.sky(xy, torch.tensor([math.radians(stored_deg)], dtype=torch.float64))),
            torch.ones(1, dtype=torch.bool),
        )
        theta, aimless = rotational_compass(m, eye, xy, torch.zeros(1, dtype=torch.long), Senses(compass="rotational"))
        assert not bool(aimless[0])
        assert math.isclose(math.degrees(float(theta[0])) % 360, stored_deg, abs_tol=1e-9)


@pytest.mark.parametrize("kind", ["snapshots", "mushroom_body"])
def test_a_naive_memory_points_nowhere(eye, kind):
    memory = _memories(eye, kind, 2)
    xy = torch.tensor([[1.0, 0.0], [0.0, -2.0], [3.0, 3.0]], dtype=torch.float64)
    _, aimless = rotational_compass(memory, eye, xy, torch.tensor([0, 1, 1]), Senses(compass="rotational"))
    assert bool(aimless.all())


def test_mushroom_body_memory_reads_as_the_mushroom_body(eye):
    """The gathered read-out equals the MB's own (dense) evaluation."""
    m = _memories(eye, "mushroom_body", 2)
    g = torch.Generator().manual_seed(0)
    m.learn(torch.rand(2, 360, generator=g), torch.tensor([True, False]))
    views = torch.rand(5, 3, 360, generator=g) * (torch.rand(5, 3, 360, generator=g) > 0.5)
    agent = torch.tensor([0, 1, 0, 1, 1])
    got = m.novelty(views, agent)
    ref = torch.stack([m.mb.novelty(views[i][None].expand(2, -1, -1).contiguous())[agent[i]] for i in range(5)])
    torch.testing.assert_close(got, ref.double(), rtol=1e-6, atol=1e-3)


def _walk_record(xy: torch.Tensor, pirouette: torch.Tensor) -> WalkRecord:
    """A record with poses ``xy (T, A, 2)`` and pirouettes at steps ``pirouette (T - 1, A)``; PI exact."""
    T, A = xy.shape[:2]
    kind = torch.full((T, A), STEP_LV, dtype=torch.int8)
    kind[1:][pirouette] = STEP_PIROUETTE
    z = torch.zeros(T, A, dtype=torch.float64)
    return WalkRecord(
        xy_m=xy,
        heading_rad=z,
        step_kind=kind,
        active=torch.ones(T, A, dtype=torch.bool),
        weights=torch.zeros(T, A, 3, dtype=torch.float64),
        offset_rad=z,
        offset_v_rad=z,
        r_mbon=z,
        pi_xy_m=-xy,
        n_steps=torch.full((A,), T - 1),
        n_scans=pirouette.sum(0),
        planned_steps=torch.full((A,), T - 1),
        success=torch.ones(A, dtype=torch.bool),
        cue_names=("odour", "pi", "vision"),
    )


def _ring_walk(A: int, radii) -> WalkRecord:
    ang = torch.linspace(0, 2 * math.pi, 13, dtype=torch.float64)[:-1]
    pts = torch.cat([torch.stack([r * torch.cos(ang), r * torch.sin(ang)], 1) for r in radii])
    xy = pts[:, None, :].expand(-1, A, -1).contiguous()
    return _walk_record(xy, torch.ones(xy.shape[0] - 1, A, dtype=torch.bool))


def _zernike_mb(cfg, eye, walk: WalkRecord):
    """The walk's Zernike MB: it learned the views of the pirouettes (vision's weight reads its familiarity)."""
    mb = Brain.build(cfg, walk.xy_m.shape[1], torch.Generator().manual_seed(0)).mb
    for t in range(walk.xy_m.shape[0] - 1):
        learn = walk.step_kind[t + 1] == STEP_PIROUETTE
        mb.learn(eye.amplitudes(walk.xy_m[t]).to(mb.w_kc2mbon.dtype), learn)
    return mb


def _homing_config(**homing) -> ModelConfig:
    return ModelConfig().replace(
        homing={
            "distances_m": [1.5, 2.5],
            "directions_deg": [0, 90, 200, 300],
            "max_steps": 70,
            "kappa": 30.0,
            **homing,
        },
        lateral_horn={"sigma_m": 0.05},  # no useful odour at 1.5 m: vision must do it
    )


def test_learned_agents_home_naive_ones_do_not(eye):
    """Nest-facing snapshots on rings of 0.3-2 m bring agents home from 1.5-2.5 m; a naive agent,
    whose compass points nowhere, keeps its release heading and does no better than chance."""
    cfg = _homing_config()
    keys = rng.agent_keys(2, torch.Generator().manual_seed(1))
    walks = [
        _walk_record(torch.zeros(3, 2, 2, dtype=torch.float64), torch.zeros(2, 2, dtype=torch.bool)),
        _ring_walk(2, [0.3, 0.8, 1.4, 2.0]),
    ]
    mbs = [_zernike_mb(cfg, eye, w) for w in walks]
    res = homing_test(mbs, eye, cfg, keys, walk_records=walks)
    naive, learned = res.success[:, 0].double().mean(), res.success[:, 1].double().mean()
    assert float(learned) >= 0.75, learned
    # a straight walk from 1.5-2.5 m passes within 0.25 m of the nest only if its heading is within
    # ~6-10 deg of home: with uniform release headings that is ~5%, and 16 releases make 0-2 successes likely
    assert float(naive) <= 0.2, naive


def test_homing_batch_equals_agents_one_by_one(eye):
    """Every walker (agent x release) reads only its own agent's memory: the batch of two agents'
    releases gives each agent what it gets alone, bit for bit (walker keys are per agent and release)."""
    cfg = _homing_config(max_steps=25)
    keys = rng.agent_keys(2, torch.Generator().manual_seed(3))
    walks = [_ring_walk(2, [0.5, 1.5])]
    mbs = [_zernike_mb(cfg, eye, walks[0])]
    whole = homing_test(mbs, eye, cfg, keys, walk_records=walks)
    for a in range(2):
        pick = torch.tensor([a])
        alone_walk = [
            WalkRecord.from_dict(
                {
                    k: (v[:, a : a + 1] if k in _TIME_FIRST else v[a : a + 1]) if isinstance(v, torch.Tensor) else v
                    for k, v in walks[0].to_dict().items()
                }
            )
        ]
        one = homing_test([mbs[0].select(pick)], eye, cfg, keys[a : a + 1], walk_records=alone_walk)
        assert torch.equal(one.success[0], whole.success[a])
        assert torch.equal(one.steps[0], whole.steps[a])
        T = one.xy_m.shape[0]
        assert torch.equal(one.xy_m[:, 0], whole.xy_m[:T, a])


_TIME_FIRST = (
    "xy_m",
    "heading_rad",
    "step_kind",
    "active",
    "weights",
    "offset_rad",
    "offset_v_rad",
    "r_mbon",
    "pi_xy_m",
)


def test_the_rotational_compass_needs_the_walks(eye):
    cfg = _homing_config()
    mbs = [Brain.build(cfg, 1, torch.Generator().manual_seed(0)).mb]
    with pytest.raises(SimError, match="walk_records"):
        homing_test(mbs, eye, cfg, rng.agent_keys(1, torch.Generator().manual_seed(1)))


def test_memories_learn_each_pirouette_facing_the_nest(eye):
    cfg = _homing_config()
    walk = _ring_walk(1, [1.0])
    mems = nest_memories([walk, walk], eye, cfg, torch.tensor([7]))
    assert [int(m.count[0]) for m in mems] == [11, 22]  # 12 poses, the last one has no step
    pan = mems[0].panorama
    xy = walk.xy_m[0, 0][None]
    facing = pan.views(eye.sky(xy, torch.atan2(-xy[:, 1], -xy[:, 0])))
    torch.testing.assert_close(mems[0].views[0, 0], facing[0])


def test_a_rotated_world_shows_the_turned_view(eye):
    """The world rotated about the nest by 90 deg, seen from the rotated pose, is the original view."""
    rot = eye.rotated(math.pi / 2)
    xy = torch.tensor([[1.5, -0.5], [0.2, 2.0]], dtype=torch.float64)
    turned = torch.stack([-xy[:, 1], xy[:, 0]], dim=1)
    h = torch.tensor([0.4, -1.0], dtype=torch.float64)
    assert torch.equal(rot.sky(turned, h + math.pi / 2), eye.sky(xy, h))
    pan = LowResPanorama(eye.panorama_spec)
    exact = rot.rotated(0.0)
    torch.testing.assert_close(exact.scan(pan, turned, torch.tensor([90])), eye.scan(pan, xy, torch.tensor([0])))


def test_one_grid_holds_the_amplitudes_and_the_compass_views(eye):
    """The homing test's grid renders each node once for both readers: its amplitude columns are an
    amplitude grid's bit for bit, its block columns the block rows of the same (allocentric) render,
    and a grid lookup between nodes is the bilinear mix of the nodes."""
    from neuroant.vision import AmplitudeGrid
    from neuroant.vision.panorama import compass_grid

    pan = LowResPanorama(eye.panorama_spec, 36, 10, "area")
    g = pan.block(scan_shifts(pan, 15.0))
    vision = eye._vision
    joint = compass_grid(vision, pan, g, 0.1, 64)
    gen = torch.Generator().manual_seed(3)
    xy = (torch.rand(70, 2, generator=gen, dtype=torch.float64) - 0.5) * 3
    K = vision.n_coefficients
    assert torch.equal(joint(xy, features=slice(0, K)), AmplitudeGrid(vision, spacing_m=0.1)(xy))
    nodes = torch.tensor([[0.3, -0.5], [1.0, 0.2]], dtype=torch.float64)  # on grid nodes
    blocks = pan.block_rows(vision, nodes, None, g).flatten(1)
    assert torch.equal(joint(nodes, features=slice(K, None)), blocks)
    gridded = WorldView(eye.world, 0.01, 0.1)
    before = gridded.amplitudes(xy)
    gridded.scan(pan, xy, scan_shifts(pan, 15.0))
    assert torch.equal(gridded.amplitudes(xy), before)  # now read from the compass's grid
