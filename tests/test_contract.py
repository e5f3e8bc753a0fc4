"""The stage contract (``skelframe.testing``) on skelframe's own stages, on the docs' example
stage, and on stages broken on purpose (each check must catch its defect).

Only the built-in stages are checked here: a studio's plugin installed in the same
environment runs the same checks in its own suite (``examples/studio-plugin/tests``).
"""
import itertools
import os
import re
import subprocess
import sys
from importlib.metadata import distribution
from pathlib import Path

import numpy as np
import pytest

from skelframe import _examples, testing
from skelframe.artifacts import Mesh, ScalarField
from skelframe.errors import StageError
from skelframe.registry import BLOCK_ENV, ENTRY_POINT_GROUP, get_registry
from skelframe.stages import Exporter, FieldSolver
from skelframe.testing import check_stage, parametrize_with_checks

ROOT = Path(__file__).resolve().parents[1]
REG = get_registry()
BUILT_IN = [info for kind in REG.kinds() for info in REG.infos(kind) if info.source == "built-in"]


@parametrize_with_checks([info.cls for info in BUILT_IN])
def test_built_in_stage(stage, check):
    check(stage)


def test_the_built_in_stages_are_skelframe_s_own_entry_points():
    # "built-in" is what the registry says of a plugin from skelframe's own distribution
    blocked = {n.strip() for n in os.environ.get(BLOCK_ENV, "").split(",") if n.strip()}
    own = {ep.name for ep in distribution("skelframe").entry_points if ep.group == ENTRY_POINT_GROUP}
    assert {info.plugin for info in BUILT_IN} == own - blocked
    assert len(BUILT_IN) >= len(REG.kinds())


# -- the example stage of docs/plugins.md ------------------------------------------------
def _doc_example() -> dict:
    """Run the python block of docs/plugins.md that defines ``HeightField``; its namespace."""
    text = (ROOT / "docs" / "plugins.md").read_text(encoding="utf-8")
    blocks = [b for b in re.findall(r"```python\n(.*?)```", text, flags=re.S) if "class HeightField" in b]
    assert len(blocks) == 1, "docs/plugins.md: expected one python block defining HeightField"
    namespace = {"__name__": "plugins_md_example"}
    exec(compile(blocks[0], "docs/plugins.md", "exec"), namespace)
    return namespace


def test_the_docs_example_stage_passes_the_checks():
    ns = _doc_example()
    registered = []
    ns["register_field_solvers"](register=registered.append)
    assert registered == [ns["HeightField"]]
    check_stage(ns["HeightField"])


def test_parametrize_with_checks_gives_readable_ids():
    height = _doc_example()["HeightField"]
    mark = parametrize_with_checks([height]).mark
    assert mark.args[0] == "stage, check"
    assert mark.kwargs["ids"] == ["field:height-check_params_round_trip", "field:height-check_output_types",
                                  "field:height-check_deterministic", "field:height-check_rejects_nonsense_parameters",
                                  "field:height-check_bad_input_is_a_clear_error"]
    assert [p[0] for p in mark.args[1]] == [height] * 5


def test_the_testing_module_imports_without_pytest():
    # a plugin may call check_stage from a plain script: pytest only inside parametrize_with_checks
    code = "import sys; sys.modules['pytest'] = None; import skelframe.testing"
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr


# -- the checks catch what they are for --------------------------------------------------
class Height(FieldSolver):
    """A correct field, the base of the broken ones below."""

    name = "test-height"

    def __init__(self, axis=1):
        self.axis = axis

    def validate(self):
        self._check(self.axis in (0, 1, 2), "axis", "0, 1 or 2")

    def values(self, mesh):
        return mesh.vertices[:, self.axis] - mesh.vertices[:, self.axis].min()

    def run(self, mesh, endpoints):
        ids = endpoints.all_vertices
        if ids.min() < 0 or ids.max() >= mesh.n_vertices:
            raise StageError("test-height: an endpoint is out of range")
        return ScalarField(self.values(mesh), name=self.name, params=self.get_params())


class Noisy(Height):
    """Unseeded noise: not deterministic."""

    def values(self, mesh):
        return super().values(mesh) + np.random.default_rng().uniform(0, 1e-9, mesh.n_vertices)


class Renamed(Height):
    """Stores its parameter changed (in a list): the round trip does not hold."""

    def __init__(self, axis=1):
        self.axis = [axis]

    def validate(self):
        self._check(self.axis[0] in (0, 1, 2), "axis", "0, 1 or 2")

    def values(self, mesh):
        return mesh.vertices[:, self.axis[0]].ravel() * 1.0


class Lenient(Height):
    """Accepts any parameter value."""

    def validate(self):
        pass

    def values(self, mesh):
        return mesh.vertices[:, 1] * 1.0


class Careless(Height):
    """Indexes with the endpoints unchecked: an IndexError, not a one-line SkelframeError."""

    def run(self, mesh, endpoints):
        v = self.values(mesh)
        v[endpoints.all_vertices] += 0.0
        return ScalarField(v, name=self.name, params=self.get_params())


class Verbose(Height):
    """A SkelframeError of several lines."""

    def run(self, mesh, endpoints):
        if endpoints.all_vertices.max() >= mesh.n_vertices:
            raise StageError("test-height failed:\n  an endpoint is out of range")
        return super().run(mesh, endpoints)


class Short(Height):
    """One value too few."""

    def values(self, mesh):
        return super().values(mesh)[:-1]


_RUNS = itertools.count()      # a new number at every write: what a clock would give


class Stamped(Exporter):
    """Writes a time stamp into its file."""

    name = "test-stamped"
    filename = "stamped.txt"

    def write(self, result, path):
        Path(path).write_text(f"{result.skeleton.n_joints} joints, run {next(_RUNS)}\n")


def _png(pixel: bytes, text: bytes) -> bytes:
    """A 1x1 grey PNG with a tEXt chunk ``text``."""
    import struct
    import zlib

    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", 1, 1, 8, 0, 0, 0, 0))
            + chunk(b"tEXt", b"Comment\x00" + text) + chunk(b"IDAT", zlib.compress(b"\x00" + pixel))
            + chunk(b"IEND", b""))


class PngWithTime(Stamped):
    """A PNG whose metadata carries a time stamp: its pixels are what must not change."""

    name = "test-png-time"
    filename = "time.png"

    def write(self, result, path):
        Path(path).write_bytes(_png(b"\x80", str(next(_RUNS)).encode()))


class PngWithNoise(PngWithTime):
    """A PNG whose pixel changes from one run to the next."""

    name = "test-png-noise"

    def write(self, result, path):
        Path(path).write_bytes(_png(bytes([next(_RUNS) % 256]), b"same"))


DEFECTS = [
    (Noisy, {"check_deterministic"}),
    # the changed parameter also reaches the field's record of its parameters
    (Renamed, {"check_params_round_trip", "check_deterministic"}),
    (Lenient, {"check_rejects_nonsense_parameters"}), (Careless, {"check_bad_input_is_a_clear_error"}),
    (Verbose, {"check_bad_input_is_a_clear_error"}), (Short, {"check_output_types"}),
    (Stamped, {"check_deterministic"}), (PngWithNoise, {"check_deterministic"}),
]


@pytest.mark.parametrize("stage, failed", DEFECTS, ids=[s.__name__ for s, _ in DEFECTS])
def test_a_defect_fails_its_checks_and_no_other(stage, failed):
    for check in testing.stage_checks(stage):
        if check.__name__ in failed:
            with pytest.raises(AssertionError, match=rf"^{stage.kind}:{stage.name} failed {check.__name__}: "):
                check(stage)
        else:
            check(stage)


def test_a_correct_stage_and_a_png_time_stamp_pass():
    check_stage(Height)
    check_stage(PngWithTime)
    check_stage(Height(axis=2))                       # an instance is checked as it was built


def test_example_params_build_the_stage_under_test():
    class NeedsAxis(Height):
        def __init__(self, axis):
            self.axis = axis

    with pytest.raises(AssertionError, match="example_params"):
        check_stage(NeedsAxis)
    NeedsAxis.example_params = classmethod(lambda cls: {"axis": 0})
    check_stage(NeedsAxis)


def test_a_stage_is_checked_on_the_inputs_given():
    v, f, head = _examples.octopus(arms=3, res=40)
    given = testing.make_inputs(Mesh(v, f), head)

    class OnlyOnTheGiven(Height):
        def run(self, mesh, endpoints):
            if mesh.n_vertices != given.work_mesh.n_vertices:
                raise StageError("test-height: not the mesh it was given")
            return super().run(mesh, endpoints)

    with pytest.raises(AssertionError, match="not the mesh it was given"):
        check_stage(OnlyOnTheGiven)
    check_stage(OnlyOnTheGiven, inputs=given)
    check_stage(OnlyOnTheGiven, inputs=(Mesh(v, f), head))
    OnlyOnTheGiven.example_inputs = classmethod(lambda cls: given)
    check_stage(OnlyOnTheGiven)


def test_not_a_stage_is_a_type_error():
    with pytest.raises(TypeError, match="not a skelframe stage"):
        parametrize_with_checks([object])


# -- without examples/ (an installed wheel) ----------------------------------------------
@pytest.fixture
def no_fox(monkeypatch):
    """skelframe.testing as an installed wheel sees it: no examples/fox."""
    monkeypatch.setattr(_examples, "fox_path", lambda: None)
    testing.quadruped_inputs.cache_clear()
    yield
    testing.quadruped_inputs.cache_clear()


def test_without_the_fox_the_checks_run_on_a_synthetic_quadruped(no_fox):
    art = testing.quadruped_inputs()
    assert art.mesh.path is None and art.mesh.n_vertices > 1000
    quadruped = REG.info("template", "quadruped").cls()
    score, _ = quadruped.match(art.work_mesh, art.field, art.graph, art.raw_skeleton)
    assert score > 0.5
    for kind, name in [("template", "quadruped"), ("template", "biped"), ("endpoints", "manual")]:
        check_stage(REG.info(kind, name).cls)


def test_a_template_that_does_not_match_the_quadruped_runs_on_the_octopus():
    radial = REG.info("template", "radial").cls()
    art = testing.quadruped_inputs()
    assert radial.match(art.work_mesh, art.field, art.graph, art.raw_skeleton)[0] <= 0
    with pytest.raises(StageError):
        radial.run(art.work_mesh, art.field, art.graph, art.raw_skeleton)
    check_stage(radial)                                  # so it was checked on the octopus


def test_a_constructor_s_type_error_counts_as_the_registry_s_config_error():
    # the nonsense check builds stages as the registry does: a constructor's TypeError is a
    # ConfigError there, so a config file never shows a traceback
    class Strict(Height):
        def __init__(self, axis=1):
            if not isinstance(axis, int):
                raise TypeError(f"axis must be an int, got {axis!r}")
            self.axis = axis

    check_stage(Strict)
