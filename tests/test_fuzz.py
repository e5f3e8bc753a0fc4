"""Property-based tests: whatever mesh or file comes in, a run ends in a skeleton or a clear error.

Deterministic (``derandomize=True``); the whole file takes well under 90 s on two cores.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from conftest import EXAMPLE_MESH, icosphere
from skelframe.outputs import RECORD
from skelframe.artifacts import Mesh
from skelframe.cli import main
from skelframe.errors import SkelframeError
from skelframe.meshio import check_mesh

SETTINGS = dict(derandomize=True, deadline=None, database=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])

# cheap stage settings for junk: a coarse wrap keeps one example well under a second
REPAIRS = [{"name": "none"}, {"name": "clean"}, {"name": "wrap", "resolution": 20, "faces": 1500}]


def check_skeleton_json(path: Path) -> dict:
    doc = json.loads(path.read_text())
    joints = doc["joints"]
    assert joints
    parents = [j["parent"] for j in joints]
    assert parents.count(-1) == 1, parents
    assert all(-1 <= p < i for i, p in enumerate(parents)), parents  # parents before children
    assert all(len(j["position"]) == 3 and all(math.isfinite(x) for x in j["position"]) for j in joints)
    assert len({j["name"] for j in joints}) == len(joints)
    return doc


def run_pipeline(tmp: Path, vertices, faces, head, config):
    """What ``skelframe run`` does in-process; returns the skeleton.json document, or raises."""
    from skelframe.pipeline import Pipeline

    pipe = Pipeline({**config, "export": {"formats": "json"}})
    mesh = Mesh(vertices, faces)
    check_mesh(mesh)
    result = pipe.run(mesh, head)
    files = pipe.export(result, tmp)
    assert [f.name for f in files] == ["skeleton.json"]
    return check_skeleton_json(tmp / "skeleton.json")


def assert_nothing_left(out: Path):
    left = sorted(p.name for p in out.rglob("*")) if out.exists() else []
    assert left == [], left


# -- (a) random small meshes ----------------------------------------------------------------
coord = st.one_of(st.floats(-10, 10, allow_nan=False, width=64),
                  st.sampled_from([0.0, 1.0, -1.0, 1e-300, 1e300, math.nan, math.inf, -math.inf]))


@st.composite
def junk_meshes(draw):
    n = draw(st.integers(1, 24))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    v = rng.normal(size=(n, 3)) * draw(st.sampled_from([1e-9, 1.0, 1e6]))
    if draw(st.booleans()):  # sprinkle specials and duplicates
        for _ in range(draw(st.integers(1, 3))):
            v[draw(st.integers(0, n - 1)), draw(st.integers(0, 2))] = draw(coord)
        if n > 1:
            v[draw(st.integers(0, n - 1))] = v[0]
    m = draw(st.integers(0, 40))
    hi = n + draw(st.sampled_from([0, 0, 0, 2]))      # sometimes indices out of range
    lo = draw(st.sampled_from([0, 0, 0, -2]))
    f = rng.integers(lo, hi, size=(m, 3))
    if m and draw(st.booleans()):
        f[0] = [f[0, 0]] * 3                          # degenerate
        f = np.concatenate([f, f[-1:]])               # duplicate
    head = draw(st.integers(-1, n))
    cfg = {"repair": draw(st.sampled_from(REPAIRS))}
    if draw(st.booleans()):
        k = draw(st.integers(0, 3))
        cfg["endpoints"] = {"name": "manual",
                            "vertices": [draw(st.integers(-1, n)) for _ in range(k)]}
    cfg["template"] = {"name": draw(st.sampled_from(["auto", "none"]))}
    return v, f, head, cfg


@settings(max_examples=150, **SETTINGS)
@given(case=junk_meshes())
def test_random_meshes_end_in_a_skeleton_or_a_clear_error(tmp_path_factory, case):
    v, f, head, cfg = case
    out = tmp_path_factory.mktemp("out")
    try:
        run_pipeline(out, v, f, head, cfg)
    except SkelframeError as exc:
        assert str(exc) and "\n" not in str(exc)
        assert_nothing_left(out)
    except Exception as exc:
        if _known_bug(exc) is None:
            raise
        assert_nothing_left(out)


# Bugs the fuzzer found (now fixed); their cases stay below as regressions
KNOWN_BUGS: dict = {}      # (file, exception type) -> what; empty: every bug found is fixed


def _known_bug(exc):
    import traceback

    files = [Path(fr.filename).name for fr in traceback.extract_tb(exc.__traceback__)]
    for (fname, etype), what in KNOWN_BUGS.items():
        if isinstance(exc, etype) and fname in files:
            return what
    return None


TRI = [[0, 0, 0], [1, 0, 0], [0, 1, 0]]
BOWTIE = [[0, 0, 0], [1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, -1, 0]]
REGRESSIONS = [
    pytest.param(TRI, [[0, 1, 2]], 0, {"repair": {"name": "clean"}, "endpoints": {"name": "manual", "vertices": [3]}},
                 id="A-endpoint-out-of-range-with-repair"),
    pytest.param(TRI, [[0, 1, 2]], 0, {"repair": {"name": "clean"}, "endpoints": {"name": "manual", "vertices": [-1]}},
                 id="A-endpoint-negative-with-repair"),
    pytest.param(np.vstack([icosphere(2)[0], [[0, 0, 0]]]), icosphere(2)[1], 0, {},
                 id="B-closed-sphere-plus-unreferenced-vertex"),
    pytest.param(TRI, [[2, 0, 0]], 0, {"repair": {"name": "none"}},
                 id="B-only-degenerate-faces"),
    pytest.param(BOWTIE, [[0, 1, 2], [0, 3, 4]], 1, {"repair": {"name": "none"}},
                 id="C-bowtie"),
    pytest.param([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 1], [2, 0, 1], [0, 2, 1]],
                 [[0, 1, 0], [6, 4, 5]], 0, {"repair": {"name": "none"}},
                 id="D-head-on-degenerate-face"),
    pytest.param([[0, 0, 0], [1, 0, 0]], [[1, 1, 1], [1, 1, 1], [1, 1, 0]], 0,
                 {"repair": {"name": "none"}, "endpoints": {"name": "manual", "vertices": [1]}},
                 id="E-repeated-degenerate-faces"),
]


@pytest.mark.parametrize("v, f, head, cfg", REGRESSIONS)
def test_fuzz_regressions(tmp_path, v, f, head, cfg):
    try:
        run_pipeline(tmp_path, np.asarray(v, float), np.asarray(f), head, cfg)
    except SkelframeError:
        return
    if cfg.get("endpoints", {}).get("vertices") == [-1]:
        raise AssertionError("endpoint -1 must be refused")


# -- (b) malformed files through the command line -------------------------------------------
FOX_PLY = EXAMPLE_MESH.read_bytes()


def _fox_obj() -> bytes:
    from skelframe.meshio import load_mesh

    m = load_mesh(EXAMPLE_MESH)
    return ("".join(f"v {x!r} {y!r} {z!r}\n" for x, y, z in m.vertices.tolist())
            + "".join(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in m.faces.tolist())).encode()


FOX_OBJ = _fox_obj()


@st.composite
def damaged_files(draw):
    kind = draw(st.sampled_from(["random", "truncate", "flip", "splice"]))
    ext = draw(st.sampled_from([".ply", ".obj", ".stl", ".off", ".glb", ".gltf", ".PLY"]))
    if kind == "random":
        data = draw(st.binary(min_size=0, max_size=400))
        if draw(st.booleans()):  # a plausible magic number first
            data = draw(st.sampled_from([b"ply\n", b"OFF\n", b"solid x\n", b"glTF\x02\0\0\0", b"{", b"v 0 0 0\n"])) + data
        return ext, data
    base = draw(st.sampled_from([(".ply", FOX_PLY), (".obj", FOX_OBJ)]))
    ext, data = base if draw(st.integers(0, 4)) else (ext, base[1])
    if kind == "truncate":
        return ext, data[: draw(st.integers(0, len(data) - 1))]
    buf = bytearray(data)
    if kind == "flip":
        for _ in range(draw(st.integers(1, 8))):
            i = draw(st.integers(0, len(buf) - 1))
            buf[i] ^= 1 << draw(st.integers(0, 7))
        return ext, bytes(buf)
    i = draw(st.integers(0, len(buf) - 1))
    j = draw(st.integers(i, min(len(buf), i + 64)))
    return ext, bytes(buf[:i]) + draw(st.binary(max_size=64)) + bytes(buf[j:])


def test_damaged_files_in_a_child_process():
    """open3d crashes the whole process (SIGSEGV) on some PLY face lists (a face with no index,
    a polygon with an index out of range; ``load_mesh`` now checks them first): run the
    property test in a child so any new crash is reported here instead of killing the session."""
    import os
    import signal
    import subprocess
    import sys

    env = {**os.environ, "SKELFRAME_FUZZ_CHILD": "1"}
    r = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                        f"{__file__}::test_damaged_files_through_the_cli"],
                       capture_output=True, text=True, timeout=300, env=env, cwd=Path(__file__).parent.parent)
    assert r.returncode != -signal.SIGSEGV and "Segmentation fault" not in r.stderr, \
        "the process crashed (SIGSEGV): " + r.stderr[-3000:]
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-2000:]


@pytest.mark.skipif(not __import__("os").environ.get("SKELFRAME_FUZZ_CHILD"),
                    reason="runs in a child process, see test_damaged_files_in_a_child_process")
@settings(max_examples=300, **SETTINGS)
@given(case=damaged_files(), head=st.sampled_from(["0", "148", "5"]))
def test_damaged_files_through_the_cli(tmp_path_factory, capfd, case, head):
    ext, data = case
    d = tmp_path_factory.mktemp("in")
    mesh = d / f"mesh{ext}"
    mesh.write_bytes(data)
    out = d / "out"
    code = main(["run", str(mesh), "--head", head, "-o", str(out), "--export", "json",
                 "--set", "repair.name=clean"])
    o, e = capfd.readouterr()
    assert code in (0, 2), (code, e)
    if code == 0:
        check_skeleton_json(out / "skeleton.json")
        assert sorted(p.name for p in out.iterdir() if p.name != RECORD) == ["skeleton.json"]
    else:
        lines = e.splitlines()
        assert len(lines) == 1 and lines[0].startswith("error: "), e
        assert "internal error" not in e and "Traceback" not in e, e
        assert_nothing_left(out)


# -- (c) valid closed meshes must give a skeleton -------------------------------------------
ICO_V, ICO_F = icosphere(3)


@st.composite
def bumpy_spheres(draw):
    k = draw(st.integers(3, 5))      # the head's bump and at least two limbs
    dirs = np.array([draw(st.tuples(*[st.floats(-1, 1)] * 3)) for _ in range(k)])
    assume(np.all(np.linalg.norm(dirs, axis=1) > 0.3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    assume(k < 2 or np.all((dirs @ dirs.T)[np.triu_indices(k, 1)] < 0.7))   # bumps apart
    heights = [draw(st.floats(1.0, 1.6)) for _ in range(k)]  # limbs; a 0.6 side bump is not found
    r = np.ones(len(ICO_V))
    for dvec, h in zip(dirs, heights):
        r += h * np.exp(-((1 - ICO_V @ dvec) / 0.04) ** 2)
    v = ICO_V * r[:, None] * draw(st.sampled_from([0.01, 1.0, 250.0]))
    tip = int(np.argmax(ICO_V @ dirs[0]))     # the head on the first bump's tip
    return v, tip, k, dirs.round(3).tolist(), [round(h, 3) for h in heights]


# most random direction triples put two bumps too close and are filtered out (cheaply, before
# any mesh is made); hypothesis's filter health check can trip on that depending on the draws
@settings(max_examples=40, **{**SETTINGS, "suppress_health_check":
                              SETTINGS["suppress_health_check"] + [HealthCheck.filter_too_much]})
@given(case=bumpy_spheres())
def test_bumpy_spheres_give_a_skeleton(tmp_path_factory, case):
    v, head, k, dirs, heights = case
    doc = run_pipeline(tmp_path_factory.mktemp("out"), v, ICO_F, head, {"template": {"name": "auto"}})
    parents = [j["parent"] for j in doc["joints"]]
    leaves = set(range(len(parents))) - set(parents)
    assert len(leaves) >= 2, (dirs, heights, parents)
