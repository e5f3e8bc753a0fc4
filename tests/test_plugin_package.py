"""The example third-party plugin: built, installed apart, found through its entry point."""
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import EXAMPLE_MESH, ROOT

PLUGIN = ROOT / "examples" / "studio-plugin"


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """Install the example package into its own folder (no network: no build isolation)."""
    target = tmp_path_factory.mktemp("site")
    build = tmp_path_factory.mktemp("src")
    # build from a copy so no build/ or egg-info lands in the repo
    import shutil
    src = build / "studio-plugin"
    shutil.copytree(PLUGIN, src)
    proc = subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--no-build-isolation",
                           "--target", str(target), str(src)], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    env = dict(os.environ, PYTHONPATH=str(target))
    return env


def _skelframe(env, *args):
    exe = Path(sys.executable).with_name("skelframe")
    return subprocess.run([str(exe), *map(str, args)], capture_output=True, text=True, env=env, timeout=300)


def test_plugins_lists_the_third_party_stages(installed):
    proc = _skelframe(installed, "plugins")
    assert proc.returncode == 0, proc.stderr
    line = next(l for l in proc.stdout.splitlines() if l.strip().startswith("joints-csv"))
    assert "skelframe-studio-example 0.1.0" in line and "plugin studio_example" in line


def test_a_run_can_select_the_third_party_stage(installed, tmp_path):
    proc = _skelframe(installed, "run", EXAMPLE_MESH, "--head", 148, "-o", tmp_path, "--export", "json,joints-csv")
    assert proc.returncode == 0, proc.stderr
    rows = (tmp_path / "joints.csv").read_text().splitlines()
    doc = json.loads((tmp_path / "skeleton.json").read_text())
    assert rows[0] == "name,parent,label,x,y,z"
    assert len(rows) - 1 == len(doc["joints"])
    assert doc["config"]["export"]["formats"] == ["json", "joints-csv"]


def test_the_studio_template_is_listed_and_names_a_bird(installed, tmp_path):
    proc = _skelframe(installed, "plugins")
    line = next(l for l in proc.stdout.splitlines() if l.strip().startswith("bird"))
    assert "skelframe-studio-example 0.1.0" in line
    proc = _skelframe(installed, "run", EXAMPLE_MESH, "--head", 148, "-o", tmp_path, "--template", "bird",
                      "--export", "json")
    assert proc.returncode == 0, proc.stderr
    doc = json.loads((tmp_path / "skeleton.json").read_text())
    names = [j["name"] for j in doc["joints"]]
    assert doc["template"] == "bird"
    assert {"wing_tip_l", "wing_tip_r", "toe_l", "toe_r", "neck_01", "neck_03", "head"} <= set(names)
    # the wings hang from the chest, the legs from the hips
    by = {j["name"]: j for j in doc["joints"]}
    assert names[by["wing_shoulder_l"]["parent"]] == "chest"
    assert names[by["thigh_r"]["parent"]] == "hips"
    # auto weighs it with the others, and it opted out
    proc = _skelframe(installed, "run", EXAMPLE_MESH, "--head", 148, "-o", tmp_path / "auto", "--export", "json")
    auto = json.loads((tmp_path / "auto" / "skeleton.json").read_text())
    assert auto["template_decision"]["candidates"]["bird"]["score"] == 0.0
    assert auto["template"] == "quadruped"


def test_blocking_the_plugin_by_name(installed, tmp_path):
    env = dict(installed, SKELFRAME_BLOCK_PLUGINS="studio_example")
    proc = _skelframe(env, "plugins")
    assert "joints-csv" not in proc.stdout


def test_the_package_s_own_contract_tests_pass(installed, tmp_path):
    # what a studio's CI does: its tests call skelframe.testing on its stages; run from a
    # copy of the tests alone, so the stages come from the installed package
    import shutil

    shutil.copytree(PLUGIN / "tests", tmp_path / "tests")
    proc = subprocess.run([sys.executable, "-m", "pytest", "-v", "-p", "no:cacheprovider", "-p", "no:dash",
                           "tests"], cwd=tmp_path, capture_output=True, text=True, env=installed, timeout=600)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-2000:]
    for check in ("check_params_round_trip", "check_output_types", "check_deterministic",
                  "check_rejects_nonsense_parameters", "check_bad_input_is_a_clear_error"):
        assert f"test_contract[template:bird-{check}] PASSED" in proc.stdout
    assert "test_contract[exporter:joints-csv-check_deterministic] PASSED" in proc.stdout
