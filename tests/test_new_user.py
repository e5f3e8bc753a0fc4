"""Traps a new user fell into, each kept closed: the help, the errors and the docs' examples."""
from __future__ import annotations

import re
import shlex

import numpy as np
import pytest

from conftest import ROOT, icosphere
from skelframe.artifacts import Mesh
from skelframe.cli import main
from skelframe.pipeline import Pipeline


def test_run_help_lists_the_export_formats(capsys):
    with pytest.raises(SystemExit):
        main(["run", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    for fmt in ("usd", "bvh", "json", "png"):
        assert re.search(rf"\b{fmt}\b", text.split("--export FORMATS", 1)[1]), fmt


def test_unknown_template_names_auto_and_none(tmp_path, capsys):
    assert main(["run", str(ROOT / "examples/fox/fox.ply"), "--head", "148", "-o", str(tmp_path / "o"),
                 "--template", "bipd"]) == 2
    err = capsys.readouterr().err
    assert "auto, none" in err and "biped" in err


def test_the_vary_example_of_the_compare_docs_runs():
    # every `--vary "..."` given as an example in docs/compare.md plans into valid variants
    from skelframe.tools.compare import plan_variants

    text = (ROOT / "docs" / "compare.md").read_text(encoding="utf-8")
    examples = re.findall(r"`((?:--template \w+ )?--vary [^`]+)`", text)
    assert examples
    for ex in examples:
        if "TABLE.KEY" in ex:
            continue                               # the syntax line, not an example
        words = shlex.split(ex)
        base = {"template": {"name": words[words.index("--template") + 1]}} if "--template" in words else {}
        vary = [words[i + 1] for i, w in enumerate(words) if w == "--vary"]
        fields = ["geodesic"] if "field.method" in ex else ["harmonic"]
        assert len(plan_variants(base, fields, vary)) >= 2, ex


def test_compare_counts_one_variant_in_the_singular(tmp_path, capsys):
    assert main(["compare", str(ROOT / "examples/fox/fox.ply"), "--head", "148", "-o", str(tmp_path / "c"),
                 "--field", "harmonic", "--template", "none"]) == 0
    out = capsys.readouterr().out
    assert "compared 1 variant\n" in out or "compared 1 variant " in out


def test_auto_template_says_why_it_chose_none(tmp_path, capsys):
    # a sphere: one extremity, no pair of like limbs, no radial class: no template applies
    v, f = icosphere(3)
    mesh = Mesh(v, f)
    res = Pipeline({"export": {"formats": ["json"]}}).run(mesh, int(np.argmax(v[:, 1])))
    decision = res.info["template"]
    assert decision["chosen"] == "none"
    for name in ("biped", "quadruped", "radial"):
        assert f"{name} (" in decision["reason"]
    assert "girdles" in decision["reason"]


def test_a_directory_given_as_the_mesh_says_so(tmp_path, capsys):
    d = tmp_path / "meshes.ply"               # even with a mesh extension
    d.mkdir()
    for path in (tmp_path, d):
        assert main(["run", str(path), "--head", "1", "-o", str(tmp_path / "o")]) == 2
        assert "is a directory" in capsys.readouterr().err
