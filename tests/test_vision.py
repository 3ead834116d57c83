"""Vision: sky renderer and Zernike encoders vs the reference pipeline's own outputs."""

from __future__ import annotations

import math
from types import SimpleNamespace

import pytest
import torch
from helpers import rel_l1

from neuroant.vision import (
    AmplitudeGrid,
    Eye,
    PanoramaSpec,
    VisionInputError,
    disc_moments,
    reference_moments,
    render_sky,
    wrap_disc,
    zernike_amplitudes,
    zernike_moments,
    zernike_orders,
)
from neuroant.vision.zernike import encode_sky
from neuroant.world import World


@pytest.fixture(scope="module")
def world(paper_world) -> World:
    return paper_world


@pytest.fixture(scope="module")
def ref(reference_views) -> dict:
    return reference_views


@pytest.fixture(scope="module")
def eye(world) -> Eye:
    return Eye(world)


def _wall(x_m: float, half_az_deg: float, top_el_deg: float, eye_z: float = 0.01) -> torch.Tensor:
    """Two triangles forming a vertical wall at x = x_m whose corners sit at relative azimuth
    +-half_az_deg and elevation top_el_deg (bottom corners just below the horizon)."""
    w = abs(x_m) * math.tan(math.radians(half_az_deg))
    top = eye_z + math.hypot(x_m, w) * math.tan(math.radians(top_el_deg))
    a, b, c, d = (x_m, -w, 0.0), (x_m, w, 0.0), (x_m, w, top), (x_m, -w, top)
    return torch.tensor([[a, b, c], [a, c, d]], dtype=torch.float64)


# --- renderer ---------------------------------------------------------------------------


def test_mask_matches_reference_panoramas(world, ref):
    sky = render_sky(world, ref["xy"], ref["heading"], float(ref["z"]))
    assert sky.shape == (160, 105, 360) and sky.dtype == torch.bool
    agree = (sky == (ref["panorama"] == 255)).double().mean((1, 2))
    assert agree.mean() >= 0.999, agree.mean()
    assert agree.min() >= 0.998, agree.min()


def test_wall_analytic_columns_rows_and_heading():
    # Corners at +-5.5 deg azimuth and 20.5 deg elevation: columns 174..185, rows 69..89.
    world = World(_wall(10.0, 5.5, 20.5))
    xy = torch.zeros(2, 2)
    sky = render_sky(world, xy, torch.tensor([0.0, math.radians(30.0)]))
    expected = torch.ones(105, 360, dtype=torch.bool)
    expected[90:] = False
    expected[69:90, 174:186] = False
    assert torch.equal(sky[0], expected)
    # Turning 30 deg left moves the wall 30 columns towards negative relative azimuth.
    assert torch.equal(sky[1], torch.roll(expected, -30, dims=1))


def test_wall_behind_wraps_around():
    sky = render_sky(World(_wall(-10.0, 5.5, 20.5)), torch.zeros(1, 2), torch.zeros(1))[0]
    covered = ~sky[69:90]
    assert covered[:, list(range(354, 360)) + list(range(0, 6))].all()
    assert not covered[:, 6:354].any()
    assert sky[:69].all() and not sky[90:].any()


def test_empty_world_is_sky_above_horizon():
    world = SimpleNamespace(triangles=torch.zeros(0, 3, 3))  # anything with .triangles
    sky = render_sky(world, torch.tensor([[0.0, 0.0], [3.0, -1.0]]), torch.tensor([0.0, 1.0]))
    assert sky[:, :90].all() and not sky[:, 90:].any()
    amp = zernike_amplitudes(world, torch.tensor([[0.0, 0.0], [5.0, 2.0]]))
    spec = PanoramaSpec()
    expected = encode_sky(sky[:1], spec).abs()
    assert torch.allclose(amp, expected.expand(2, -1), rtol=1e-5, atol=1e-7)


def test_batch_equals_one_by_one(world, ref):
    xy, heading = ref["xy"][:5], ref["heading"][:5]
    eye = Eye(world)
    sky = eye.sky(xy, heading)
    amp = eye.amplitudes(xy)
    for i in range(5):
        assert torch.equal(sky[i : i + 1], eye.sky(xy[i : i + 1], heading[i : i + 1]))
        assert torch.allclose(amp[i : i + 1], eye.amplitudes(xy[i : i + 1]), rtol=1e-5, atol=1e-7)


def test_field_of_view_and_resolution_parameters(world, ref):
    xy, heading = ref["xy"][:3], ref["heading"][:3]
    full = render_sky(world, xy, heading)
    half = render_sky(world, xy, heading, az_fov_deg=180.0)
    assert torch.equal(half, full[:, :, 90:270])
    coarse = render_sky(world, xy, heading, deg_per_px=5.0)
    assert coarse.shape == (3, 21, 72)
    # A coarse pixel covers 5 x 5 fine ones; they differ only along edges (Agg's coverage
    # threshold is per pixel).
    pooled = full.view(3, 21, 5, 72, 5).all(4).all(2)
    assert (coarse == pooled).double().mean() > 0.98
    # Analytic: wall corners at +-7.5 deg, 22.5 deg -> 5-degree columns 34..37, rows 13..17.
    sky = render_sky(World(_wall(10.0, 7.5, 22.5)), torch.zeros(1, 2), torch.zeros(1), deg_per_px=5.0)[0]
    expected = torch.ones(21, 72, dtype=torch.bool)
    expected[18:] = False
    expected[13:18, 34:38] = False
    assert torch.equal(sky, expected)


# --- Zernike moments ------------------------------------------------------------------------


def test_reference_pipeline_reproduces_reference_moments(ref):
    sky = ref["panorama"] == 255
    assert torch.equal(wrap_disc(ref["panorama"]), ref["disc"])
    z = reference_moments(sky)
    z_ref = torch.polar(ref["zm_amplitude"], torch.deg2rad(ref["zm_phase_deg"]))
    assert (z.abs() - ref["zm_amplitude"]).abs().max() < 1e-10
    assert (z - z_ref).abs().max() < 1e-10
    assert (disc_moments(ref["disc"] == 255) - z).abs().max() < 1e-12


def test_reference_pipeline_on_rendered_masks(world, ref):
    z = reference_moments(render_sky(world, ref["xy"], ref["heading"]))
    rel = rel_l1(z.abs(), ref["zm_amplitude"])
    assert rel.median() < 0.01 and rel.max() < 0.02, (rel.median(), rel.max())


def test_amplitude_fidelity(world, ref):
    amp = zernike_amplitudes(world, ref["xy"], float(ref["z"]))
    assert amp.shape == (160, 81) and amp.dtype == torch.float32
    rel = rel_l1(amp, ref["zm_amplitude"])
    assert rel.median() <= 0.05, rel.median()
    assert rel.max() <= 0.10, rel.max()


def test_phases_follow_reference_convention(world, ref):
    z = zernike_moments(world, ref["xy"], ref["heading"]).cdouble()
    amp, phase = ref["zm_amplitude"], torch.deg2rad(ref["zm_phase_deg"])
    rel = (z - torch.polar(amp, phase)).abs().sum(1) / amp.sum(1)
    assert rel.median() < 0.08 and rel.max() < 0.12, (rel.median(), rel.max())
    m = zernike_orders()[1]
    strong = (amp > 0.02) & (m[None] > 0)
    dphi = torch.rad2deg(torch.angle(z * torch.exp(-1j * phase))).abs()[strong]
    assert dphi.median() < 6.0 and dphi.quantile(0.95) < 25.0, (dphi.median(), dphi.quantile(0.95))


def test_amplitudes_heading_free_and_phases_rotate(eye):
    xy = torch.tensor([[0.7, -0.4]]).expand(8, 2)
    heading = torch.linspace(0, 2 * math.pi, 9)[:-1] + 0.3
    z = eye.moments(xy, heading)
    amp = z.abs()
    assert torch.allclose(amp, amp[:1].expand_as(amp), rtol=1e-5, atol=1e-8)
    assert torch.allclose(amp[:1], eye.amplitudes(xy[:1]), rtol=1e-5, atol=1e-8)
    m = zernike_orders()[1].to(torch.float32)
    unrotated = z * torch.polar(torch.ones(8, 81), m[None] * heading[:, None])  # Z(h) exp(+i m h)
    assert torch.allclose(unrotated, eye.moments(xy[:1]).expand(8, -1), atol=1e-5)


def test_fast_encoder_is_the_roll_average_of_the_reference():
    # W averaged over all column rolls equals A[r] exp(i m theta_c) (small grid for speed).
    spec = PanoramaSpec(deg_per_px=5.0)
    g = torch.Generator().manual_seed(0)
    sky = torch.rand(2, spec.n_rows, spec.n_circle, generator=g) < 0.6
    c = spec.n_circle
    m = zernike_orders()[1].double()
    rolled = torch.stack([torch.roll(sky, -s, dims=2) for s in range(c)])  # heading s pixels
    z = reference_moments(rolled.view(-1, spec.n_rows, c)).view(c, 2, -1)
    theta = 2 * math.pi * torch.arange(c, dtype=torch.float64) / c
    average = (z * torch.exp(1j * m[None, None] * theta[:, None, None])).mean(0)
    assert torch.allclose(encode_sky(sky, spec).cdouble(), average, atol=2e-6)


# --- input validation -----------------------------------------------------------------------


def test_bad_inputs_raise_naming_the_argument(world):
    ok_xy, ok_h = torch.zeros(2, 2), torch.zeros(2)
    with pytest.raises(VisionInputError, match="xy"):
        render_sky(world, torch.tensor([[0.0, float("nan")], [0.0, 0.0]]), ok_h)
    with pytest.raises(VisionInputError, match="xy"):
        zernike_amplitudes(world, torch.tensor([[float("inf"), 0.0]]))
    with pytest.raises(VisionInputError, match="xy"):
        render_sky(world, torch.zeros(2, 3), ok_h)
    with pytest.raises(VisionInputError, match="heading_rad"):
        render_sky(world, ok_xy, torch.zeros(3))
    with pytest.raises(VisionInputError, match="heading_rad"):
        zernike_moments(world, ok_xy, torch.tensor([0.0, float("nan")]))
    for bad in (0.0, -0.01, float("nan")):
        with pytest.raises(VisionInputError, match="eye_height_m"):
            render_sky(world, ok_xy, ok_h, eye_height_m=bad)
    with pytest.raises(VisionInputError, match="deg_per_px"):
        render_sky(world, ok_xy, ok_h, deg_per_px=0.7)
    with pytest.raises(VisionInputError, match="az_fov_deg"):
        Eye(world, az_fov_deg=180.0).amplitudes(ok_xy)
    with pytest.raises(VisionInputError, match="triangles"):
        render_sky(SimpleNamespace(triangles=torch.zeros(4, 3)), ok_xy, ok_h)


# --- amplitude grid -------------------------------------------------------------------------


def test_grid_error_within_documented_bound(eye):
    g = torch.Generator().manual_seed(3)
    xy = torch.tensor([0.61, -0.37]) + 0.12 * torch.rand(16, 2, generator=g)
    grid = AmplitudeGrid(eye, 0.02)
    rel = rel_l1(grid(xy), eye.amplitudes(xy))
    assert rel.max() <= 0.02, rel.max()
    # At the nodes the grid returns the direct amplitudes; a world + eye height builds the same grid.
    nodes = torch.tensor([[0.62, -0.36], [0.70, -0.30]])
    assert torch.allclose(grid(nodes), eye.amplitudes(nodes), rtol=1e-4, atol=1e-6)
    with pytest.raises(VisionInputError, match="eye_height_m"):
        AmplitudeGrid(eye, 0.02, eye_height_m=0.01)


def test_grid_is_bilinear_and_differentiable(world):
    grid = AmplitudeGrid(world, 0.05, eye_height_m=0.01, tile_nodes=4, max_tiles=2)
    xy = torch.tensor([[1.013, 0.532], [1.041, 0.507]], dtype=torch.float64, requires_grad=True)
    out = grid(xy)
    w = torch.randn(81, generator=torch.Generator().manual_seed(0))
    (out.double() @ w.double()).sum().backward()
    # Within a cell the interpolant is bilinear: central differences match autograd.
    eps = 1e-4
    fd = torch.zeros(2, 2, dtype=torch.float64)
    with torch.no_grad():
        for k in range(2):
            step = torch.zeros(2, 2, dtype=torch.float64)
            step[:, k] = eps
            fd[:, k] = ((grid(xy + step) - grid(xy - step)).double() @ w.double()) / (2 * eps)
    assert torch.allclose(xy.grad, fd, rtol=1e-2, atol=1e-2)
    # Tiny cache: evictions keep results identical.
    far = torch.tensor([[2.5, -1.0]])
    before = grid(far)
    grid(torch.tensor([[-2.0, 2.0]]))
    assert grid.n_tiles <= 2 and torch.equal(grid(far), before)


# --- optional torch.compile path (torch backend only) -------------------------------------------
# Compiling takes ~8 s (warm inductor cache) to ~40-80 s (cold), too slow for this suite:
# compiled vs eager agreement is checked by ``python -m neuroant.bench vision --compile``.


def _failing_compile(*args, **kwargs):
    def run(*a, **k):
        raise RuntimeError("no C++ compiler")

    return run


def test_compile_failure_falls_back_to_eager(monkeypatch):
    world = World(torch.cat([_wall(10.0, 5.5, 20.5), _wall(-3.0, 40.0, 10.0)]))
    xy = torch.tensor([[0.0, 0.0], [0.5, -0.2], [-1.0, 0.3]])
    expected = Eye(world, backend="torch").amplitudes(xy)
    monkeypatch.setattr(torch, "compile", _failing_compile)  # fails at the first call
    eye = Eye(world, compile=True, backend="torch")
    with pytest.warns(RuntimeWarning, match="eager"):
        amp = eye.amplitudes(xy)
    assert torch.equal(amp, expected)
    assert not eye._stages.compiled and torch.equal(eye.amplitudes(xy), expected)  # stays eager

    def raising(*args, **kwargs):
        raise RuntimeError("torch.compile unavailable")

    monkeypatch.setattr(torch, "compile", raising)  # fails at construction
    with pytest.warns(RuntimeWarning, match="eager"):
        eye = Eye(world, compile=True, backend="torch")
    assert torch.equal(eye.amplitudes(xy), expected)
    with pytest.raises(VisionInputError, match="compile"):
        AmplitudeGrid(eye, 0.02, compile=True)
