"""skelframe.tools.render and the png exporter: files written, right size, not blank, deterministic.

Every picture (``render_skeleton``, the ``png`` exporter; ``render_field``;
``render_skeletons_compare``) is drawn with Pillow on a numpy z-buffer
(``skelframe.tools.raster``), laid out by ``skelframe.tools.sheet``.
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
    from skelframe.tools.sheet import Sheet, text_width

    mesh = Mesh(icosphere(2)[0] * [1.0, 3.0, 0.3], icosphere(2)[1])
    frames = view_frames(mesh, ("front", "side", "top"), up=[0.1, 1.0, 0.05])
    title = "a figure title much longer than the picture is wide " * 3
    for size in ((400, 300), (900, 400), (1600, 900)):
        sheet = Sheet(frames, mesh.vertices, size, title, ["trunk", "left"])
        lines = sheet.title.split("\n")
        assert all(text_width(sheet.title_font, s) <= size[0] for s in lines)
        spans = []
        for panel, (lo, hi), text in zip(sheet.panels, sheet.slots, sheet.view_texts):
            assert panel.left >= lo and panel.left + panel.width <= hi + 1e-6
            tw = text_width(sheet.view_font, text)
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
    from skelframe.tools.raster import _zbuffer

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
    from skelframe.tools.raster import _zbuffer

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
    from skelframe.tools.raster import _face_cross, _outward_sides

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
    from skelframe.tools.raster import _face_cross, _outward_sides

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
    from skelframe.tools import raster

    mesh = ellipsoid()
    v2, f2 = icosphere(2)
    mesh = Mesh(np.concatenate([mesh.vertices, v2 * 0.8 + [1.5, 0.4, 0.3]]),
                np.concatenate([mesh.faces, f2 + mesh.n_vertices]))   # two overlapping shells
    sk = Skeleton(np.zeros((1, 3)), [-1])
    a = render_skeleton(mesh, sk, tmp_path / "a.png", views=("front", "side", "top")).read_bytes()
    original = raster._outward_sides
    raster._outward_sides = lambda *args: None
    try:
        b = render_skeleton(mesh, sk, tmp_path / "b.png", views=("front", "side", "top")).read_bytes()
    finally:
        raster._outward_sides = original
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
# field and compare pictures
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


def test_field_with_max_faces_below_the_mesh(tmp_path):
    v, f = icosphere(4)          # 5120 faces: all drawn, max_faces is accepted and ignored
    out = render_field(Mesh(v, f), v[:, 0], tmp_path / "f.png", size=(600, 300), max_faces=1000)
    assert_picture(out, (600, 300))


def test_field_colours_follow_the_colour_map(tmp_path):
    """A field that is 0 on one half and 1 on the other: viridis' two ends, shaded."""
    from skelframe.tools.render import _colourmap

    cm = _colourmap("viridis")
    assert np.allclose(cm(np.array([0.0, 1.0])), [rgb("#440154"), rgb("#fde725")])
    assert np.allclose(_colourmap("viridis_r")(np.array([0.0])), [rgb("#fde725")])
    with pytest.raises(ValueError, match="colour map"):
        render_field(ellipsoid(), np.zeros(ellipsoid().n_vertices), tmp_path / "x.png",
                     cmap="no_such_map")
    mesh = ellipsoid()
    values = (mesh.vertices[:, 0] > 0).astype(float)
    img = read_png(render_field(mesh, values, tmp_path / "f.png", views=("side",), size=(800, 400)))
    # the colours on the mesh are the map's ends times a shade in [0.6, 1]
    yellow, purple = rgb("#fde725"), rgb("#440154")
    ratio_y = img / yellow
    ratio_p = img / purple
    is_y = (np.ptp(ratio_y, axis=2) < 0.06) & (ratio_y.min(axis=2) > 0.55)
    is_p = (np.ptp(ratio_p, axis=2) < 0.12) & (ratio_p.min(axis=2) > 0.55) & (img.max(axis=2) < 0.75)
    assert is_y.sum() > 5000 and is_p.sum() > 5000


def test_field_and_compare_do_not_import_matplotlib(tmp_path):
    """In a fresh process: neither matplotlib nor open3d is imported by the pictures."""
    code = """
import sys
import numpy as np
from skelframe.meshio import load_mesh
from skelframe.tools.evaluation import read_skeleton
from skelframe.tools.render import render_field, render_skeletons_compare
mesh = load_mesh(sys.argv[1])
sk = read_skeleton(sys.argv[2])
render_field(mesh, mesh.vertices[:, 1], sys.argv[3] + "/f.png", skeleton=sk, label="y",
             max_faces=100)
render_skeletons_compare(mesh, sk, sk, sys.argv[3] + "/c.png", max_faces=100)
print("matplotlib" in sys.modules, "open3d" in sys.modules)
"""
    res = subprocess.run([sys.executable, "-c", code, str(EXAMPLE_MESH), str(FOX_SKELETON),
                          str(tmp_path)], capture_output=True, text=True, cwd=ROOT, timeout=120,
                         check=False)
    assert res.returncode == 0, res.stderr
    assert res.stdout.split() == ["False", "False"]
    for name in ("f.png", "c.png"):
        assert_picture(tmp_path / name, (1600, 900))


def _chunks(data: bytes) -> list[bytes]:
    """The chunk types of a PNG file, in order."""
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    out, i = [], 8
    while i < len(data):
        n = int.from_bytes(data[i:i + 4], "big")
        out.append(data[i + 4:i + 8])
        i += 12 + n
    return out


def test_pngs_hold_the_pixels_and_nothing_else(fox, tmp_path):
    """Pillow's encoder, no time stamp nor text: the same bytes on every run, for every picture."""
    sk = read_skeleton(FOX_SKELETON)
    kw = {"size": (640, 360)}
    for name, draw in (("p", lambda p: render_skeleton(fox, sk, p, show_names=True, **kw)),
                       ("f", lambda p: render_field(fox, fox.vertices[:, 2], p, label="z", **kw)),
                       ("c", lambda p: render_skeletons_compare(fox, sk, sk, p, **kw))):
        a = draw(tmp_path / f"{name}1.png").read_bytes()
        b = draw(tmp_path / f"{name}2.png").read_bytes()
        assert a == b
        kinds = _chunks(a)
        assert kinds[0] == b"IHDR" and kinds[-1] == b"IEND"
        assert set(kinds[1:-1]) == {b"IDAT"}
        with Image.open(tmp_path / f"{name}1.png") as im:
            assert im.mode == "RGB" and not im.text
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c1.png", "c2.png", "f1.png", "f2.png",
                                                          "p1.png", "p2.png"]


# ---------------------------------------------------------------------------------------
# back to front, titles, colour bar, names
# ---------------------------------------------------------------------------------------
def _front(mesh):
    """The front view of the ellipsoid, head at +X: camera on +X, looking along -X."""
    frame = dict(view_frames(mesh, ("front",), up="y", head=[3.0, 0, 0]))["front"]
    assert np.allclose(frame[2], [-1, 0, 0])
    return frame


def _sheet_of(mesh, sk, frames, size):
    """The layout render_skeleton uses (no title, the legend of the groups present)."""
    from skelframe.tools.render import joint_groups
    from skelframe.tools.sheet import Sheet

    groups = joint_groups(sk)
    return Sheet(frames, np.concatenate([mesh.vertices, sk.joints]), size, None,
                 [g for g in GROUP_COLOURS if g in groups])


def test_the_near_bone_is_drawn_over_the_far_one(tmp_path):
    """Two bones crossing in the picture: at the crossing the near one's colour shows.

    The far bone comes last in the skeleton's order: drawn in index order, it would cover
    the near one. It is also faded, the near one keeps its group's colour.
    """
    mesh = ellipsoid()
    right, up, fwd = _front(mesh)
    near_bone = [-0.6 * right - 0.5 * fwd, 0.6 * right - 0.5 * fwd]   # across, near the camera
    far_bone = [-0.6 * up + 0.5 * fwd, 0.6 * up + 0.5 * fwd]           # upright, behind
    sk = Skeleton(np.array(near_bone + far_bone), [-1, 0, -1, 2],
                  names=("a", "hand_l", "b", "hand_r"))
    frames = view_frames(mesh, ("front",), skeletons=(sk,), up="y", head=[3.0, 0, 0])
    assert np.allclose(frames[0][1], np.stack([right, up, fwd]))
    size = (600, 500)
    img = read_png(render_skeleton(mesh, sk, tmp_path / "p.png", views=("front",), size=size,
                                   up="y", head=[3.0, 0, 0]))
    panel = _sheet_of(mesh, sk, frames, size).panels[0]
    (x, y), = panel.project(np.zeros((1, 3)))                        # where they cross
    x, y = int(round(x)), int(round(y))
    assert near(img[y - 1:y + 2, x - 1:x + 2], GROUP_COLOURS["left"], tol=0.06).all()
    # the far bone, away from the crossing: red, faded towards grey (not the group's red)
    (fx, fy), = panel.project(np.array([0.3 * up + 0.5 * fwd]))
    c = img[int(round(fy)), int(round(fx))]
    assert c[0] - max(c[1], c[2]) > 0.15, "the far bone is not drawn there"
    assert not near(c[None, None], GROUP_COLOURS["right"], tol=0.12).any(), "the far bone is not faded"


def test_the_near_dot_is_drawn_over_the_far_one(tmp_path):
    """Two joints almost in line with the camera: the near one's dot is whole and on top."""
    mesh = ellipsoid()
    right, up, fwd = _front(mesh)
    pts = np.array([0.01 * right - 0.5 * fwd, -0.01 * right + 0.5 * fwd])   # near, far
    sk = Skeleton(pts, [-1, -1], names=("hand_l", "hand_r"))
    size = (600, 500)
    kw = {"views": ("front",), "up": "y", "head": [3.0, 0, 0]}
    img = read_png(render_skeleton(mesh, sk, tmp_path / "p.png", size=size, **kw))
    frames = view_frames(mesh, ("front",), skeletons=(sk,), up="y", head=[3.0, 0, 0])
    (x, y), _ = _sheet_of(mesh, sk, frames, size).panels[0].project(pts)
    x, y = int(round(x)), int(round(y))
    assert near(img[y - 1:y + 2, x - 1:x + 2], GROUP_COLOURS["left"], tol=0.06).all()


def test_draw_order_compares_depths_where_items_overlap():
    """A long bone whose mean depth is far but that passes in front where it crosses."""
    from skelframe.tools.render import _draw_order

    # bone 0: from (0, 0) at depth 0 to (100, 0) at depth 10; bone 1: upright through
    # x = 20, where bone 0 is at depth 2, at depth 4 (its mean, 4, is nearer than 5)
    p = np.array([[0, 0], [100, 0], [20, -10], [20, 10]], float)
    depth = np.array([0.0, 10.0, 4.0, 4.0])
    order = _draw_order(p, depth, np.array([[0, 1], [2, 3]]), 3.0, 4.0).tolist()
    assert sorted(order) == list(range(6))
    assert order.index(1) < order.index(0), "bone 0 is nearer at the crossing: drawn last"
    for bone, ends in ((0, (0, 1)), (1, (2, 3))):       # dots over the ends of their bones
        assert all(order.index(bone) < order.index(2 + j) for j in ends)
    # far apart items: farthest first, whatever the input order
    p2 = np.array([[0, 0], [50, 0], [100, 0]], float)
    assert _draw_order(p2, np.array([1.0, 3.0, 2.0]), np.zeros((0, 2), int), 3, 4).tolist() == [1, 2, 0]
    # a cycle of three bones (each over the next) still gives every item once
    tri = np.array([[0, 0], [60, 0], [50, -10], [20, 40], [30, 40], [10, -10]], float)
    d = np.array([0.0, 2.0, 0.0, 2.0, 0.0, 2.0])
    order = _draw_order(tri, d, np.array([[0, 1], [2, 3], [4, 5]]), 3, 4).tolist()
    assert sorted(order) == list(range(9))


def test_box_pairs_finds_every_overlap():
    """The sweep gives exactly the overlapping pairs that comparing all pairs gives."""
    from skelframe.tools import render

    rng = np.random.default_rng(5)
    lo = rng.random((300, 2)) * 100
    box = np.stack([lo[:, 0], lo[:, 0] + rng.random(300) * 8, lo[:, 1], lo[:, 1] + rng.random(300) * 8], 1)
    box[:20, 0] = 3.0                                   # ties of left sides
    original = render._PAIRS_PER_BLOCK
    render._PAIRS_PER_BLOCK = 64                          # many blocks
    try:
        got = {tuple(sorted(q)) for i, j in render._box_pairs(box) for q in zip(i.tolist(), j.tolist())}
    finally:
        render._PAIRS_PER_BLOCK = original
    want = {(i, j) for i, j in itertools.combinations(range(300), 2)
            if box[i, 0] < box[j, 1] and box[j, 0] < box[i, 1]
            and box[i, 2] < box[j, 3] and box[j, 2] < box[i, 3]}
    assert got == want and len(want) > 100


def _tall_mesh() -> Mesh:
    v, f = icosphere(2)
    return Mesh(v * [1.0, 3.0, 0.3], f)


@pytest.mark.parametrize("kind", ["compare", "field"])
def test_view_titles_of_narrow_views_fit(tmp_path, kind):
    """Three narrow views on a small picture: no title runs off the picture or over another.

    The titles are the sheet's (the preview's); nothing is drawn within 2 pixels of the
    picture's sides, and each title's text lies over its own view's slot.
    """
    from skelframe.tools.sheet import Sheet, text_width

    mesh = _tall_mesh()
    sk = Skeleton(np.array([[0.0, -1.0, 0.0], [0.0, 1.0, 0.0]]), [-1, 0], names=("a", "b"))
    views, size = ("front", "side", "top"), (420, 300)
    kw = {"views": views, "size": size, "up": [0.1, 1.0, 0.05]}
    if kind == "compare":
        out = render_skeletons_compare(mesh, sk, sk, tmp_path / "p.png", **kw)
        bar = None
    else:
        out = render_field(mesh, mesh.vertices[:, 1] * 1000.0, tmp_path / "p.png", skeleton=sk,
                           label="harmonic", **kw)
        bar = (-3000.0, 3000.0, "harmonic")
    img = read_png(out)
    assert (img[:, :2] == 1).all() and (img[:, -2:] == 1).all(), "something touches the edge"
    frames = view_frames(mesh, views, skeletons=(sk,), up=kw["up"])
    sheet = Sheet(frames, mesh.vertices, size, None, ["pred", "truth"] if bar is None else [],
                  colourbar=bar)
    for (lo, hi), text in zip(sheet.slots, sheet.view_texts):
        assert text_width(sheet.view_font, text) <= hi - lo
    # the title band: ink only inside the slots, with a gap at each boundary between them
    band = img[int(sheet.view_title_y):int(sheet.panels[0].top) - 2]
    ink = (band.min(axis=2) < 0.6).any(axis=0)
    for (_, a), (b, _) in itertools.pairwise(sheet.slots):
        assert a == pytest.approx(b)
        assert not ink[int(a) - 1:int(a) + 1].any(), "a title runs over into the next view"


def test_colour_bar_figures_and_caption_are_inside_the_picture(tmp_path):
    """Long tick figures and a caption: all drawn, nothing cut at the picture's edge."""
    mesh = ellipsoid()
    values = mesh.vertices[:, 0] * 41234.5678 - 17.25
    kw = {"views": ("front", "side"), "size": (720, 400)}
    img = read_png(render_field(mesh, values, tmp_path / "a.png", label="harmonic field", **kw))
    assert (img[:, -3:] == 1).all() and (img[:2] == 1).all() and (img[-2:] == 1).all()
    from skelframe.tools.sheet import Sheet

    frames = view_frames(mesh, kw["views"])
    cb = Sheet(frames, mesh.vertices, kw["size"], None, [],
               colourbar=(float(values.min()), float(values.max()), "harmonic field")).colourbar
    assert len(cb.labels) >= 3 and cb.caption == "harmonic field"
    assert cb.caption_x + cb.caption_h <= kw["size"][0] - 3
    # the figures: dark text right of the bar, one run of rows per figure
    x_text = int(np.ceil(cb.x + cb.bar_w + cb.tick_len))
    figures = img[:, x_text:int(cb.caption_x)].max(axis=2) < 0.4
    rows = np.flatnonzero(figures.any(axis=1))
    assert len(np.split(rows, np.flatnonzero(np.diff(rows) > 1) + 1)) == len(cb.labels)
    cols = np.flatnonzero(figures.any(axis=0))
    assert x_text + cols.max() < cb.caption_x, "a figure runs into the caption"
    # the caption: written upwards, beside the figures, inside the picture
    caption = img[:, int(cb.caption_x):].max(axis=2) < 0.4
    ys, xs = np.nonzero(caption)
    assert len(xs) > 80, "the caption is not drawn"
    assert np.ptp(ys) > 5 * np.ptp(xs) and ys.min() >= cb.top - 1 and ys.max() <= cb.bottom + 1


def test_nice_ticks():
    from skelframe.tools.sheet import nice_ticks, tick_labels

    t, step = nice_ticks(0.0, 0.2, 8)
    assert tick_labels(t, step) == ["0.00", "0.05", "0.10", "0.15", "0.20"]
    assert tick_labels(*nice_ticks(-17.0, 123.0, 8)) == ["0", "20", "40", "60", "80", "100", "120"]
    assert tick_labels(*nice_ticks(-0.3, 0.8, 5)) == ["-0.25", "0.00", "0.25", "0.50", "0.75"]
    t, step = nice_ticks(0.0, 1.0, 6)
    assert tick_labels(t, step) == ["0.0", "0.2", "0.4", "0.6", "0.8", "1.0"]
    assert tick_labels(*nice_ticks(-1.0, 1.0, 3)) == ["-1", "0", "1"]
    assert len(nice_ticks(5.0, 5.0, 8)[0]) == 2         # a constant field: its value, twice
    assert tick_labels(*nice_ticks(0.0, 3e7, 4))[1] == "1e+07"


def test_names_do_not_overlap(tmp_path):
    """Fourteen joints in a tight column (a front view's spine): the names placed never
    overlap, stay in their view, and the nearest joints' names come first."""
    from skelframe.tools.render import _layer, _PREVIEW, _name_labels
    from skelframe.tools.sheet import Sheet

    mesh = ellipsoid()
    right, up, fwd = _front(mesh)
    n = 14
    joints = np.array([(i / n - 0.5) * 0.6 * up + 0.002 * i * right + (0.01 * i - 0.1) * fwd
                       for i in range(n)])
    names = tuple(f"joint_{i:02d}" for i in range(n))
    sk = Skeleton(joints, [-1] + list(range(n - 1)), names=names)
    size = (500, 400)
    frames = view_frames(mesh, ("front",), skeletons=(sk,), up="y", head=[3.0, 0, 0])
    sheet = Sheet(frames, np.concatenate([mesh.vertices, joints]), size, None, ["other"])
    labels = _name_labels(sheet, [_layer(sk, ["#43b05c"] * n, _PREVIEW, True)])
    assert 2 <= len(labels) < n, "a crowded column: some names placed, some left out"
    boxes = np.array([b for b, _, _ in labels])
    for a, b in itertools.combinations(boxes, 2):
        assert a[2] <= b[0] or b[2] <= a[0] or a[3] <= b[1] or b[3] <= a[1], "two names overlap"
    (lo, hi), = sheet.slots
    assert (boxes[:, 0] >= lo).all() and (boxes[:, 2] <= hi).all()
    assert "joint_00" in [t for _, _, t in labels]        # the nearest joint keeps its name
    # and the picture has dark text in every box
    img = read_png(render_skeleton(mesh, sk, tmp_path / "p.png", views=("front",), size=size,
                                   show_names=True, up="y", head=[3.0, 0, 0]))
    for x0, y0, x1, y1 in boxes:
        part = img[int(np.ceil(y0)):int(y1), int(np.ceil(x0)):int(x1)]
        assert (part.max(axis=2) < 0.3).any()


def test_place_labels():
    from skelframe.tools.sheet import place_labels

    pts = np.array([[50.0, 50.0], [52.0, 50.0], [200.0, 50.0]])
    sizes = np.array([[40.0, 10.0]] * 3)
    where = place_labels(pts, sizes, 4.0, 2.0, (0, 0, 300, 100))
    assert where[0] == pytest.approx((56.0, 50 - 2.1 - 10)) and where[2] is not None
    assert where[1] is not None and where[1] != where[0]
    # no room at all: left out
    assert place_labels(pts[:1], sizes[:1], 4.0, 2.0, (45, 45, 55, 55)) == [None]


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
    from skelframe.tools.raster import _face_cross, _outward_sides

    v = np.vstack([fox.vertices, fox.vertices[:1] + 1.0])
    f = np.vstack([fox.faces, [[0, 0, len(v) - 1]]])
    m = Mesh(v, f)
    fresh = _outward_sides(v, f, _face_cross(v, f))
    m.edge_counts, m.components                      # what a pipeline run leaves behind
    cached = _outward_sides(v, f, _face_cross(v, f), m.__dict__)
    assert (fresh is None) == (cached is None)
    assert fresh is None or np.array_equal(fresh, cached)
