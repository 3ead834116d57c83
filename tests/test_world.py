"""World container, loaders/savers, rotation and the procedural default world."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.io
import torch

from neuroant.world import World, WorldError, default_world


def _tri(n: int = 4, dtype=torch.float64) -> torch.Tensor:
    """``n`` small vertical triangles well away from each other, z >= 0."""
    g = torch.Generator().manual_seed(0)
    base = torch.rand(n, 3, 3, generator=g, dtype=torch.float64)
    base[:, :, 0] += 10.0 * torch.arange(n, dtype=torch.float64)[:, None]
    return base.to(dtype)


# -- the reference world ----------------------------------------------------------------------


@pytest.fixture(scope="module")
def ref_world(paper_world) -> World:
    return paper_world


def test_from_mat_reference(ref_world, world_mat_path):
    m = scipy.io.loadmat(str(world_mat_path))
    tri = ref_world.triangles
    assert tri.shape == (3222, 3, 3) and tri.dtype == torch.float64
    assert bool((tri[..., 2] >= 0).all())
    assert torch.equal(tri[..., 0], torch.from_numpy(m["X"]))
    assert torch.equal(tri[..., 1], torch.from_numpy(m["Y"]))
    assert torch.equal(tri[..., 2], torch.from_numpy(np.abs(m["Z"])))
    assert World.load(world_mat_path).n_triangles == 3222


def test_reference_statistics(ref_world):
    """The figures the spec and the procedural module's docstring quote."""
    st = ref_world.describe()
    assert (st.n_triangles, st.n_objects, st.n_trees, st.n_bushes, st.n_low) == (3222, 57, 6, 41, 10)
    assert st.distance_m[0] == pytest.approx(12.108, abs=1e-3)
    assert st.distance_m[1] == pytest.approx(45.758, abs=1e-3)
    assert st.tree_height_m == pytest.approx((8.221, 14.025), abs=1e-3)
    lo, hi = ref_world.bounds()
    assert lo.tolist() == pytest.approx([-40.24, -41.19, 0.0], abs=0.01)
    assert hi.tolist() == pytest.approx([44.05, 37.86, 14.02], abs=0.01)


# -- round trips ------------------------------------------------------------------------------


def test_npz_roundtrip_exact(ref_world, tmp_path):
    p = tmp_path / "w.npz"
    ref_world.save(p, meta={"source": "World.mat", "seed": 3})
    back = World.load(p)
    assert torch.equal(back.triangles, ref_world.triangles)
    assert World.read_meta(p) == {"source": "World.mat", "seed": 3}
    with np.load(p, allow_pickle=False) as f:
        assert int(f["format_version"]) == 1 and f["triangles"].dtype == np.float64
    ref_world.save(p)
    assert World.read_meta(p) == {}


def test_npz_roundtrip_of_float32_world(tmp_path):
    w = World(_tri(dtype=torch.float32))
    w.save(tmp_path / "w.npz")
    back = World.load(tmp_path / "w.npz")
    assert back.triangles.dtype == torch.float64
    assert torch.equal(back.triangles, w.triangles.double())


@pytest.mark.parametrize("ext", [".ply", ".stl", ".glb"])
def test_mesh_roundtrip_float32_formats(ref_world, tmp_path, ext):
    """These formats store float32 vertices: the triangles come back rounded to float32, same order."""
    p = tmp_path / f"w{ext}"
    ref_world.save(p)
    back = World.load(p)
    assert back.triangles.shape == (3222, 3, 3)
    assert torch.equal(back.triangles, ref_world.triangles.float().double())


def test_mesh_roundtrip_obj(ref_world, tmp_path):
    p = tmp_path / "w.obj"
    ref_world.save(p)
    back = World.from_mesh(p)
    assert back.triangles.shape == (3222, 3, 3)
    torch.testing.assert_close(back.triangles, ref_world.triangles, rtol=0, atol=1e-15)


def test_mesh_scene_applies_transforms(tmp_path):
    import trimesh

    tri = _tri(2).numpy()
    mesh = trimesh.Trimesh(vertices=tri.reshape(-1, 3), faces=np.arange(6).reshape(2, 3), process=False)
    shift = trimesh.transformations.translation_matrix([1.0, 2.0, 3.0])
    scene = trimesh.Scene()
    scene.add_geometry(mesh, node_name="a")
    scene.add_geometry(mesh, node_name="b", transform=shift)
    p = tmp_path / "scene.glb"
    scene.export(str(p))
    w = World.from_mesh(p)
    assert w.n_triangles == 4
    # glb stores float32 vertices and the node transforms separately.
    want = torch.from_numpy(np.concatenate([tri, tri + [1.0, 2.0, 3.0]]))
    torch.testing.assert_close(w.triangles, want, rtol=0, atol=1e-6)


# -- bad input --------------------------------------------------------------------------------


def _savemat(path, **arrays):
    scipy.io.savemat(str(path), arrays)
    return path


def test_mat_missing_key(tmp_path):
    p = _savemat(tmp_path / "w.mat", X=np.zeros((2, 3)), Y=np.zeros((2, 3)))
    with pytest.raises(WorldError, match=r"missing key 'Z'") as e:
        World.from_mat(p)
    assert str(p) in str(e.value)


def test_mat_wrong_shape(tmp_path):
    p = _savemat(tmp_path / "w.mat", X=np.zeros((5, 2)), Y=np.zeros((5, 3)), Z=np.zeros((5, 3)))
    with pytest.raises(WorldError, match=r"'X' must have shape \(T, 3\), got \(5, 2\)"):
        World.from_mat(p)


def test_mat_mismatched_shapes(tmp_path):
    p = _savemat(tmp_path / "w.mat", X=np.zeros((5, 3)), Y=np.zeros((4, 3)), Z=np.zeros((5, 3)))
    with pytest.raises(WorldError, match=r"same shape.*Y \(4, 3\)"):
        World.from_mat(p)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_mat_non_finite(tmp_path, bad):
    x = np.zeros((6, 3))
    x[3, 1] = bad
    x[5, 0] = bad
    p = _savemat(tmp_path / "w.mat", X=x, Y=np.zeros((6, 3)), Z=np.ones((6, 3)))
    with pytest.raises(WorldError, match=r"2 triangle\(s\) contain NaN or inf.*first: triangle 3") as e:
        World.from_mat(p)
    assert str(p) in str(e.value)


def test_mat_negative_z_is_made_positive(tmp_path):
    z = -np.arange(6.0).reshape(2, 3)
    p = _savemat(tmp_path / "w.mat", X=np.zeros((2, 3)), Y=np.zeros((2, 3)), Z=z)
    assert World.from_mat(p).triangles[..., 2].tolist() == np.abs(z).tolist()


def test_mat_empty(tmp_path):
    p = _savemat(tmp_path / "w.mat", X=np.zeros((0, 3)), Y=np.zeros((0, 3)), Z=np.zeros((0, 3)))
    with pytest.raises(WorldError, match="no triangles"):
        World.from_mat(p)


def test_missing_files(tmp_path):
    for name in ("nope.mat", "nope.npz", "nope.ply", "nope.obj"):
        with pytest.raises(WorldError, match=rf"{name}: no such file"):
            World.load(tmp_path / name)


def test_unknown_extension(tmp_path):
    with pytest.raises(WorldError, match=r"unknown world format '\.txt'"):
        World.load(tmp_path / "w.txt")
    with pytest.raises(WorldError, match=r"cannot save format '\.txt'"):
        World(_tri()).save(tmp_path / "w.txt")


def test_empty_mesh(tmp_path):
    p = tmp_path / "empty.obj"
    p.write_text("# no faces\n")
    with pytest.raises(WorldError, match=r"empty\.obj: the mesh has no triangles"):
        World.from_mesh(p)


def test_mesh_points_only(tmp_path):
    p = tmp_path / "points.obj"
    p.write_text("v 0 0 0\nv 1 0 0\n")
    with pytest.raises(WorldError, match="not a triangle mesh"):
        World.load(p)


def test_mesh_negative_z_is_an_error(tmp_path):
    p = tmp_path / "below.obj"
    p.write_text("v 0 0 0\nv 1 0 0\nv 0 0 -1\nf 1 2 3\n")
    with pytest.raises(WorldError, match=r"below\.obj: 1 triangle\(s\) have a vertex with z < 0"):
        World.load(p)


def test_npz_bad_files(tmp_path):
    p = tmp_path / "w.npz"
    np.savez(p, format_version=np.int64(1))
    with pytest.raises(WorldError, match="missing key 'triangles'"):
        World.load(p)
    np.savez(p, triangles=np.zeros((1, 3, 3)), format_version=np.int64(2))
    with pytest.raises(WorldError, match="format_version must be 1"):
        World.load(p)
    np.savez(p, triangles=np.zeros((2, 3)), format_version=np.int64(1))
    with pytest.raises(WorldError, match=r"shape \(T, 3, 3\), got \(2, 3\)"):
        World.load(p)
    np.savez(p, triangles=np.zeros((1, 3, 3)), format_version=np.int64(1), meta=np.str_("[1]"))
    with pytest.raises(WorldError, match="'meta' must hold a JSON object"):
        World.load(p)
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(WorldError, match="not a readable .npz"):
        World.load(tmp_path / "junk.npz")


def test_save_errors(tmp_path):
    with pytest.raises(WorldError, match="meta can only be stored in .npz"):
        World(_tri()).save(tmp_path / "w.ply", meta={"a": 1})
    with pytest.raises(WorldError, match="not JSON-serialisable"):
        World(_tri()).save(tmp_path / "w.npz", meta={"a": object()})
    with pytest.raises(WorldError, match="empty world cannot be written as a mesh"):
        World.empty().save(tmp_path / "w.ply")


def test_constructor_checks():
    with pytest.raises(WorldError, match="must be a torch.Tensor, got ndarray.*from_numpy"):
        World(np.zeros((1, 3, 3)))
    with pytest.raises(WorldError, match=r"shape \(T, 3, 3\), got \(2, 3, 2\)"):
        World(torch.zeros(2, 3, 2, dtype=torch.float64))
    with pytest.raises(WorldError, match="float32 or float64, got torch.int64"):
        World(torch.zeros(1, 3, 3, dtype=torch.int64))
    with pytest.raises(WorldError, match="no triangles.*World.empty"):
        World(torch.zeros(0, 3, 3))
    t = _tri()
    t[2, 0, 2] = -0.5
    with pytest.raises(WorldError, match=r"1 triangle\(s\) have a vertex with z < 0 \(first: triangle 2\)"):
        World(t)
    t = _tri()
    t[1, 2, 0] = float("nan")
    msg = r"World.triangles: 1 triangle\(s\) contain NaN or inf coordinates \(first: triangle 1\)"
    with pytest.raises(WorldError, match=msg):
        World(t)


def test_empty_world_and_from_numpy():
    e = World.empty()
    assert e.n_triangles == 0 and e.triangles.shape == (0, 3, 3)
    assert e.rotated(1.0).n_triangles == 0 and e.to(torch.float32).triangles.dtype == torch.float32
    assert e.object_count() == 0
    a = _tri().numpy()
    w = World.from_numpy(a)
    assert torch.equal(w.triangles, torch.from_numpy(a))
    a[0, 0, 0] = 99.0  # from_numpy copies
    assert w.triangles[0, 0, 0] != 99.0
    with pytest.raises(WorldError, match="float32 or float64, got int64"):
        World.from_numpy(np.zeros((1, 3, 3), dtype=np.int64))


# -- convenience ------------------------------------------------------------------------------


def test_rotation_quarter_turn():
    t = _tri()
    r = World(t).rotated(math.pi / 2).triangles
    torch.testing.assert_close(r[..., 0], -t[..., 1], rtol=0, atol=1e-12)
    torch.testing.assert_close(r[..., 1], t[..., 0], rtol=0, atol=1e-12)
    assert torch.equal(r[..., 2], t[..., 2])


def test_rotation_composes_and_keeps_dtype():
    w = World(_tri(dtype=torch.float32))
    a = w.rotated(0.3).rotated(0.4)
    assert a.triangles.dtype == torch.float32
    torch.testing.assert_close(a.triangles, w.rotated(0.7).triangles, rtol=0, atol=1e-5)
    torch.testing.assert_close(w.rotated(2 * math.pi).triangles, w.triangles, rtol=0, atol=1e-5)
    with pytest.raises(WorldError, match="angle_rad must be a finite number"):
        w.rotated(float("nan"))


def test_to_bounds_and_objects():
    t = _tri(3)
    w = World(t)
    assert w.to(torch.float32).triangles.dtype == torch.float32
    with pytest.raises(WorldError, match="float32 or torch.float64"):
        w.to(torch.float16)
    lo, hi = w.bounds()
    assert torch.equal(lo, t.reshape(-1, 3).min(0).values) and torch.equal(hi, t.reshape(-1, 3).max(0).values)
    # Triangles 10 m apart are separate objects; moving one next to another merges them.
    assert w.object_labels().tolist() == [0, 1, 2] and w.object_count() == 3
    t2 = t.clone()
    t2[2, :, 0] -= 10.0
    assert World(t2).object_labels().tolist() == [0, 1, 1]


# -- the procedural default world -------------------------------------------------------------


def test_default_world_deterministic():
    a, b = default_world(5), default_world(5)
    assert torch.equal(a.triangles, b.triangles)
    c = default_world(6)
    assert a.triangles.shape != c.triangles.shape or not torch.equal(a.triangles, c.triangles)
    assert torch.equal(default_world().triangles, default_world(0).triangles)
    with pytest.raises(WorldError, match="seed must be a non-negative int"):
        default_world(-1)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_default_world_statistics(seed):
    """The ranges the module docstring states (and the reference's, see test_reference_statistics)."""
    w = default_world(seed)
    assert w.triangles.dtype == torch.float64
    st = w.describe()
    assert 2500 <= st.n_triangles <= 3500
    assert 50 <= st.n_objects <= 60
    assert 5 <= st.n_trees <= 7 and 7 <= st.n_low <= 10
    assert st.n_trees + st.n_bushes + st.n_low == st.n_objects
    assert st.distance_m[0] >= 12.0 and st.distance_m[1] <= 45.0  # nothing within 10 m
    assert st.height_m[0] == 0.0 and st.height_m[1] <= 14.0
    assert 8.0 <= st.tree_height_m[0] and st.tree_height_m[1] <= 14.0
    assert 2.0 <= st.bush_height_m[0] and st.bush_height_m[1] <= 5.0
    assert st.max_azimuth_gap_deg < 20.0
    # Objects are contiguous in file order, and each is one vertical billboard facing the nest.
    lab = w.object_labels()
    assert bool((lab.diff() >= 0).all())
    tri = w.triangles
    normal = torch.linalg.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    normal = normal / normal.norm(dim=1, keepdim=True)
    assert float(normal[:, 2].abs().max()) < 1e-9
    n_obj = int(lab.max()) + 1
    centre = torch.zeros(n_obj, 2, dtype=tri.dtype).index_add_(0, lab, tri.mean(1)[:, :2])
    radial = centre / centre.norm(dim=1, keepdim=True)
    normal = normal[:, :2] * torch.sign((normal[:, :2] * radial[lab]).sum(1, keepdim=True))
    first = torch.from_numpy(np.unique(lab.numpy(), return_index=True)[1])  # a triangle of each object
    # the same plane for every triangle of an object (normals and offsets), ...
    assert float((normal - normal[first][lab]).abs().max()) < 1e-9
    offset = (tri[:, :, :2] * normal[:, None, :]).sum(-1)
    assert float((offset - offset[first][lab][:, :1]).abs().max()) < 1e-9
    # ... facing the nest: the plane normal within 6 deg of the direction to the object's mean
    # triangle centroid (yaw <= 4 deg, plus the centroid's offset from the plane's foot point).
    assert float((normal[first] * radial).sum(1).min()) > math.cos(math.radians(6.0))


def test_default_world_survives_mesh_roundtrip(tmp_path):
    w = default_world(1)
    w.save(tmp_path / "d.ply")
    assert torch.equal(World.load(tmp_path / "d.ply").triangles, w.triangles.float().double())
