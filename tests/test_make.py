"""The Makefile's set-up: a change of EXTRAS reinstalls, and clean removes what it made."""
from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

pytestmark = pytest.mark.skipif(shutil.which("make") is None, reason="make is not installed")


def _plan(tmp_path, *args) -> str:
    out = subprocess.run(["make", "-n", *args], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    return out.stdout


@pytest.fixture
def venv(tmp_path):
    """A stand-in virtualenv installed with the default extras (test,cholmod,dask)."""
    v = tmp_path / "venv"
    (v / "bin").mkdir(parents=True)
    (v / "bin" / "python").write_text("#!/bin/sh\n")
    (v / "bin" / "python").chmod(0o755)
    (v / ".installed-test-cholmod-dask").touch()
    return v


def test_the_same_extras_do_not_reinstall(tmp_path, venv):
    assert "pip install" not in _plan(tmp_path, "install", f"VENV={venv}")


def test_other_extras_reinstall_and_drop_cholmod(tmp_path, venv):
    plan = _plan(tmp_path, "install", "EXTRAS=test", f"VENV={venv}")
    assert 'pip install -q -e ".[test]"' in plan
    assert "uninstall -q -y cvxopt" in plan


def test_clean_removes_the_virtualenv(tmp_path, venv):
    plan = _plan(tmp_path, "clean", f"VENV={venv}")
    assert str(venv) in plan and "rm -rf" in plan
