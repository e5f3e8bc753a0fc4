"""The stage registry: discovery through entry points, blocking, errors, listing."""
import types
from pathlib import Path

import pytest

from skelframe import hookimpl
from skelframe.errors import ConfigError
from skelframe.registry import BLOCK_ENV, Registry
from skelframe.stages import FieldSolver


def test_built_in_stages_come_through_the_entry_point_group():
    reg = Registry()
    for kind, name in [("field", "harmonic"), ("graph", "reeb"), ("embedder", "contour-centres"),
                       ("endpoints", "auto"), ("endpoints", "manual"), ("exporter", "json")]:
        info = reg.info(kind, name)
        assert info.source == "built-in"
        assert info.description
        assert info.cls.__module__.startswith("skelframe_plugins.")


def test_unknown_stage_lists_the_available_ones():
    reg = Registry()
    with pytest.raises(ConfigError, match=r"unknown field stage 'nope'; available: .*harmonic"):
        reg.create("field", "nope")


def test_unknown_parameter_names_the_accepted_ones():
    reg = Registry()
    with pytest.raises(ConfigError, match=r"unknown parameter for graph stage 'reeb': sigmaa; it takes: sigma, beta"):
        reg.create("graph", "reeb", {"sigmaa": 0.1})


def test_invalid_parameter_value_is_a_config_error():
    with pytest.raises(ConfigError, match="graph.sigma"):
        Registry().create("graph", "reeb", {"sigma": "lots"})


def test_block_env_removes_a_plugin(monkeypatch):
    monkeypatch.setenv(BLOCK_ENV, "graph_reeb, export_json")
    reg = Registry()
    assert "reeb" not in reg.names("graph")
    assert "json" not in reg.names("exporter")
    assert "harmonic" in reg.names("field")


class _Twice(FieldSolver):
    """A test-only field."""

    name = "harmonic"


def test_a_name_registered_twice_is_refused():
    mod = types.ModuleType("dup_plugin")

    @hookimpl
    def register_field_solvers(register):
        register(_Twice)

    mod.register_field_solvers = register_field_solvers
    reg = Registry()
    with pytest.raises(ConfigError, match="registered twice"):
        reg.add_module(mod, name="dup_plugin")


def test_registering_a_non_stage_is_refused():
    mod = types.ModuleType("bad_plugin")

    @hookimpl
    def register_field_solvers(register):
        register(dict)

    mod.register_field_solvers = register_field_solvers
    with pytest.raises(ConfigError, match="not a subclass of FieldSolver"):
        Registry().add_module(mod, name="bad_plugin")


def test_in_process_module_is_listed_with_its_origin():
    mod = types.ModuleType("my_plugin")

    class Const(FieldSolver):
        """Constant field (test)."""

        name = "const-test"

        def __init__(self, value=1.0):
            self.value = value

    @hookimpl
    def register_field_solvers(register):
        register(Const)

    mod.register_field_solvers = register_field_solvers
    reg = Registry()
    reg.add_module(mod, name="my_plugin")
    info = reg.info("field", "const-test")
    assert info.plugin == "my_plugin"
    assert info.source == "registered in-process"
    assert info.params == {"value": 1.0}


def _exporter_registry(cls, plugin="studio_export"):
    """A registry of one in-process plugin module that registers ``cls`` as an exporter."""
    import pluggy

    from skelframe import hookspecs
    from skelframe.registry import ENTRY_POINT_GROUP

    mod = types.ModuleType(plugin)

    @hookimpl
    def register_exporters(register):
        register(cls)

    mod.register_exporters = register_exporters
    pm = pluggy.PluginManager(ENTRY_POINT_GROUP)
    pm.add_hookspecs(hookspecs)
    pm.register(mod, name=plugin)
    return Registry(pm)


def _exporter_class(**attrs):
    from skelframe.stages import Exporter

    def write(self, result, path):
        Path(path).write_text("x\n")

    return type("CsvOut", (Exporter,), {"__doc__": "A test exporter.", "name": "csv-test",
                                        "write": write, **attrs})


@pytest.mark.parametrize("attrs", [{}, {"filename": ""}, {"filename": "  "}, {"filename": None},
                                   {"filename": "."}, {"filename": "out/joints.csv"}],
                         ids=["missing", "empty", "blank", "none", "dot", "a-path"])
def test_an_exporter_without_a_file_name_is_refused_at_registration(attrs):
    with pytest.raises(ConfigError) as exc:
        _exporter_registry(_exporter_class(default=False, **attrs))
    msg = str(exc.value)
    assert "\n" not in msg
    assert "plugin 'studio_export'" in msg and "exporter CsvOut" in msg and "filename" in msg


@pytest.mark.parametrize("default", ["yes", 1, None, 0.0])
def test_an_exporter_whose_default_is_not_a_bool_is_refused_at_registration(default):
    with pytest.raises(ConfigError) as exc:
        _exporter_registry(_exporter_class(filename="joints.csv", default=default))
    msg = str(exc.value)
    assert "\n" not in msg
    assert "plugin 'studio_export'" in msg and "exporter CsvOut" in msg and f"default = {default!r}" in msg


def test_an_exporter_with_a_filename_registers_and_the_pipeline_writes_it(tmp_path):
    from skelframe import load_mesh
    from skelframe.pipeline import Pipeline

    cls = _exporter_class(filename="joints.csv")          # default: False, from Exporter
    assert _exporter_registry(cls).info("exporter", "csv-test").cls is cls
    mod = types.ModuleType("studio_export")

    @hookimpl
    def register_exporters(register):
        register(cls)

    mod.register_exporters = register_exporters
    reg = Registry()
    reg.add_module(mod, name="studio_export")
    pipe = Pipeline({"template": {"name": "none"}, "export": {"formats": ["csv-test"]}}, registry=reg)
    assert "csv-test" not in Pipeline(registry=reg).export_formats     # not a default format
    mesh = load_mesh(Path(__file__).resolve().parents[1] / "examples" / "fox" / "fox.ply")
    files = pipe.export(pipe.run(mesh, 148), tmp_path / "out")
    assert files == [tmp_path / "out" / "joints.csv"]
    assert files[0].read_text() == "x\n"
