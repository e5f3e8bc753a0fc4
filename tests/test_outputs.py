"""The output folder's contract: a run replaces skelframe's own files, never anyone else's."""
from __future__ import annotations

import json

from conftest import EXAMPLE_MESH
from skelframe.cli import main
from skelframe.outputs import RECORD

FOX = str(EXAMPLE_MESH)


def _run(out, *extra):
    return main(["run", FOX, "--head", "148", "-o", str(out), "--template", "none", *extra])


def test_a_second_run_leaves_no_file_of_the_first(tmp_path):
    out = tmp_path / "o"
    assert _run(out, "--export", "json,bvh") == 0
    assert (out / "skeleton.bvh").exists()
    assert _run(out, "--export", "json") == 0
    assert sorted(p.name for p in out.iterdir() if not p.name.startswith(".")) == ["skeleton.json"]
    assert json.loads((out / RECORD).read_text())["files"] == ["skeleton.json"]


def test_a_folder_with_other_files_is_refused_before_any_work(tmp_path, capsys):
    out = tmp_path / "o"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    assert _run(out, "--export", "json") == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and "notes.txt" in err and "--force" in err
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt"]
    assert _run(out, "--export", "json", "--force") == 0      # then only skelframe's files change
    assert (out / "notes.txt").read_text() == "mine" and (out / "skeleton.json").exists()


def test_outputs_of_an_earlier_version_count_as_skelframes(tmp_path):
    # a folder written before the record existed: files named like the outputs are ours
    out = tmp_path / "o"
    out.mkdir()
    (out / "skeleton.usda").write_text("#usda 1.0\n")
    assert _run(out, "--export", "json") == 0
    assert not (out / "skeleton.usda").exists() and (out / "skeleton.json").exists()


def test_compare_with_a_bad_head_makes_no_folder(tmp_path, capsys):
    out = tmp_path / "c"
    assert main(["compare", FOX, "--head", "99999", "-o", str(out), "--field", "harmonic"]) == 2
    assert "out of range" in capsys.readouterr().err
    assert not out.exists()
