"""skeleton.json (plugins/exporters/json.py): the schema of docs/skeleton-json.md, read back with json."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from _builders import fox_skeleton, run_result
from conftest import icosphere
from skelframe.artifacts import Mesh, Skeleton
from skelframe.errors import ConfigError
from skelframe.registry import get_registry
from skelframe_plugins.exporters.json import SCHEMA, VERSION, JsonExporter, skeleton_document

TOP_LEVEL = {"schema", "version", "joints", "template", "config", "timings", "mesh", "endpoints",
             "graph", "field", "repair", "skeleton_info"}


@pytest.fixture(scope="module")
def fox_result(fox):
    config = {"export": {"formats": ["json", "bvh"], "bvh": {"scale": 0.01, "up_axis": "Z"}}}
    return run_result(fox, fox_skeleton(), config=config)


def written(tmp_path, result, **params) -> dict:
    path = tmp_path / "skeleton.json"
    JsonExporter(**params).write(result, path)
    return json.loads(path.read_text(encoding="utf-8"))


def test_schema_fields_and_version(tmp_path, fox_result):
    doc = written(tmp_path, fox_result)
    assert TOP_LEVEL <= set(doc)
    assert doc["schema"] == SCHEMA == "skelframe.skeleton"
    assert doc["version"] == VERSION and isinstance(doc["version"], int)
    assert set(doc["mesh"]) == {"path", "vertices", "faces"}
    assert doc["mesh"]["vertices"] == fox_result.mesh.n_vertices
    assert set(doc["endpoints"]) >= {"head", "vertices", "positions", "head_position", "method", "info"}
    assert len(doc["endpoints"]["positions"]) == len(doc["endpoints"]["vertices"])
    assert set(doc["field"]) == {"name", "info"}
    assert "work_mesh" not in doc and "template_decision" not in doc
    for j in doc["joints"]:
        assert set(j) == {"name", "parent", "position", "label"}


def test_joints_round_trip(tmp_path, fox_result):
    sk = fox_result.skeleton
    doc = written(tmp_path, fox_result)
    got = Skeleton(np.array([j["position"] for j in doc["joints"]]),
                   [j["parent"] for j in doc["joints"]],
                   names=[j["name"] for j in doc["joints"]], labels=[j["label"] for j in doc["joints"]])
    np.testing.assert_array_equal(got.joints, sk.joints)         # exact: json writes repr()
    np.testing.assert_array_equal(got.parents, sk.parents)
    assert got.names == sk.names and got.labels == sk.labels
    assert doc["template"] == sk.template


def test_exporter_options_are_recorded_in_config(tmp_path, fox_result):
    """BVH cannot carry comments, so its scale / up axis live in skeleton.json's config."""
    doc = written(tmp_path, fox_result)
    assert doc["config"]["export"]["bvh"] == {"scale": 0.01, "up_axis": "Z"}


def test_no_nan_and_plain_numbers(tmp_path, fox_result):
    text_path = tmp_path / "skeleton.json"
    JsonExporter().write(fox_result, text_path)
    text = text_path.read_text()
    assert "NaN" not in text and "Infinity" not in text

    def walk(x):
        if isinstance(x, dict):
            for v in x.values():
                walk(v)
        elif isinstance(x, list):
            for v in x:
                walk(v)
        elif isinstance(x, float):
            assert math.isfinite(x)
        else:
            assert x is None or isinstance(x, (str, int, bool))

    walk(json.loads(text))


def test_numpy_values_become_plain_json(fox):
    sk = Skeleton(np.zeros((1, 3)), [-1], info={"n": np.int64(3), "a": np.arange(2.0), "b": np.bool_(True)})
    doc = skeleton_document(run_result(fox, sk))
    assert doc["skeleton_info"] == {"n": 3, "a": [0.0, 1.0], "b": True}
    json.dumps(doc, allow_nan=False)


def test_nan_fails_and_leaves_no_file(tmp_path, fox):
    sk = Skeleton(np.zeros((1, 3)), [-1], info={"bad": float("nan")})
    with pytest.raises(ValueError):
        JsonExporter().write(run_result(fox, sk), tmp_path / "skeleton.json")
    assert list(tmp_path.iterdir()) == []


def test_failed_write_leaves_no_partial_file(tmp_path, fox_result, monkeypatch):
    from pathlib import Path

    def half(self, text, *a, **k):
        with open(self, "w") as fh:
            fh.write(text[: len(text) // 2])
        raise OSError("disk full")

    monkeypatch.setattr(Path, "write_text", half)
    with pytest.raises(OSError, match="disk full"):
        JsonExporter().write(fox_result, tmp_path / "skeleton.json")
    assert list(tmp_path.iterdir()) == []


def test_repaired_proxy_is_described(tmp_path, fox):
    v, f = icosphere(1)
    doc = written(tmp_path, run_result(fox, fox_skeleton(), work_mesh=Mesh(v * 50, f)))
    assert doc["mesh"]["vertices"] == fox.n_vertices
    assert doc["work_mesh"]["vertices"] == len(v)


def test_indent_parameter():
    JsonExporter(indent=0).validate()
    with pytest.raises(ConfigError):
        JsonExporter(indent=-1).validate()


def test_exporters_are_registered_through_entry_points():
    reg = get_registry()
    infos = {i.name: i for i in reg.infos("exporter")}
    for name, filename in {"json": "skeleton.json", "usd": "skeleton.usda", "bvh": "skeleton.bvh"}.items():
        assert name in infos, f"exporter {name} is not registered"
        assert infos[name].cls.filename == filename and infos[name].cls.default
        assert infos[name].cls.description()
        stage = reg.create("exporter", name, {})
        assert type(stage)(**stage.get_params()).get_params() == stage.get_params()
