"""docs/api.md's examples run as they are (so the page cannot go stale), the Pipeline's
docstring example holds, and a head that is not a vertex id is one clear error."""
from __future__ import annotations

import doctest
import re
from pathlib import Path

import numpy as np
import pytest

from skelframe import Pipeline, load_mesh
from skelframe.errors import SkelframeError

ROOT = Path(__file__).resolve().parents[1]
API_MD = ROOT / "docs" / "api.md"
FOX = ROOT / "examples" / "fox" / "fox.ply"


def _python_blocks(text: str) -> list[str]:
    return re.findall(r"^```python\n(.*?)^```", text, re.M | re.S)


#: ``print(...)  # what it prints``: the comment is checked against the output
_PRINT = re.compile(r"^(\s*)print\((.*)\)\s+# (.+)$")


def _expects(comment: str, printed: list[str]) -> bool:
    """Whether a ``# comment`` after a print says what it printed (joined by ", " for a loop).

    ``value: explanation`` checks the value; ``prefix ...`` checks that the output starts so.
    """
    out = ", ".join(printed)
    if "..." in comment:
        return bool(printed) and out.startswith(comment.split("...")[0].rstrip(" ,"))
    return out == comment or comment.startswith(out + ":")


def test_api_md_examples_run_in_order_and_print_what_they_say(tmp_path, monkeypatch, capsys):
    blocks = _python_blocks(API_MD.read_text(encoding="utf-8"))
    assert len(blocks) >= 8, "docs/api.md lost its examples"
    monkeypatch.chdir(tmp_path)       # outputs go to a temporary folder ...
    printed: dict = {}
    comments: dict = {}

    def doc_print(key, *args):
        text = " ".join(str(a) for a in args)
        print(text)
        printed.setdefault(key, []).append(text)

    namespace: dict = {"__name__": "docs_api", "_doc_print": doc_print}
    for i, block in enumerate(blocks, 1):
        lines = []
        for n, line in enumerate(block.splitlines(), 1):
            m = _PRINT.match(line)
            if m:
                comments[(i, n)] = m.group(3).strip()
                line = f"{m.group(1)}_doc_print({(i, n)!r}, {m.group(2)})"
            lines.append(line)
        # ... and the fox is read where the page says it is, from the repository's root
        code = "\n".join(lines).replace('"examples/fox/fox.ply"', repr(str(FOX)))
        try:
            exec(compile(code, f"docs/api.md python block {i}", "exec"), namespace)
        except Exception as exc:   # name the block that broke
            raise AssertionError(f"docs/api.md python block {i} failed: {type(exc).__name__}: "
                                 f"{exc}\n{block}") from exc
    wrong = [f"block {i} line {n}: the comment says {c!r}, the code printed {printed.get((i, n))!r}"
             for (i, n), c in comments.items() if not _expects(c, printed.get((i, n), []))]
    assert not wrong, "docs/api.md: " + "; ".join(wrong)
    assert len(comments) >= 8
    assert sorted(p.name for p in (tmp_path / "out" / "fox").iterdir() if not p.name.startswith(".")) == [
        "preview.png", "skeleton.bvh", "skeleton.json", "skeleton.usda"]


def test_pipeline_docstring_example_is_true(monkeypatch):
    monkeypatch.chdir(ROOT)       # the example reads examples/fox/fox.ply from the repository's root
    finder = doctest.DocTestFinder()
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS)
    tests = [t for t in finder.find(Pipeline, "Pipeline") if t.name == "Pipeline"]
    assert tests and tests[0].examples
    for t in tests:
        runner.run(t)
    assert runner.summarize(verbose=False).failed == 0


def test_readme_links_the_api_page():
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    assert "(docs/api.md)" in readme


@pytest.fixture(scope="module")
def fox():
    return load_mesh(FOX)


@pytest.fixture(scope="module")
def pipe():
    return Pipeline({"template": {"name": "none"}, "export": {"formats": ["json"]}})


@pytest.mark.parametrize("head", [(0.0, 53.7, 66.6), [148], 148.0, 148.5, "148", True, False,
                                  np.bool_(True), np.float64(148.0), np.array([148]), None],
                         ids=["tuple", "list", "float", "float-fraction", "str", "True", "False",
                              "numpy-bool", "numpy-float", "array", "None"])
def test_a_head_that_is_not_a_vertex_id_is_one_clear_error(fox, pipe, head):
    with pytest.raises(SkelframeError) as exc:
        pipe.run(fox, head=head)
    msg = str(exc.value)
    assert "\n" not in msg
    assert msg.startswith("head must be an integer vertex id or \"auto\", got ")
    assert "pass a vertex id" in msg and "skelframe.picking.resolve_vertex" in msg


@pytest.mark.parametrize("head", [148, np.int64(148), np.int32(148), np.uint16(148)],
                         ids=["int", "int64", "int32", "uint16"])
def test_integer_heads_run(fox, pipe, head):
    result = pipe.run(fox, head=head)
    assert result.endpoints.info["head"]["given"] == 148 and type(result.endpoints.head) is int
    assert result.skeleton.joints.shape == (28, 3)


def test_a_head_out_of_range_is_still_its_own_error(fox, pipe):
    with pytest.raises(SkelframeError, match=r"head vertex 290 is out of range \(the mesh has 290 vertices\)"):
        pipe.run(fox, head=np.int64(290))


def test_a_point_resolved_with_resolve_vertex_runs(fox, pipe):
    from skelframe.picking import resolve_vertex

    head = resolve_vertex(fox, ",".join(str(c) for c in fox.vertices[148]))
    assert head == 148 and type(head) is int
    assert pipe.run(fox, head=head).endpoints.info["head"]["given"] == 148
