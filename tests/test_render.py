"""skelframe.tools.render and the png exporter: files written, right size, not blank, deterministic.

The preview (``render_skeleton``, the ``png`` exporter) is drawn with Pillow and a numpy
z-buffer; ``render_field`` and ``render_skeletons_compare`` with matplotlib.
"""
from __future__ import annotations

import itertools
import os
import subprocess
import sys

import numpy as np
import pytest
from conftest import EXAMPLE_MESH, ROOT, icosphere
from PIL import Image

from skelframe import Mesh, Skeleton
from skelframe.tools.evaluation import read_skeleton
from skelframe.tools.render import (
    GROUP_COLOURS,
    render_field,
    render_skeleton,
    render_skeletons_compare,
    view_frames,
)

FOX_SKELETON = ROOT / "examples" / "fox" / "fox_artist_skeleton.json"


def read_png(path) -> np.ndarray:
    """(h, w, 3) float in [0, 1]."""
    with Image.open(path) as im:
        return np.asarray(im.convert("RGB"), dtype=float) / 255.0


def assert_picture(path, size):
    img = read_png(path)
    assert img.shape[1] == size[0] and img.shape[0] == size[1]
    assert float(img[..., :3].var()) > 1e-3, "the picture is blank"


def rgb(hex_colour: str) -> np.ndarray:
    return np.array([int(hex_colour[i:i + 2], 16) for i in (1, 3, 5)]) / 255.0


def near(img: np.ndarray, colour: str, tol: float = 0.12) -> np.ndarray:
    """(h, w) bool: pixels within ``tol`` of ``colour`` in every channel."""
    return (np.abs(img - rgb(colour)) <= tol).all(axis=2)


def ellipsoid() -> Mesh:
    """A closed 3 x 1 x 1 ellipsoid along X (1280 faces): +Y up, it faces its long axis."""
    v, f = icosphere(3)
    return Mesh(v * [3.0, 1.0, 1.0], f)


# ---------------------------------------------------------------------------------------
# the preview
# ---------------------------------------------------------------------------------------
def test_preview_of_the_fox(fox, tmp_path):
    sk = read_skeleton(FOX_SKELETON)
    out = render_skeleton(fox, sk, tmp_path / "p.png", size=(1600, 900))
    assert out == tmp_path / "p.png"
    assert_picture(out, (1600, 900))
    assert [p.name for p in tmp_path.iterdir()] == ["p.png"]  # no temporary left behind
    assert (os.stat(out).st_mode & 0o777) == 0o666 & ~_umask()
    with Image.open(out) as im:
        assert im.format == "PNG" and im.mode == "RGB"


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def test_size_names_and_three_views(fox, tmp_path):
    sk = read_skeleton(FOX_SKELETON)
    out = render_skeleton(fox, sk, tmp_path / "p.png", views=("front", "side", "top"),
                          show_names=True, size=(900, 400))
    assert_picture(out, (900, 400))


@pytest.mark.parametrize("size", [(100, 100), (333, 217), (2100, 1900), (4000, 1200)])
def test_any_size_is_exact(fox, tmp_path, size):
    sk = read_skeleton(FOX_SKELETON)
    assert_picture(render_skeleton(fox, sk, tmp_path / "p.png", size=size, title="t"), size)


@pytest.mark.parametrize("size, title, views", [
    ((100, 100), "t", ("front",)), ((100, 100), "t", ("front", "side")),
    ((150, 100), "title", ("front",)), ((200, 200), "x" * 300, ("front", "side")),
    ((100, 100), None, ("front", "side", "top"))])
def test_tiny_pictures_with_long_titles_still_come_out(tmp_path, size, title, views):
    # titles can leave no room for the views: what fits is drawn, nothing raises
    v, f = icosphere(2)
    sk = Skeleton(np.array([[0.0, 0, 0], [0, 0.5, 0]]), [-1, 0], names=("a", "b"))
    out = render_skeleton(Mesh(v, f), sk, tmp_path / "p.png", views=views, size=size, title=title)
    assert_picture(out, size)


def test_the_preview_is_the_same_bit_for_bit(fox, tmp_path):
    sk = read_skeleton(FOX_SKELETON)
    a = render_skeleton(fox, sk, tmp_path / "a.png", show_names=True, title="x").read_bytes()
    b = render_skeleton(fox, sk, tmp_path / "b.png", show_names=True, title="x").read_bytes()
    assert a == b


def test_joints_are_drawn_where_they_project(tmp_path):
    """Side view of a 3 x 1 x 1 ellipsoid: the head (+X end) is on the left of the picture."""
    mesh = ellipsoid()
    head, hand = np.array([2.5, 0.0, 0.0]), np.array([-2.0, 0.5, 0.0])
    sk = Skeleton(np.stack([head, hand]), [-1, -1], names=("head", "hand_l"))   # no bone
    img = read_png(render_skeleton(mesh, sk, tmp_path / "p.png", views=("side",),
                                   size=(800, 400)))
    # the mesh: neutral grey pixels; its rows: the longest run down the middle column
    # (not the texts above and below), its columns: any neutral pixel in those rows
    neutral = (img.max(axis=2) - img.min(axis=2) < 0.06) & (img.mean(axis=2) < 0.97)
    rows = np.flatnonzero(neutral[:, img.shape[1] // 2])
    runs = np.split(rows, np.flatnonzero(np.diff(rows) > 1) + 1)
    body = max(runs, key=len)
    y0, y1 = body.min(), body.max() + 1
    cols = np.flatnonzero(neutral[y0:y1].any(axis=0))
    x0, x1 = cols.min(), cols.max() + 1
    lo, hi = mesh.vertices.min(axis=0), mesh.vertices.max(axis=0)
    assert (x1 - x0) / (y1 - y0) == pytest.approx((hi[0] - lo[0]) / (hi[1] - lo[1]), rel=0.03)

    def centre(mask):
        mask[:y0 - 10] = mask[y1 + 10:] = False      # not the legend
        ys, xs = np.nonzero(mask)
        assert len(xs) > 20, "dot not found"
        return xs.mean(), ys.mean()

    # side view: screen x is -X (head to the left), screen y is +Y
    for colour, p in ((GROUP_COLOURS["trunk"], head), (GROUP_COLOURS["left"], hand)):
        cx, cy = centre(near(img, colour))
        assert cx == pytest.approx(x0 + (x1 - x0) * (hi[0] - p[0]) / (hi[0] - lo[0]), abs=1.5)
        assert cy == pytest.approx(y0 + (y1 - y0) * (hi[1] - p[1]) / (hi[1] - lo[1]), abs=1.5)


def test_names_are_drawn_when_asked(tmp_path):
    mesh = ellipsoid()
    sk = Skeleton(np.array([[2.5, 0.0, 0.0], [-2.0, 0.5, 0.0]]), [-1, 0],
                  names=("head", "hand_l"))
    kw = {"views": ("side",), "size": (800, 400)}
    plain = read_png(render_skeleton(mesh, sk, tmp_path / "a.png", **kw))
    named = read_png(render_skeleton(mesh, sk, tmp_path / "b.png", show_names=True, **kw))
    changed = np.abs(named - plain).max(axis=2) > 0.2
    assert changed.sum() > 50
    # the names sit just right of and above their joints: two clusters, nothing elsewhere
    ys, xs = np.nonzero(changed)
    left = xs < 400
    for part in (left, ~left):
        assert part.sum() > 20
        assert np.ptp(ys[part]) < 20 and np.ptp(xs[part]) < 70
    # dark text on a white halo
    assert (named[changed].mean(axis=1) < 0.3).any() and (named[changed].min(axis=1) > 0.95).any()


def test_titles_are_never_clipped(tmp_path):
    """Narrow views with long titles: titles inside the picture, not over each other."""
    from skelframe.tools.render import _Sheet, _text_width

    mesh = Mesh(icosphere(2)[0] * [1.0, 3.0, 0.3], icosphere(2)[1])
    frames = view_frames(mesh, ("front", "side", "top"), up=[0.1, 1.0, 0.05])
    title = "a figure title much longer than the picture is wide " * 3
    for size in ((400, 300), (900, 400), (1600, 900)):
        sheet = _Sheet(frames, mesh.vertices, size, title, ["trunk", "left"])
        lines = sheet.title.split("\n")
        assert all(_text_width(sheet.title_font, s) <= size[0] for s in lines)
        spans = []
        for panel, (lo, hi), text in zip(sheet.panels, sheet.slots, sheet.view_texts):
            assert panel.left >= lo and panel.left + panel.width <= hi + 1e-6
            tw = _text_width(sheet.view_font, text)
            assert tw <= hi - lo
            spans.append((lo, hi))
        assert all(a[1] <= b[0] + 1e-6 for a, b in itertools.pairwise(spans))
        assert spans[0][0] >= 0 and spans[-1][1] <= size[0]
    out = render_skeleton(mesh, Skeleton(np.zeros((1, 3)), [-1]), tmp_path / "p.png",
                          views=("front", "side", "top"), size=(900, 400), title=title,
                          up=[0.1, 1.0, 0.05])
    img = read_png(out)
    assert (img[:, :2] == 1).all() and (img[:, -2:] == 1).all(), "something touches the edge"


def test_fox_views_face_the_head(fox):
    sk = read_skeleton(FOX_SKELETON)
    frames = dict(view_frames(fox, ("front", "side", "top"), skeletons=(sk,)))
    # fox: +Y up, facing +Z (its head), left side +X
    assert np.allclose(frames["front"][1], [0, 1, 0], atol=1e-4)
    assert np.allclose(frames["front"][2], [0, 0, -1], atol=1e-4)
    assert np.allclose(frames["side"][2], [-1, 0, 0], atol=1e-4)
    for r in frames.values():   # right = forward x up, so (right, up, -forward) is a rotation
        assert np.allclose(np.cross(r[2], r[1]), r[0]) and np.isclose(np.linalg.det(r), -1)


def test_views_follow_an_unnamed_skeleton_on_a_rotated_mesh(fox):
    """Z-up copy of the fox and of its skeleton with names removed: feet still give up."""
    rot = np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]], float)   # y -> z
    mesh = Mesh(fox.vertices @ rot.T, fox.faces)
    sk = read_skeleton(FOX_SKELETON)
    anon = Skeleton(sk.joints @ rot.T, sk.parents)
    frames = dict(view_frames(mesh, ("front",), skeletons=(anon,)))
    assert np.allclose(frames["front"][1], [0, 0, 1], atol=1e-4)


def test_bad_views_and_sizes(fox, tmp_path):
    sk = read_skeleton(FOX_SKELETON)
    with pytest.raises(ValueError, match="views"):
        render_skeleton(fox, sk, tmp_path / "p.png", views=("back",))
    with pytest.raises(ValueError, match="size"):
        render_skeleton(fox, sk, tmp_path / "p.png", size=(10, 10))
    with pytest.raises(ValueError, match="size"):
        render_skeleton(fox, sk, tmp_path / "p.png", size=(640.5, 360))
    bad = Skeleton(np.array([[np.nan, 0.0, 0.0]]), [-1])
    with pytest.raises(ValueError, match="finite"):
        render_skeleton(fox, bad, tmp_path / "p.png")
    assert not list(tmp_path.iterdir())


# ---------------------------------------------------------------------------------------
# the z-buffer
# ---------------------------------------------------------------------------------------
def _brute_force(X, Y, Z, faces, w, h):
    """Reference: for every pixel centre the nearest face containing it (barycentrics)."""
    px, py = np.meshgrid(np.arange(w) + 0.5, np.arange(h) + 0.5)
    px, py = px.ravel(), py.ravel()
    best, win = np.full(h * w, np.inf), np.full(h * w, -1)
    for k, (a, b, c) in enumerate(faces):
        d = (X[b] - X[a]) * (Y[c] - Y[a]) - (X[c] - X[a]) * (Y[b] - Y[a])
        if d == 0:
            continue
        u = ((px - X[a]) * (Y[c] - Y[a]) - (X[c] - X[a]) * (py - Y[a])) / d
        v = ((X[b] - X[a]) * (py - Y[a]) - (px - X[a]) * (Y[b] - Y[a])) / d
        z = Z[a] + u * (Z[b] - Z[a]) + v * (Z[c] - Z[a])
        hit = (u >= 1e-9) & (v >= 1e-9) & (u + v <= 1 - 1e-9) & (z < best)
        best[hit], win[hit] = z[hit], k
    return win, best


def test_zbuffer_finds_the_nearest_face():
    """Random intersecting triangles: every pixel centre well inside a face gets the nearest."""
    from skelframe.tools.render import _zbuffer

    rng = np.random.default_rng(3)
    w, h = 90, 70
    X, Y, Z = rng.random(240) * w, rng.random(240) * h, rng.random(240)
    faces = rng.integers(0, 240, (80, 3))
    win, bits = _zbuffer(X, Y, Z, faces, w, h)
    assert win.shape == (w * h,) and (win < 2 ** bits).all()
    ref, depth = _brute_force(X, Y, Z, faces, w, h)
    inside = ref >= 0            # strictly inside some face: the z-buffer agrees
    assert inside.sum() > 0.5 * w * h
    assert (win[inside] < len(faces)).all()
    assert np.array_equal(win[inside], ref[inside]) or np.allclose(
        _depth_of(win[inside], np.flatnonzero(inside), X, Y, Z, faces, w), depth[inside])


def _depth_of(face_ids, pixels, X, Y, Z, faces, w):
    px, py = pixels % w + 0.5, pixels // w + 0.5
    a, b, c = faces[face_ids].T
    d = (X[b] - X[a]) * (Y[c] - Y[a]) - (X[c] - X[a]) * (Y[b] - Y[a])
    u = ((px - X[a]) * (Y[c] - Y[a]) - (X[c] - X[a]) * (py - Y[a])) / d
    v = ((X[b] - X[a]) * (py - Y[a]) - (px - X[a]) * (Y[b] - Y[a])) / d
    return Z[a] + u * (Z[b] - Z[a]) + v * (Z[c] - Z[a])


@pytest.mark.parametrize("offset", [0.0, 0.25, 0.5])
def test_zbuffer_is_watertight(offset):
    """A grid of triangles whose edges pass through pixel centres: no hole, no spill."""
    from skelframe.tools.render import _zbuffer

    n = 12
    gx, gy = np.meshgrid(np.arange(n + 1) * 3.0 + 1 + offset, np.arange(n + 1) * 2.0 + 1 + offset)
    X, Y = gx.ravel(), gy.ravel()
    idx = np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel()
    faces = np.concatenate([np.stack([a, b, d], 1), np.stack([a, d, c], 1)])
    w, h = int(X.max()) + 2, int(Y.max()) + 2
    win, _ = _zbuffer(X, Y, np.zeros_like(X), faces, w, h)
    covered = (win < len(faces)).reshape(h, w)
    cx, cy = np.meshgrid(np.arange(w) + 0.5, np.arange(h) + 0.5)
    inside = (cx >= X.min()) & (cx < X.max()) & (cy >= Y.min()) & (cy < Y.max())
    assert np.array_equal(covered, inside)


def test_back_faces_are_skipped_only_on_closed_oriented_meshes():
    from skelframe.tools.render import _face_cross, _outward_sides

    v, f = icosphere(2)
    out = _outward_sides(v, f, _face_cross(v, f))
    assert out is not None and len(np.unique(out)) == 1 and out[0] != 0
    # two spheres, the second one inside out: each keeps its own sign
    v2, f2 = np.concatenate([v, v + [3, 0, 0]]), np.concatenate([f, f[:, ::-1] + len(v)])
    out2 = _outward_sides(v2, f2, _face_cross(v2, f2))
    assert (out2[:len(f)] == out[0]).all() and (out2[len(f):] == -out[0]).all()
    # a hole, or one face flipped: not closed and consistently oriented, draw everything
    assert _outward_sides(v, f[1:], _face_cross(v, f[1:])) is None
    flipped = f.copy()
    flipped[0] = flipped[0, ::-1]
    assert _outward_sides(v, flipped, _face_cross(v, flipped)) is None


def test_back_faces_from_what_the_mesh_already_knows():
    """A stage's cached edge counts and components give the same sides as computing them."""
    from skelframe.tools.render import _face_cross, _outward_sides

    v, f = icosphere(2)
    for faces in (np.concatenate([f, f[:, ::-1] + len(v)]), f[1:]):
        verts = np.concatenate([v, v + [3, 0, 0]])
        mesh = Mesh(verts, faces)
        mesh.edge_counts, mesh.components     # noqa: B018 - computed and cached
        cross = _face_cross(verts, faces)
        fresh, known = _outward_sides(verts, faces, cross), _outward_sides(verts, faces, cross, mesh.__dict__)
        assert (fresh is None and known is None) or np.array_equal(fresh, known)


def test_skipping_back_faces_changes_no_pixel(tmp_path):
    """A closed mesh drawn with and without back-face culling: the same picture."""
    from skelframe.tools import render

    mesh = ellipsoid()
    v2, f2 = icosphere(2)
    mesh = Mesh(np.concatenate([mesh.vertices, v2 * 0.8 + [1.5, 0.4, 0.3]]),
                np.concatenate([mesh.faces, f2 + mesh.n_vertices]))   # two overlapping shells
    sk = Skeleton(np.zeros((1, 3)), [-1])
    a = render_skeleton(mesh, sk, tmp_path / "a.png", views=("front", "side", "top")).read_bytes()
    original = render._outward_sides
    render._outward_sides = lambda *args: None
    try:
        b = render_skeleton(mesh, sk, tmp_path / "b.png", views=("front", "side", "top")).read_bytes()
    finally:
        render._outward_sides = original
    assert a == b


def test_raster_mesh():
    from skelframe.tools.render import raster_mesh

    v, f = icosphere(3)
    frame = np.eye(3)[[0, 1, 2]] * [1, 1, 1]
    img = raster_mesh(v, f, frame, (-1.5, 1.5, -1.0, 1.0), 50.0)
    assert img.shape == (100, 150, 4)
    covered = img[..., 3] == 1
    # a unit disc: pi * 50**2 pixels
    assert covered.sum() == pytest.approx(np.pi * 50 ** 2, rel=0.02)
    assert covered[50, 75] and not covered[0, 0]


# ---------------------------------------------------------------------------------------
# matplotlib pictures
# ---------------------------------------------------------------------------------------
def test_field_and_compare(fox, tmp_path):
    sk = read_skeleton(FOX_SKELETON)
    values = fox.vertices[:, 2]
    assert_picture(render_field(fox, values, tmp_path / "f.png", size=(800, 450), skeleton=sk,
                                label="z"), (800, 450))
    moved = Skeleton(sk.joints + [0, 3, 0], sk.parents, names=sk.names)
    assert_picture(render_skeletons_compare(fox, moved, sk, tmp_path / "c.png", size=(800, 450)),
                   (800, 450))
    with pytest.raises(ValueError, match="shape"):
        render_field(fox, values[:-1], tmp_path / "g.png")


def test_field_on_a_decimated_mesh(tmp_path):
    v, f = icosphere(4)          # 5120 faces, decimated to 1000
    out = render_field(Mesh(v, f), v[:, 0], tmp_path / "f.png", size=(600, 300), max_faces=1000)
    assert_picture(out, (600, 300))


# ---------------------------------------------------------------------------------------
# speed and the exporter
# ---------------------------------------------------------------------------------------
@pytest.mark.slow
def test_a_100k_face_mesh_renders(load_shared, tmp_path):
    # speed is measured by benchmarks/bench_process.py, not asserted here
    mesh, row = load_shared("horse")
    sk = Skeleton(mesh.vertices[[row["head"]]], [-1], names=("head",))
    out = render_skeleton(mesh, sk, tmp_path / "h.png")
    assert_picture(out, (1600, 900))


def test_png_exporter(fox, tmp_path):
    from skelframe.errors import ConfigError
    from skelframe.registry import get_registry

    reg = get_registry()
    exp = reg.create("exporter", "png", {"views": "front,side", "width": 640, "height": 360})
    assert type(exp).filename == "preview.png" and type(exp).default
    assert type(exp)(**exp.get_params()).get_params() == exp.get_params()

    class Result:  # the two attributes the exporter reads
        mesh = fox
        skeleton = read_skeleton(FOX_SKELETON)

    exp.write(Result(), tmp_path / "preview.png")
    assert_picture(tmp_path / "preview.png", (640, 360))
    for bad in ({"views": ["back"]}, {"views": []}, {"width": 10}, {"height": "big"},
                {"show_names": "yes"}, {"views": 3}):
        with pytest.raises(ConfigError):
            reg.create("exporter", "png", bad)


CHILD = """
import sys
from skelframe.tools.evaluation import read_skeleton
from skelframe.meshio import load_mesh
from skelframe.registry import get_registry

class Result:
    mesh = load_mesh(sys.argv[1])
    skeleton = read_skeleton(sys.argv[2])

get_registry().create("exporter", "png", {}).write(Result(), sys.argv[3])
print("matplotlib" in sys.modules, "open3d" in sys.modules)
"""


def test_png_exporter_does_not_import_matplotlib(fox, tmp_path):
    """In a fresh process, as `skelframe run` does; same bytes as in this process."""
    out = tmp_path / "child.png"
    res = subprocess.run([sys.executable, "-c", CHILD, str(EXAMPLE_MESH), str(FOX_SKELETON), str(out)],
                         capture_output=True, text=True, cwd=ROOT, timeout=120, check=False)
    assert res.returncode == 0, res.stderr
    assert res.stdout.split() == ["False", "False"]
    sk = read_skeleton(FOX_SKELETON)
    here = render_skeleton(fox, sk, tmp_path / "here.png", title=f"{sk.n_joints} joints, template {sk.template}")
    assert out.read_bytes() == here.read_bytes()


def test_culling_does_not_depend_on_what_the_mesh_has_cached(fox):
    # a face with a repeated vertex: the fresh and the cached paths once disagreed on culling
    from skelframe.tools.render import _face_cross, _outward_sides

    v = np.vstack([fox.vertices, fox.vertices[:1] + 1.0])
    f = np.vstack([fox.faces, [[0, 0, len(v) - 1]]])
    m = Mesh(v, f)
    fresh = _outward_sides(v, f, _face_cross(v, f))
    m.edge_counts, m.components                      # what a pipeline run leaves behind
    cached = _outward_sides(v, f, _face_cross(v, f), m.__dict__)
    assert (fresh is None) == (cached is None)
    assert fresh is None or np.array_equal(fresh, cached)
