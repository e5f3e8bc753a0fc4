"""Repair stages: ``clean`` (weld, drop, orient) and ``wrap`` (closed manifold proxy)."""
import numpy as np
import pytest

from _meshes import torus
from conftest import icosphere
from skelframe.artifacts import Mesh
from skelframe.errors import ConfigError, StageError
from skelframe.registry import get_registry
from skelframe.topology import mesh_report
from skelframe_plugins.repair.clean import CleanRepair, orient_faces, weld_vertices
from skelframe_plugins.repair.wrap import WrapRepair, auto_resolution
from skelframe_plugins.lib.voxel import closed_manifold_check, signed_volume


def _sphere(subdiv=3, centre=(0.0, 0.0, 0.0), radius=1.0):
    v, f = icosphere(subdiv)
    return v * radius + np.asarray(centre), f


def _soup(v, f):
    """Every face with its own three vertices, as many exporters write them."""
    return Mesh(v[f].reshape(-1, 3), np.arange(3 * len(f), dtype=np.int64).reshape(-1, 3))


def _is_proxy(mesh):
    """Closed, one component, oriented, edge- and vertex-manifold, outward."""
    rep = mesh_report(mesh)
    assert rep["closed_manifold"] and rep["components"] == 1, rep
    assert closed_manifold_check(mesh.faces, mesh.n_vertices)["ok"]
    assert signed_volume(mesh.vertices, mesh.faces) > 0
    return rep


# -- clean ----------------------------------------------------------------------------------

def test_clean_welds_a_triangle_soup_into_a_closed_manifold():
    v, f = _sphere(2)
    mesh, rep = CleanRepair().run(_soup(v, f))
    assert rep["input"]["components"] == len(f) and not rep["input"]["closed_manifold"]
    assert rep["output"]["closed_manifold"] and rep["output"]["components"] == 1
    assert rep["output"]["genus"] == 0
    assert mesh.n_vertices == len(v) and mesh.n_faces == len(f)
    assert rep["actions"]["welded"] == 3 * len(f) - len(v)
    assert f"welded {3 * len(f) - len(v)} vertices" in rep["summary"]
    # positions are never moved: the output's vertices are input vertices
    assert np.isin(mesh.vertices.view([("", float)] * 3), _soup(v, f).vertices.view([("", float)] * 3)).all()


def test_clean_weld_tolerance_is_relative_to_the_bbox():
    v, f = _sphere(2)
    soup = _soup(v, f)
    jitter = np.random.default_rng(0).normal(scale=1e-9, size=soup.vertices.shape)
    noisy = Mesh(soup.vertices + jitter, soup.faces)
    assert CleanRepair(weld=1e-6).run(noisy)[1]["output"]["closed_manifold"]
    exact, rep = CleanRepair(weld=0.0).run(noisy)
    assert rep["actions"]["welded"] == 0 and not rep["output"]["closed_manifold"]
    assert weld_vertices(soup.vertices, soup.faces, 0.0)[1] == 3 * len(f) - len(v)


def test_clean_drops_degenerate_and_duplicate_faces():
    v, f = _sphere(2)
    bad = np.vstack([f, f[:5], f[5:7, [1, 2, 0]], f[7:8, ::-1], [[0, 0, 1], [3, 4, 3]]])
    mesh, rep = CleanRepair().run(Mesh(v, bad))
    assert rep["actions"]["degenerate_dropped"] == 2
    assert rep["actions"]["duplicates_dropped"] == 8     # any order or winding counts
    assert mesh.n_faces == len(f) and rep["output"]["closed_manifold"]
    assert "dropped 2 degenerate faces" in rep["summary"]


def test_clean_flips_inconsistent_and_inside_out_faces():
    v, f = _sphere(3)
    rng = np.random.default_rng(3)
    flip = rng.random(len(f)) < 0.4
    mixed = f.copy()
    mixed[flip] = mixed[flip][:, ::-1]
    mesh, rep = CleanRepair().run(Mesh(v, mixed))
    assert rep["actions"]["flipped"] == int(flip.sum())
    assert np.array_equal(mesh.faces, f)
    inside_out, rep = CleanRepair().run(Mesh(v, f[:, ::-1]))
    assert rep["actions"]["flipped"] == len(f) and signed_volume(v, inside_out.faces) > 0


def test_clean_orients_patches_separated_by_a_nonmanifold_edge():
    # open3d's orient_triangles gives up here after flipping part of the mesh
    v, f = _sphere(2)
    n = len(v)
    fin_v = np.vstack([v, [[0.0, 0.0, 3.0]]])
    fin_f = np.vstack([f[:, ::-1], [[f[0, 0], f[0, 1], n]]])
    out, flipped, non_orientable = orient_faces(fin_v, fin_f)
    assert non_orientable == 0
    assert signed_volume(fin_v, out[:-1]) > 0 and np.array_equal(out[:-1], f)


def test_clean_keeps_the_largest_component():
    a, fa = _sphere(2, radius=1.0)
    b, fb = _sphere(1, centre=(5, 0, 0), radius=0.5)
    two = Mesh(np.vstack([a, b]), np.vstack([fa, fb + len(a)]))
    mesh, rep = CleanRepair(keep="largest").run(two)
    assert rep["actions"]["components_dropped"] == 1 and rep["output"]["components"] == 1
    assert mesh.n_vertices == len(a) and np.allclose(mesh.vertices, a)
    assert CleanRepair().run(two)[1]["output"]["components"] == 2


def test_clean_with_nothing_to_do_says_so(fox):
    mesh, rep = CleanRepair().run(fox)
    assert rep["summary"].startswith("nothing to clean")
    assert np.array_equal(mesh.faces, fox.faces) and np.array_equal(mesh.vertices, fox.vertices)


def test_clean_all_degenerate_is_a_clear_error():
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0.0]])
    with pytest.raises(StageError, match="no face is left"):
        CleanRepair().run(Mesh(v, np.array([[0, 0, 1], [2, 2, 2]])))


# -- wrap -----------------------------------------------------------------------------------

def test_wrap_of_a_sphere_keeps_its_size():
    v, f = _sphere(4)
    proxy, rep = WrapRepair().run(Mesh(v, f))
    _is_proxy(proxy)
    r = np.linalg.norm(proxy.vertices, axis=1)
    assert abs(r.mean() - 1.0) < 0.003 and r.std() < 0.005
    assert rep["distance"]["max_pct"] < 1.0
    assert rep["resolution"] == auto_resolution(0.02) == 150


def test_wrap_of_two_overlapping_spheres_is_one_component():
    a, fa = _sphere(3)
    b, fb = _sphere(3, centre=(1.2, 0.3, 0.0))
    proxy, rep = WrapRepair(faces=5000).run(Mesh(np.vstack([a, b]), np.vstack([fa, fb + len(a)])))
    assert rep["input"]["components"] == 2
    assert _is_proxy(proxy)["genus"] == 0
    assert rep["output"]["faces"] <= 5000 and rep["decimated"] != "no"
    # the union: nothing of the inner walls survives
    inside_a = np.linalg.norm(proxy.vertices, axis=1) < 0.97
    inside_b = np.linalg.norm(proxy.vertices - [1.2, 0.3, 0.0], axis=1) < 0.97
    assert not np.any(inside_a & inside_b)


def test_wrap_keeps_the_largest_of_separate_parts():
    a, fa = _sphere(3)
    b, fb = _sphere(2, centre=(4, 0, 0), radius=0.5)
    proxy, rep = WrapRepair().run(Mesh(np.vstack([a, b]), np.vstack([fa, fb + len(a)])))
    _is_proxy(proxy)
    assert rep["surface_components"] == 2
    assert proxy.vertices[:, 0].max() < 1.1


def test_wrap_caps_a_hole_and_fills_the_solid():
    v, f = _sphere(4)
    cut = f[~np.all(v[f][:, :, 2] > 0.99, axis=1)]      # a hole ~0.28 wide: 14% of the size
    assert mesh_report(Mesh(v, cut))["boundary_edges"] > 0
    proxy, rep = WrapRepair().run(Mesh(v, cut))
    _is_proxy(proxy)
    assert rep["holes_capped"] == 1
    # a solid ball, not a thin double-walled shell
    assert signed_volume(proxy.vertices, proxy.faces) > 0.95 * 4 / 3 * np.pi
    # without the cap the flood fill gets inside: what is left is no ball
    try:
        leaked, _ = WrapRepair(cap_holes=0.0).run(Mesh(v, cut))
    except StageError:
        return
    assert signed_volume(leaked.vertices, leaked.faces) < 0.5 * 4 / 3 * np.pi


def test_wrap_thickens_an_open_sheet():
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0.0], [1, 1, 0]])
    proxy, rep = WrapRepair(faces=2000).run(Mesh(v, np.array([[0, 1, 2], [1, 3, 2]])))
    _is_proxy(proxy)
    assert np.ptp(proxy.vertices[:, 2]) < 0.05


def test_wrap_keeps_a_real_loop():
    v, f = torus()
    proxy, rep = WrapRepair().run(Mesh(v, f))
    assert _is_proxy(proxy)["genus"] == 1 and "genus 1" in rep["summary"]


def test_wrap_is_deterministic():
    a, fa = _sphere(3)
    b, fb = _sphere(3, centre=(1.2, 0.3, 0.0))
    mesh = Mesh(np.vstack([a, b]), np.vstack([fa, fb + len(a)]))
    p1, r1 = WrapRepair(faces=3000).run(mesh)
    p2, r2 = WrapRepair(faces=3000).run(mesh)
    assert np.array_equal(p1.vertices, p2.vertices) and np.array_equal(p1.faces, p2.faces)
    assert r1 == r2


def test_wrap_of_a_point_is_a_clear_error():
    with pytest.raises(StageError, match="wrap"):
        WrapRepair().run(Mesh(np.ones((3, 3)), np.array([[0, 1, 2]])))
    with pytest.raises(StageError, match="wrap"):
        WrapRepair().run(Mesh(np.zeros((3, 3)), np.zeros((0, 3), dtype=np.int64)))


@pytest.mark.parametrize("params", [{"resolution": 8}, {"resolution": "high"}, {"close": 0.5},
                                    {"faces": 10}, {"smooth": -1}, {"thinnest": 0}, {"cap_holes": 2}])
def test_wrap_rejects_bad_parameters(params):
    with pytest.raises(ConfigError):
        get_registry().create("repair", "wrap", params)


def test_both_repairs_are_registered_and_round_trip():
    reg = get_registry()
    assert {"clean", "wrap"} <= set(reg.names("repair"))
    for name in ("clean", "wrap"):
        stage = reg.create("repair", name)
        assert reg.create("repair", name, stage.get_params()).get_params() == stage.get_params()
    with pytest.raises(ConfigError):
        reg.create("repair", "clean", {"keep": "biggest"})


# -- wrap on the studio meshes of ../shared/data ---------------------------------------------

@pytest.fixture(scope="module")
def wrapped(load_shared):
    cache = {}

    def get(name):
        if name not in cache:
            mesh, _ = load_shared(name)
            cache[name] = (mesh,) + WrapRepair().run(mesh)
        return cache[name]

    return get


@pytest.mark.parametrize("name", ["brainstem", "tosca_gorilla"])
def test_wrap_of_studio_meshes_is_a_usable_proxy(name, wrapped):
    mesh, proxy, rep = wrapped(name)
    assert not rep["input"]["closed_manifold"]
    out = _is_proxy(proxy)
    assert isinstance(out["genus"], int) and out["genus"] >= 0
    assert rep["output"] == out
    assert proxy.n_faces <= 20000
    # within a few % of the original surface, in its own coordinates
    assert rep["distance"]["mean_pct"] < 0.5 and rep["distance"]["max_pct"] < 3.0
    assert np.all(proxy.bbox[0] > mesh.bbox[0] - 0.03 * mesh.scale)
    assert np.all(proxy.bbox[1] < mesh.bbox[1] + 0.03 * mesh.scale)
    assert "closed" in rep["summary"] and f"{rep['input']['components']} part" in rep["summary"]


def test_wrap_of_studio_mesh_is_deterministic(wrapped, load_shared):
    mesh, proxy, rep = wrapped("brainstem")
    again, rep2 = WrapRepair().run(mesh)
    assert np.array_equal(proxy.vertices, again.vertices) and np.array_equal(proxy.faces, again.faces)
