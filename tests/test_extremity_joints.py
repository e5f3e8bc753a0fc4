"""Extremity joints at the centre of the limb's end cap, not on the tip vertex."""
import numpy as np
import pytest

from skelframe.artifacts import Mesh
from skelframe_plugins.lib.contours import cap_level


def _revolution(profile, n=48):
    """A closed surface of revolution about z: ``profile`` is (k, 2) of (radius, z) from the top
    pole (radius 0) to the bottom pole (radius 0)."""
    profile = np.asarray(profile, float)
    a = 2 * np.pi * np.arange(n) / n
    rings = profile[1:-1]
    V = [[0, 0, profile[0, 1]]]
    for r, z in rings:
        V += [[r * np.cos(t), r * np.sin(t), z] for t in a]
    V.append([0, 0, profile[-1, 1]])
    V = np.array(V)
    F = []
    k = len(rings)
    ring = lambda i, j: 1 + i * n + (j % n)
    for j in range(n):
        F.append([0, ring(0, j), ring(0, j + 1)])
    for i in range(k - 1):
        for j in range(n):
            F += [[ring(i, j), ring(i + 1, j), ring(i + 1, j + 1)], [ring(i, j), ring(i + 1, j + 1), ring(i, j + 1)]]
    last = len(V) - 1
    for j in range(n):
        F.append([ring(k - 1, j + 1), ring(k - 1, j), last])
    return Mesh(V, np.array(F, dtype=np.int64))


def _cap(mesh):
    values = mesh.vertices[:, 2].copy()
    fv = values[mesh.faces]
    arc = {"tris": np.arange(len(mesh.faces)), "span": np.stack([fv.min(1), fv.max(1)], axis=1)}
    return cap_level(mesh, values, arc, mesh.vertices[0], values[0], values.min())


def test_capsule_cap_centre_is_the_hemisphere_centre():
    r, h = 1.0, 6.0
    th = np.linspace(0, np.pi / 2, 25)
    top = np.stack([r * np.sin(th), h + r * np.cos(th)], axis=1)
    body = np.stack([np.full(12, r), np.linspace(h, 0, 14)[1:-1]], axis=1)
    bottom = np.stack([r * np.cos(th), -r * np.sin(th)], axis=1)
    m = _revolution(np.concatenate([top, body, bottom]))
    t, c = _cap(m)
    # one radius in from the tip: the centre of the hemisphere, on the axis
    assert np.linalg.norm(c - [0, 0, h]) < 0.03 * r
    assert abs(t - h) < 0.03 * r


def test_flat_end_is_one_radius_in():
    r, h = 1.0, 6.0
    disc = np.stack([np.linspace(0, r, 10), np.full(10, h)], axis=1)
    body = np.stack([np.full(20, r), np.linspace(h, 0, 22)[1:-1]], axis=1)
    bottom = np.stack([np.linspace(r, 0, 10), np.zeros(10)], axis=1)
    m = _revolution(np.concatenate([disc, body, bottom]))
    t, c = _cap(m)
    assert np.linalg.norm(c[:2]) < 1e-9
    assert abs(c[2] - (h - r)) < 0.05 * r


def test_pointed_tip_has_no_cap():
    # a cone of half-angle 20 degrees: every contour is farther from the tip than it is wide
    z = np.linspace(5, 0, 30)
    cone = np.stack([(5 - z) * np.tan(np.radians(20)), z], axis=1)
    bottom = np.stack([np.linspace(cone[-1, 0], 0, 8)[1:], np.zeros(7)], axis=1)
    m = _revolution(np.concatenate([cone, bottom]))
    assert _cap(m) is None


@pytest.mark.parametrize("name", ["fox", "godot_mannequiny"])
def test_extremity_joints_sit_inside_their_limb(load_shared, name):
    """Each leaf of the raw skeleton belongs to one endpoint, and sits no farther from it than
    a limb is thick (not on the surface unless the tip is pointed)."""
    from skelframe.pipeline import Pipeline

    mesh, row = load_shared(name)
    res = Pipeline({"template": {"name": "none"}, "export": {"formats": ["json"]}}).run(mesh, row["head"])
    sk, work = res.skeleton, res.work_mesh
    roles = sk.info["roles"]
    moved = 0
    for i in sk.leaves:
        v = roles[i]["vertex"]
        assert v in set(int(x) for x in res.endpoints.all_vertices)
        d = np.linalg.norm(sk.joints[i] - work.vertices[v]) / work.scale
        assert d < 0.1
        moved += d > 0
    assert moved >= 1
    again = Pipeline({"template": {"name": "none"}, "export": {"formats": ["json"]}}).run(mesh, row["head"])
    assert np.array_equal(again.skeleton.joints, sk.joints)
