"""The command line: outputs, exit codes, one-line errors, nothing half-written."""
import json
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import EXAMPLE_MESH
from skelframe.outputs import RECORD
from skelframe.cli import main


def run_cli(capsys, *args):
    code = main([str(a) for a in args])
    out, err = capsys.readouterr()
    return code, out, err


def assert_one_line_error(code, err, pattern):
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("error: ")
    assert pattern in lines[0], lines[0]
    assert "Traceback" not in err


def test_run_writes_skeleton_json(tmp_path, capsys):
    out = tmp_path / "out"
    code, stdout, err = run_cli(capsys, "run", EXAMPLE_MESH, "--head", 148, "-o", out,
                                "--template", "none", "--export", "json")
    assert code == 0, err
    doc = json.loads((out / "skeleton.json").read_text())
    assert doc["mesh"] == {"path": str(EXAMPLE_MESH), "vertices": 290, "faces": 576}
    assert doc["joints"] and all(set(j) >= {"name", "parent", "position", "label"} for j in doc["joints"])
    assert [j["parent"] for j in doc["joints"]].count(-1) == 1
    assert doc["template"] == "none"
    assert set(doc["timings"]) >= {"endpoints", "field", "graph", "embedder", "total", "load"}
    assert doc["config"]["graph"]["name"] == "reeb" and "sigma" in doc["config"]["graph"]
    assert "wrote" in stdout and str(out / "skeleton.json") in stdout
    assert [p.name for p in out.iterdir() if p.name != RECORD] == ["skeleton.json"]   # only what was asked for


def test_config_that_ran_repeats_the_run_bit_for_bit(tmp_path, capsys):
    a, b = tmp_path / "a", tmp_path / "b"
    assert run_cli(capsys, "run", EXAMPLE_MESH, "--head", 148, "-o", a, "--export", "json",
                   "--set", "graph.sigma=0.01")[0] == 0
    doc_a = json.loads((a / "skeleton.json").read_text())
    assert doc_a["config"]["graph"]["sigma"] == 0.01
    assert run_cli(capsys, "run", EXAMPLE_MESH, "--head", 148, "-o", b, "--config", a / "skeleton.json")[0] == 0
    doc_b = json.loads((b / "skeleton.json").read_text())
    assert doc_b["config"] == doc_a["config"]
    assert doc_b["joints"] == doc_a["joints"]


def test_head_as_a_point_snaps_to_the_nearest_vertex(tmp_path, capsys):
    code, _, err = run_cli(capsys, "run", EXAMPLE_MESH, "--head", "-4.514e-07,53.72,66.62", "-o", tmp_path,
                           "--export", "json", "--template", "none", "--set", "endpoints.head_to_tip=false")
    assert code == 0, err
    assert json.loads((tmp_path / "skeleton.json").read_text())["endpoints"]["head"] == 148


@pytest.mark.parametrize("args, pattern", [
    (["run", "missing.ply", "--head", "1", "-o", "{tmp}"], "no such file"),
    (["run", "{mesh}", "--head", "99999", "-o", "{tmp}"], "out of range"),
    (["run", "{mesh}", "--head", "1e6,0,0", "-o", "{tmp}"], "from the nearest vertex"),
    (["run", "{mesh}", "--head", "abc", "-o", "{tmp}"], "vertex index or a point"),
    (["run", "{mesh}", "--head", "148", "-o", "{tmp}", "--set", "graph.sigmaa=1"], "unknown parameter"),
    (["run", "{mesh}", "--head", "148", "-o", "{tmp}", "--set", "field.name=nope"], "available:"),
    (["run", "{mesh}", "--head", "148", "-o", "{tmp}", "--template", "nope"], "unknown template stage"),
    (["run", "{mesh}", "--head", "148", "-o", "{tmp}", "--export", "json,nope"], "unknown exporter stage"),
    (["run", "{mesh}", "--head", "148", "-o", "{tmp}", "--endpoints", "148"], "head"),
    (["run", "{mesh}", "--head", "148", "-o", "{tmp}", "--bogus"], "unrecognized arguments"),
    (["run", "{mesh}", "-o", "{tmp}"], "--head"),
    (["run", "{mesh}", "--head", "148", "-o", "{tmp}", "--config", "missing.toml"], "config file not found"),
    (["eval", "missing.json", "missing2.json", "--mesh", "{mesh}"], "missing.json"),
])
def test_errors_are_one_line_and_leave_nothing(tmp_path, capsys, args, pattern):
    out = tmp_path / "out"
    args = [a.format(tmp=out, mesh=EXAMPLE_MESH) for a in args]
    code, _, err = run_cli(capsys, *args)
    assert_one_line_error(code, err, pattern)
    assert not out.exists() or not any(out.iterdir())


def test_unknown_mesh_extension_and_not_a_mesh(tmp_path, capsys):
    txt = tmp_path / "mesh.txt"
    txt.write_text("hello")
    code, _, err = run_cli(capsys, "run", txt, "--head", 0, "-o", tmp_path / "o")
    assert_one_line_error(code, err, "unknown mesh extension")
    junk = tmp_path / "junk.ply"
    junk.write_bytes(b"this is not a ply file\n" * 10)
    code, _, err = run_cli(capsys, "run", junk, "--head", 0, "-o", tmp_path / "o")
    assert_one_line_error(code, err, "junk.ply")


def test_unwritable_output_folder(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    code, _, err = run_cli(capsys, "run", EXAMPLE_MESH, "--head", 148, "-o", blocker / "sub")
    assert_one_line_error(code, err, "cannot write to output folder")


def test_plugins_lists_every_kind_with_params_and_origin(capsys):
    code, out, _ = run_cli(capsys, "plugins")
    assert code == 0
    for kind in ("repair:", "endpoints:", "field:", "graph:", "embedder:", "template:", "exporter:"):
        assert kind in out
    assert "harmonic" in out and "built-in" in out and "params: sigma='auto', beta='auto'" in out


def test_the_installed_command_and_its_quiet_output(tmp_path):
    """The real console script, as a newcomer runs it: no progress noise in a pipe."""
    exe = Path(sys.executable).with_name("skelframe")
    proc = subprocess.run([str(exe), "run", str(EXAMPLE_MESH), "--head", "148", "-o", str(tmp_path),
                           "--export", "json"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ""
    proc = subprocess.run([str(exe), "run", "nope.obj", "--head", "1", "-o", str(tmp_path)],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert proc.stderr.startswith("error: ") and proc.stderr.count("\n") == 1
