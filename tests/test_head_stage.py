"""The ``head`` stage: ``--head auto``, the file's up axis and ``source_up_axis = "auto"``."""
from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

from conftest import EXAMPLE_MESH
from skelframe import Pipeline, SkelframeError
from skelframe.cli import main
from skelframe.meshio import load_mesh
from skelframe_plugins.head.shape import ShapeHeadFinder
from skelframe_plugins.lib.ground import up_axis_from_ground

sys.path.insert(0, str(Path(__file__).parent))
from _meshes import torus  # noqa: E402

#: (x, y, z) -> (x, -z, y): a Y-up model turned Z-up, as a Z-up tool would save it
Y_TO_Z = np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]])
JSON_ONLY = {"template": {"name": "none"}, "export": {"formats": ["json"]}}


def _write_obj(path: Path, v: np.ndarray, f: np.ndarray) -> Path:
    lines = [f"v {float(x)!r} {float(y)!r} {float(z)!r}" for x, y, z in v] + [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in f]
    path.write_text("\n".join(lines) + "\n")
    return path


def _cli(capsys, *args):
    code = main([str(a) for a in args])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def fox():
    return load_mesh(EXAMPLE_MESH)


def test_auto_head_gives_the_skeleton_of_the_same_head_given(fox):
    auto = Pipeline(JSON_ONLY).run(fox, head="auto")
    found = auto.info["head"]
    assert found["found"] and found["confident"] and found["method"] == "shape"
    # the fox's head: the finder's vertex lies on the head, near the manifest's click (148)
    assert np.linalg.norm(fox.vertices[found["vertex"]] - fox.vertices[148]) < 0.05 * np.ptp(fox.vertices, axis=0).max()
    given = Pipeline(JSON_ONLY).run(fox, head=found["vertex"])
    assert "head" not in given.info             # nobody asked for the head or the up axis
    assert auto.skeleton.joints.tobytes() == given.skeleton.joints.tobytes()
    assert auto.skeleton.names == given.skeleton.names
    assert auto.config["head"] == given.config["head"] == {"name": "shape", **ShapeHeadFinder().get_params()}


def test_a_given_head_always_wins(fox):
    config = {**JSON_ONLY, "export": {"formats": ["json", "usd"], "usd": {"source_up_axis": "auto"}}}
    res = Pipeline(config).run(fox, head=148)
    assert res.info["head"]["found"] is False and res.info["head"]["vertex"] == 148
    assert res.info["head"]["up_axis"] == "Y"
    assert res.endpoints.info["head"]["given"] == 148


def test_unsure_is_one_error_line_and_nothing_written(tmp_path, capsys):
    v, f = torus()            # a ring has no head: every direction is alike
    mesh = _write_obj(tmp_path / "ring.obj", v, f)
    out = tmp_path / "out"
    code, _, err = _cli(capsys, "run", mesh, "--head", "auto", "-o", out)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: head auto: the head is not clear"), err
    assert "--head VERTEX" in lines[0] and "confidence" in lines[0]
    assert not out.exists()


def test_cli_auto_head_records_how_it_was_found(tmp_path, capsys):
    out = tmp_path / "fox"
    code, _, err = _cli(capsys, "run", EXAMPLE_MESH, "--head", "auto", "-o", out, "--export", "json")
    assert code == 0, err
    assert "found from the shape" in err
    doc = json.loads((out / "skeleton.json").read_text())
    assert doc["head"]["found"] is True and doc["head"]["up_axis"] == "Y"
    assert doc["head"]["search"]["candidates"], "the runner-up candidates are recorded"
    assert doc["config"]["head"]["name"] == "shape"
    # the run repeats from its own skeleton.json, head table included
    again = tmp_path / "again"
    code, _, err = _cli(capsys, "run", EXAMPLE_MESH, "--head", "auto", "-o", again, "--export", "json",
                        "--config", out / "skeleton.json")
    assert code == 0, err
    assert json.loads((again / "skeleton.json").read_text())["joints"] == doc["joints"]


def test_up_axis_turns_with_the_model(fox):
    assert up_axis_from_ground(fox.vertices, fox.faces).axis == "Y"
    zup = fox.vertices @ Y_TO_Z.T
    assert up_axis_from_ground(zup, fox.faces).axis == "Z"
    assert up_axis_from_ground(zup, fox.faces, zup[148]).axis == "Z"


def test_a_z_up_file_exported_with_auto_lands_y_up(tmp_path, capsys, fox):
    pytest.importorskip("pxr")
    from pxr import Usd, UsdGeom

    zup = _write_obj(tmp_path / "fox_zup.obj", fox.vertices @ Y_TO_Z.T, fox.faces)
    out = tmp_path / "out"
    code, _, err = _cli(capsys, "run", zup, "--head", "148", "-o", out, "--export", "json,usd",
                        "--set", "export.usd.source_up_axis=auto")
    assert code == 0, err
    assert "file up +Z" in err
    stage = Usd.Stage.Open(str(out / "skeleton.usda"))
    assert UsdGeom.GetStageUpAxis(stage) == "Y"
    mesh = next(UsdGeom.Mesh(p) for p in stage.Traverse() if p.IsA(UsdGeom.Mesh))
    pts = np.array(mesh.GetPointsAttr().Get(), dtype=np.float64)
    # converted back to the fox's own Y-up frame: standing, not lying on its back
    assert np.allclose(pts, fox.vertices, atol=1e-4 * np.ptp(fox.vertices))
    assert stage.GetRootLayer().customLayerData["skelframe"]["source_up_axis"] == "Z"


def test_auto_up_on_a_result_that_has_none_is_a_clear_error(fox, tmp_path):
    from skelframe_plugins.exporters.bvh import BvhExporter

    res = Pipeline(JSON_ONLY).run(fox, head=148)
    with pytest.raises(SkelframeError, match="source_up_axis = \"auto\" needs the up axis"):
        BvhExporter(source_up_axis="auto").write(res, tmp_path / "x.bvh")
    assert not (tmp_path / "x.bvh").exists()


def test_nonsense_head_parameters_fail_before_work():
    from skelframe.errors import ConfigError

    for bad in ({"min_confidence": 2}, {"n_samples": 5}, {"seed": -1}):
        with pytest.raises(ConfigError, match="head."):
            Pipeline({"head": {"name": "shape", **bad}})
    with pytest.raises(ConfigError, match="source_up_axis"):
        Pipeline({"export": {"formats": ["usd"], "usd": {"source_up_axis": "up"}}})


def test_batch_runs_auto_heads(tmp_path, capsys):
    import csv

    (tmp_path / "in").mkdir()
    _write_obj(tmp_path / "in" / "ring.obj", *torus())
    (tmp_path / "in" / "fox.ply").write_bytes(EXAMPLE_MESH.read_bytes())
    out = tmp_path / "out"
    code, _, err = _cli(capsys, "batch", tmp_path / "in", "-o", out, "--head", "auto", "--workers", "1",
                        "--quiet", "--set", "template.name=none", "--set", "export.formats=json")
    with (out / "results.csv").open(newline="") as fh:
        rows = {r["asset"]: r for r in csv.DictReader(fh)}
    assert rows["fox"]["status"] == "ok", rows["fox"]
    assert rows["fox"]["head"] == "auto" and rows["fox"]["head_vertex"] == "162"   # the vertex it found
    assert rows["ring"]["status"] == "error" and "head auto: the head is not clear" in rows["ring"]["error"]
    assert rows["ring"]["head_vertex"] == ""
    assert code != 0
    assert json.loads((out / "fox" / "skeleton.json").read_text())["head"]["found"] is True


@pytest.mark.parametrize("name, axis", [("horse", "Z"), ("q_husky", "Y")])
def test_dev_meshes_up_axis(load_shared, name, axis):
    mesh, row = load_shared(name)
    head = row["head"]
    found = ShapeHeadFinder().run(mesh, head)
    assert found.up_axis == axis, found.reason
    assert found.vertex == head and not found.found


def test_skin_finds_the_up_axis_of_a_z_up_file(tmp_path, capsys, fox):
    pytest.importorskip("pxr")
    from pxr import Usd

    zup = _write_obj(tmp_path / "fox_zup.obj", fox.vertices @ Y_TO_Z.T, fox.faces)
    run = tmp_path / "run"
    code, _, err = _cli(capsys, "run", zup, "--head", "148", "-o", run, "--export", "json")
    assert code == 0, err
    out = tmp_path / "skin"
    code, _, err = _cli(capsys, "skin", zup, run / "skeleton.json", "-o", out, "--export", "usd",
                        "--set", "export.usd.source_up_axis=auto")
    assert code == 0, err
    assert "file up +Z" in err
    stage = Usd.Stage.Open(str(out / "skeleton.usda"))
    assert stage.GetRootLayer().customLayerData["skelframe"]["source_up_axis"] == "Z"
