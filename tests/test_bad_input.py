"""Bad input through the real command line: exit 2, one line ``error: ...``, nothing left behind."""
from __future__ import annotations

import os
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from conftest import EXAMPLE_MESH, ROOT
from skelframe.outputs import RECORD
from skelframe.cli import main

FOX = str(EXAMPLE_MESH)
TET_V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], "<f4")
TET_F = [(0, 2, 1), (0, 1, 3), (0, 3, 2), (1, 2, 3)]


def _ply(v, faces, nv=None):
    v = np.asarray(v, "<f4")
    hdr = (f"ply\nformat binary_little_endian 1.0\nelement vertex {len(v) if nv is None else nv}\n"
           "property float x\nproperty float y\nproperty float z\n"
           f"element face {len(faces)}\nproperty list uchar int vertex_indices\nend_header\n").encode()
    return hdr + v.tobytes() + b"".join(struct.pack("<B3i", 3, *t) for t in faces)


def _mesh_file(tmp: Path, kind: str) -> str:
    """Write the bad mesh ``kind`` into ``tmp`` and return its path."""
    p = tmp / "in" / "m.ply"
    p.parent.mkdir(exist_ok=True)
    if kind == "missing":
        return str(tmp / "in" / "missing.ply")
    if kind == "fifo":
        os.mkfifo(p)
    elif kind == "broken-symlink":
        p.symlink_to(tmp / "gone.ply")
    elif kind == "directory":
        p.mkdir()
    elif kind == "unknown-extension":
        p = p.with_suffix(".xyz")
        p.write_bytes(EXAMPLE_MESH.read_bytes())
    elif kind == "not-a-mesh":
        p.write_text("this is not a mesh\n")
    elif kind == "random-bytes-stl":
        p = p.with_suffix(".stl")
        p.write_bytes(bytes(np.random.default_rng(1).integers(0, 256, 333, dtype=np.uint8)))
    elif kind == "empty":
        p.write_bytes(b"")
    elif kind == "no-faces":
        p.write_bytes(_ply(TET_V, []))
    elif kind == "one-point":
        p.write_bytes(_ply(np.zeros_like(TET_V), TET_F))
    elif kind == "nan":
        v = TET_V.copy()
        v[1, 2] = np.nan
        p.write_bytes(_ply(v, TET_F))
    elif kind == "inf":
        v = TET_V.copy()
        v[3, 0] = np.inf
        p.write_bytes(_ply(v, TET_F))
    elif kind == "index-out-of-range":
        p.write_bytes(_ply(TET_V, TET_F[:3] + [(1, 2, 7)]))
    elif kind == "truncated":
        data = EXAMPLE_MESH.read_bytes()
        p.write_bytes(data[: len(data) * 2 // 3])
    elif kind == "huge-count":
        p.write_bytes(_ply(TET_V, TET_F, nv=2_000_000_000))
    elif kind == "obj-quad-garbage":
        p = p.with_suffix(".obj")
        p.write_text("v 0 0 0\nv 1 0 0\nv 1 1 0\nf 1 2 x\n")
    else:
        raise AssertionError(kind)
    return str(p)


def assert_clean_failure(code, out, err, outdir: Path, words=""):
    assert code == 2, (out, err)
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("error: "), err
    assert "Traceback" not in err and "internal error" not in err, err
    assert words in lines[0], lines[0]
    left = sorted(p.name for p in outdir.rglob("*")) if outdir.is_dir() else []
    assert left == [], f"left behind in {outdir}: {left}"
    # the output folder is made only once the outputs are ready: not even an empty one
    assert not outdir.exists(), f"{outdir} was created"


def run_main(capfd, argv):
    code = main([str(a) for a in argv])
    out, err = capfd.readouterr()  # capfd: also what C code (open3d, RPly) prints on fd 1/2
    return code, out, err


MESH_CASES = [
    ("missing", "no such file"), ("fifo", "not a file"), ("broken-symlink", "no such file"),
    ("directory", "is a directory"), ("unknown-extension", "unknown mesh extension"),
    ("not-a-mesh", "not a PLY file"), ("random-bytes-stl", "no vertices"), ("empty", "empty file"),
    ("no-faces", "no triangles"), ("nan", "NaN"), ("inf", "infinite"),
    ("index-out-of-range", "out of range"), ("truncated", "PLY"), ("huge-count", "truncated"),
    ("obj-quad-garbage", "malformed face"), ("one-point", "same point"),
]


@pytest.mark.parametrize("kind, words", MESH_CASES, ids=[c[0] for c in MESH_CASES])
def test_bad_mesh(tmp_path, capfd, kind, words):
    mesh = _mesh_file(tmp_path, kind)
    out = tmp_path / "out"
    code, o, e = run_main(capfd, ["run", mesh, "--head", "0", "-o", out])
    assert_clean_failure(code, o, e, out, words)


ARG_CASES = [
    ("head-out-of-range", ["--head", "290"], "out of range"),
    ("head-negative", ["--head", "-1"], "out of range"),
    ("head-not-a-number", ["--head", "nose"], "vertex index or a point"),
    ("head-two-coordinates", ["--head", "1,2"], "3 coordinates"),
    ("head-nan-point", ["--head", "nan,0,0"], "finite"),
    ("head-point-far", ["--head", "0,1000,0"], "from the nearest vertex"),
    ("endpoint-equal-to-head", ["--head", "148", "--endpoints", "148;12"], "head"),
    ("endpoints-equal", ["--head", "148", "--endpoints", "12;12"], "twice"),
    ("endpoint-out-of-range", ["--head", "148", "--endpoints", "12;9999"], "out of range"),
    ("endpoint-point-far", ["--head", "148", "--endpoints", "12;500,500,500"], "from the nearest vertex"),
    ("endpoint-point-is-head", ["--head", "148", "--endpoints", "-4.514e-07,53.72,66.62"], "head"),
    ("endpoints-empty", ["--head", "148", "--endpoints", ";"], "empty"),
    ("set-unknown-table", ["--head", "148", "--set", "nosuch.x=1"], "unknown table"),
    ("set-unknown-parameter", ["--head", "148", "--set", "graph.sigmaa=0.1"], "unknown parameter"),
    ("set-bad-value", ["--head", "148", "--set", "graph.sigma=2"], "sigma"),
    ("set-wrong-type", ["--head", "148", "--set", "graph.sigma=\"big\""], "sigma"),
    ("set-malformed", ["--head", "148", "--set", "graphsigma"], "TABLE.KEY=VALUE"),
    ("unknown-stage", ["--head", "148", "--set", "field.name=nope"], "available"),
    ("unknown-template", ["--head", "148", "--template", "dragon"], "template"),
    ("unknown-exporter", ["--head", "148", "--export", "json,fbx"], "exporter"),
    ("unknown-option", ["--head", "148", "--frobnicate"], "unrecognized arguments"),
    ("missing-head", [], "--head"),
]


@pytest.mark.parametrize("name, extra, words", ARG_CASES, ids=[c[0] for c in ARG_CASES])
def test_bad_arguments(tmp_path, capfd, name, extra, words):
    out = tmp_path / "out"
    code, o, e = run_main(capfd, ["run", FOX, "-o", out, *extra])
    assert_clean_failure(code, o, e, out, words)


def test_config_file_with_invalid_toml(tmp_path, capfd):
    cfg = tmp_path / "bad.toml"
    cfg.write_text("[graph\nsigma = \n")
    out = tmp_path / "out"
    code, o, e = run_main(capfd, ["run", FOX, "--head", "148", "-o", out, "--config", cfg])
    assert_clean_failure(code, o, e, out, "not valid TOML")


def test_config_file_with_unknown_parameter(tmp_path, capfd):
    cfg = tmp_path / "c.toml"
    cfg.write_text("[field]\nname = \"harmonic\"\nwhatever = 3\n")
    out = tmp_path / "out"
    code, o, e = run_main(capfd, ["run", FOX, "--head", "148", "-o", out, "--config", cfg])
    assert_clean_failure(code, o, e, out, "unknown parameter")


def test_output_path_is_an_existing_file(tmp_path, capfd):
    target = tmp_path / "taken"
    target.write_text("keep me")
    code, o, e = run_main(capfd, ["run", FOX, "--head", "148", "-o", target])
    assert_clean_failure(code, o, e, tmp_path / "nothing", "cannot write to output folder")
    assert target.read_text() == "keep me"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["taken"]


def test_output_folder_under_a_regular_file(tmp_path, capfd):
    # we run as root, so chmod cannot make a folder read-only; a path below a file cannot be made
    (tmp_path / "afile").write_text("x")
    code, o, e = run_main(capfd, ["run", FOX, "--head", "148", "-o", tmp_path / "afile" / "out"])
    assert_clean_failure(code, o, e, tmp_path / "nothing", "cannot write to output folder")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile"]


def test_failed_run_keeps_an_earlier_good_output(tmp_path, capfd):
    out = tmp_path / "out"
    assert run_main(capfd, ["run", FOX, "--head", "148", "-o", out, "--export", "json"])[0] == 0
    before = (out / "skeleton.json").read_bytes()
    code, o, e = run_main(capfd, ["run", FOX, "--head", "148", "-o", out, "--endpoints", "12;12"])
    assert code == 2 and len(e.splitlines()) == 1
    assert sorted(p.name for p in out.iterdir() if p.name != RECORD) == ["skeleton.json"]   # no staging left
    assert (out / "skeleton.json").read_bytes() == before


# -- the installed console script, in its own process ------------------------------------------
CONSOLE = Path(sys.executable).with_name("skelframe")


@pytest.mark.parametrize("kind, extra, words", [
    ("nan", [], "NaN"),
    ("truncated", [], "PLY"),
    (None, ["--set", "graph.sigma=2"], "sigma"),
    (None, ["--endpoints", "148"], "head"),
], ids=["nan", "truncated", "bad-sigma", "endpoint-is-head"])
def test_console_script(tmp_path, kind, extra, words):
    if not CONSOLE.exists():
        pytest.skip(f"{CONSOLE} is not installed")
    mesh = _mesh_file(tmp_path, kind) if kind else FOX
    out = tmp_path / "out"
    env = {k: v for k, v in os.environ.items() if k != "SKELFRAME_DEBUG"}
    r = subprocess.run([str(CONSOLE), "run", mesh, "--head", "148" if kind is None else "0", "-o", str(out), *extra],
                       capture_output=True, text=True, timeout=120, cwd=ROOT, env=env)
    assert_clean_failure(r.returncode, r.stdout, r.stderr, out, words)


def test_the_pipeline_api_checks_its_mesh_too():
    from skelframe.artifacts import Mesh
    from skelframe.errors import MeshError
    from skelframe.pipeline import Pipeline

    v = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [np.nan, 0, 1]])
    with pytest.raises(MeshError, match="NaN"):
        Pipeline().run(Mesh(v, np.array([[0, 1, 2], [0, 2, 3]])), head=0)
