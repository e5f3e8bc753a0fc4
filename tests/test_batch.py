"""skelframe batch: rows and statuses, outputs identical to skelframe run, hangs and crashes
isolated, resume, the report page, bad input, and the parent never importing open3d."""
from __future__ import annotations

import base64
import csv
import hashlib
import html.parser
import io
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

from conftest import EXAMPLE_MESH, ROOT
from skelframe.cli import main

#: the parent process of every batch below checks this at its end: 99 = it imported open3d
_PARENT = (
    "import sys\n"
    "from skelframe.cli import main\n"
    "rc = main(sys.argv[1:])\n"
    "sys.exit(99 if 'open3d' in sys.modules else rc)\n"
)
OPEN3D_IN_PARENT = 99


def batch(args, cwd, env=None, timeout=240):
    """``skelframe batch ARGS`` in a fresh process started in ``cwd``."""
    return subprocess.run([sys.executable, "-c", _PARENT, "batch", *map(str, args)], cwd=cwd,
                          env=env, capture_output=True, text=True, timeout=timeout)


def batch_here(args, cwd, monkeypatch, capsys):
    """``skelframe batch ARGS`` in this process (no interpreter to start), in ``cwd``."""
    monkeypatch.chdir(cwd)
    code = main(["batch", *map(str, args)])
    out, err = capsys.readouterr()
    return code, out, err


def rows_of(outdir: Path) -> dict:
    rows = [json.loads(line) for line in (outdir / "results.jsonl").read_text().splitlines()]
    return {r["asset"]: r for r in rows}


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def without_timings(x):
    """A skeleton.json document without what measures time (``timings``, ``seconds_*``)."""
    if isinstance(x, dict):
        return {k: without_timings(v) for k, v in x.items()
                if k != "timings" and not k.startswith("seconds")}
    if isinstance(x, list):
        return [without_timings(v) for v in x]
    return x


@pytest.fixture(scope="module")
def library(tmp_path_factory):
    """A small library, rigged once with 2 workers: two foxes (one in a sub-folder), a corrupt
    STL (read with open3d, in the worker), an empty PLY, a text file and a fox with no head."""
    root = tmp_path_factory.mktemp("library")
    lib = root / "in"
    (lib / "sub").mkdir(parents=True)
    shutil.copy(EXAMPLE_MESH, lib / "fox_a.ply")
    shutil.copy(EXAMPLE_MESH, lib / "sub" / "fox_b.ply")
    shutil.copy(EXAMPLE_MESH, lib / "nohead.ply")
    (lib / "corrupt.stl").write_bytes(EXAMPLE_MESH.read_bytes()[:300])
    (lib / "empty.ply").write_bytes(b"")
    (lib / "notes.txt").write_text("not a mesh\n")
    (root / "heads.json").write_text(json.dumps({"fox_a.ply": 148, "sub/fox_b.ply": "148",
                                                 "corrupt.stl": 1, "empty": 2}))
    t0 = time.perf_counter()
    res = batch(["in", "-o", "out", "--heads", "heads.json", "--workers", 2], cwd=root)
    return root, res, time.perf_counter() - t0


def test_rows_and_statuses(library):
    root, res, _ = library
    assert res.returncode != OPEN3D_IN_PARENT, "the batch's parent process imported open3d"
    assert res.returncode == 1, res.stderr           # some assets failed
    out = root / "out"
    rows = rows_of(out)
    assert sorted(rows) == ["corrupt", "empty", "fox_a", "nohead", "sub__fox_b"]   # no notes.txt
    status = {k: r["status"] for k, r in rows.items()}
    assert status == {"corrupt": "error", "empty": "error", "fox_a": "ok", "nohead": "error",
                      "sub__fox_b": "ok"}
    assert "no head given" in rows["nohead"]["error"] and rows["nohead"]["attempts"] == 0
    assert "empty file" in rows["empty"]["error"]
    assert "corrupt.stl" in rows["corrupt"]["error"]
    for name in ("fox_a", "sub__fox_b"):
        r = rows[name]
        assert r["joints"] == 28 and r["template"] == "quadruped" and r["error"] is None
        assert set(r["timings"]) >= {"load", "endpoints", "field", "graph", "total"}
        assert r["peak_rss_mb"] > 10 and r["wall_seconds"] > 0 and r["attempts"] == 1
        assert sorted(r["outputs"]) == ["preview.png", "skeleton.bvh", "skeleton.json", "skeleton.usda"]
    assert rows["fox_a"]["input_sha256"] == sha256(EXAMPLE_MESH)
    assert rows["empty"]["input_sha256"] == hashlib.sha256(b"").hexdigest()
    assert len({r["config_sha256"] for r in rows.values()}) == 1       # one config for all
    # the CSV holds the same rows
    table = list(csv.DictReader(io.StringIO((out / "results.csv").read_text())))
    assert {r["asset"]: r["status"] for r in table} == status
    assert float(table[2]["time_total"]) > 0 and table[2]["asset"] == "fox_a"
    # not a terminal: one line per finished asset, then the summary
    lines = res.stdout.strip().splitlines()
    assert len(lines) == 6 and all(line.startswith("[") for line in lines[:5]), res.stdout
    assert "2 ok, 3 failed (3 error, 0 timeout)" in lines[-1]
    assert not list(out.glob(".skelframe-batch-*")), "a staging folder was left behind"


def test_outputs_are_those_of_skelframe_run(library, monkeypatch, capsys):
    root, res, _ = library
    monkeypatch.chdir(root)
    assert main(["run", "in/fox_a.ply", "--head", "148", "-o", "ref"]) == 0
    capsys.readouterr()
    for name in ("fox_a", "sub__fox_b"):
        got = root / "out" / name
        assert sorted(p.name for p in got.iterdir()) == sorted(
            [p.name for p in (root / "ref").iterdir()] + [".skelframe-batch.json"])
        for f in ("skeleton.usda", "skeleton.bvh", "preview.png", ".skelframe-outputs.json"):
            if name == "fox_a" or f in ("skeleton.bvh", "preview.png", ".skelframe-outputs.json"):
                assert (got / f).read_bytes() == (root / "ref" / f).read_bytes(), f"{name}/{f}"
    a = json.loads((root / "out" / "fox_a" / "skeleton.json").read_text())
    ref = json.loads((root / "ref" / "skeleton.json").read_text())
    assert without_timings(a) == without_timings(ref)


class _Page(html.parser.HTMLParser):
    VOID = {"img", "meta", "link", "br", "input", "hr"}

    def __init__(self):
        super().__init__()
        self.stack, self.errors, self.srcs, self.hrefs, self.rows = [], [], [], [], 0

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        if "src" in attrs:
            self.srcs.append(attrs["src"])
        if "href" in attrs:
            self.hrefs.append(attrs["href"])
        if tag == "tr" and "data-status" in attrs:
            self.rows += 1
        if tag not in self.VOID:
            self.stack.append(tag)

    def handle_endtag(self, tag):
        if not self.stack or self.stack.pop() != tag:
            self.errors.append(f"unbalanced </{tag}>")


def test_index_html_is_valid_and_self_contained(library):
    from PIL import Image

    root, _, _ = library
    text = (root / "out" / "index.html").read_text(encoding="utf-8")
    assert text.startswith("<!DOCTYPE html>")
    page = _Page()
    page.feed(text)
    page.close()
    assert not page.errors and not page.stack, (page.errors, page.stack)
    assert page.rows == 5
    assert len(page.srcs) == 2                         # the two foxes' thumbnails
    for src in page.srcs:
        assert src.startswith("data:image/png;base64,")
        im = Image.open(io.BytesIO(base64.b64decode(src.split(",", 1)[1])))
        assert 0 < max(im.size) <= 240
    # links only into the batch's own folders (or the inline icon): nothing loaded from outside
    assert all(h == "data:," or (not h.startswith(("http:", "https:", "//", "/")) and ":" not in h)
               for h in page.hrefs), page.hrefs
    assert "http://" not in text and "https://" not in text


def test_resume_skips_unchanged_and_reruns_a_changed_asset(library, tmp_path, monkeypatch, capsys):
    root, _, _ = library
    work = tmp_path / "lib"
    shutil.copytree(root / "in", work / "in")
    shutil.copytree(root / "out", work / "out")
    before = {p.name: p.stat().st_mtime_ns for p in (work / "out" / "fox_a").iterdir()}
    old = rows_of(work / "out")
    # fox_b changes (a comment in its PLY header): a new input hash. A manifest in the input
    # folder names the two foxes as the folder did (same paths, same asset names)
    data = (work / "in" / "sub" / "fox_b.ply").read_bytes()
    first = data.index(b"\n") + 1
    (work / "in" / "sub" / "fox_b.ply").write_bytes(data[:first] + b"comment changed\n" + data[first:])
    (work / "in" / "m.csv").write_text("path,head\nfox_a.ply,148\nsub/fox_b.ply,148\n")
    code, out, err = batch_here(["in/m.csv", "-o", "out", "--resume"], work, monkeypatch, capsys)
    assert code == 0, err
    rows = rows_of(work / "out")
    assert rows["fox_a"]["resumed"] is True and rows["fox_a"]["status"] == "ok"
    assert rows["fox_a"]["timings"] == old["fox_a"]["timings"]
    assert {p.name: p.stat().st_mtime_ns for p in (work / "out" / "fox_a").iterdir()} == before
    assert rows["sub__fox_b"]["resumed"] is False and rows["sub__fox_b"]["status"] == "ok"
    assert rows["sub__fox_b"]["input_sha256"] != old["sub__fox_b"]["input_sha256"]
    assert "resume: 1 unchanged asset skipped" in out
    assert "(1 unchanged, skipped)" in out.strip().splitlines()[-1]


def _plugin_env(tmp_path: Path) -> dict:
    """An environment in which tests/_batch_hooks.py is an installed plugin: a temporary
    distribution whose entry point names it, on PYTHONPATH (parent and workers alike)."""
    site = tmp_path / "site"
    info = site / "skelframe_batch_test_hooks-0.dist-info"
    info.mkdir(parents=True)
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: skelframe-batch-test-hooks\nVersion: 0\n")
    (info / "entry_points.txt").write_text("[skelframe]\nbatch_test_hooks = _batch_hooks\n")
    path = [str(site), str(ROOT / "tests")] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]
    return {**os.environ, "PYTHONPATH": os.pathsep.join(path)}


def test_a_hang_is_killed_at_the_timeout_and_a_crash_retried(tmp_path):
    shutil.copy(EXAMPLE_MESH, tmp_path / "fox.ply")
    pidfile = tmp_path / "hang.pid"
    rows = [{"path": "fox.ply", "head": 148, "set": {"field.name": "test-hang", "field.pidfile": str(pidfile)}},
            {"path": "fox.ply", "head": 148, "set": ["field.name=test-crash"]}]
    (tmp_path / "m.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    t0 = time.perf_counter()
    res = batch(["m.jsonl", "-o", "out", "--workers", 2, "--timeout", 8, "--retries", 1],
                cwd=tmp_path, env=_plugin_env(tmp_path))
    took = time.perf_counter() - t0
    assert res.returncode == 1, res.stderr
    got = rows_of(tmp_path / "out")
    assert got["fox"]["status"] == "timeout" and "timed out after 8 s" in got["fox"]["error"]
    assert got["fox"]["attempts"] == 1                                    # a timeout is not retried
    assert got["fox-2"]["status"] == "error" and "SIGSEGV" in got["fox-2"]["error"]
    assert got["fox-2"]["attempts"] == 2                                  # a crash is, once
    assert not (tmp_path / "out" / "fox").exists() and not (tmp_path / "out" / "fox-2").exists()
    if pidfile.exists():                                                  # the hung worker is gone
        with pytest.raises(ProcessLookupError):
            os.kill(int(pidfile.read_text()), 0)
    assert "1 error, 1 timeout" in res.stdout
    assert took < 60


def test_ctrl_c_keeps_finished_assets_whole(tmp_path):
    import signal

    shutil.copy(EXAMPLE_MESH, tmp_path / "fox.ply")
    rows = [{"path": "fox.ply", "head": 148},
            {"path": "fox.ply", "head": 148, "set": {"field.name": "test-hang"}}]
    (tmp_path / "m.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    # its own process group, which Ctrl-C on a terminal signals as a whole
    proc = subprocess.Popen([sys.executable, "-c", _PARENT, "batch", "m.jsonl", "-o", "out", "--workers", "2"],
                            cwd=tmp_path, env=_plugin_env(tmp_path), start_new_session=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    results = tmp_path / "out" / "results.jsonl"
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and '"ok"' not in (results.read_text() if results.exists() else ""):
        time.sleep(0.1)
    os.killpg(proc.pid, signal.SIGINT)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert err.strip().splitlines()[-1] == "error: interrupted"
    assert list(rows_of(tmp_path / "out")) == ["fox"]                    # what finished, only
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["fox", "index.html", "results.csv",
                                                                      "results.jsonl"]
    record = json.loads((tmp_path / "out" / "fox" / ".skelframe-outputs.json").read_text())
    assert all((tmp_path / "out" / "fox" / f).is_file() for f in record["files"])
    assert (tmp_path / "out" / "fox" / ".skelframe-batch.json").is_file()


def test_fail_fast_stops_at_the_first_failure_quietly(tmp_path, monkeypatch, capsys):
    (tmp_path / "empty.ply").write_bytes(b"")
    shutil.copy(EXAMPLE_MESH, tmp_path / "fox.ply")
    (tmp_path / "m.csv").write_text("path,head\nempty.ply,1\nfox.ply,148\n")
    code, out, err = batch_here(["m.csv", "-o", "out", "--workers", 1, "--fail-fast", "--quiet"],
                                tmp_path, monkeypatch, capsys)
    assert code == 1, err
    assert list(rows_of(tmp_path / "out")) == ["empty"]
    lines = out.strip().splitlines()
    assert len(lines) == 1 and "stopped at the first failure (--fail-fast), 1 not run" in lines[0]
    assert not (tmp_path / "out" / "fox").exists()


def test_the_status_line_on_a_terminal(capsys):
    from skelframe.tools.batch import _Progress

    p = _Progress("tty", total=3, to_run=3)
    p.finished({"asset": "a", "status": "ok", "joints": 3, "template": "none", "wall_seconds": 1.0, "error": None})
    p.finished({"asset": "b", "status": "error", "error": "b.ply: empty file", "wall_seconds": 1.0})
    p.close()
    out = capsys.readouterr().out
    # one line updated in place; a failure is printed above it, the ok asset is not
    assert out.count("\n") == 1 and "[2/3] error   b: b.ply: empty file\n" in out and "[1/3]" not in out
    assert "batch: 2/3 done, 1 failed" in out and "assets/min" in out and "left" in out
    assert out.endswith("\r\x1b[K")


def test_workers_do_not_oversubscribe_the_cores():
    from skelframe.tools.batch import _LocalRunner, _cores, _worker_env

    assert _LocalRunner(_cores(), None).threads == 1         # the default: one thread a worker
    assert _LocalRunner(1, None).threads == _cores()
    env = _worker_env(1)
    assert all(env[k] == "1" for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"))
    # open3d (TBB) ignores those: the worker's import hook limits it once it is imported
    code = ("import sys\nfrom skelframe.tools.batch import _Open3dThreads\n"
            "sys.meta_path.insert(0, _Open3dThreads())\nimport open3d\n"
            "print(open3d.utility.get_max_threads())\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                         env=env)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().splitlines()[-1] == "1"


def _one_error(capsys, args, pattern):
    code = main(["batch", *map(str, args)])
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and lines[0].startswith("error: "), err
    assert pattern in lines[0], lines[0]
    assert "Traceback" not in err


@pytest.mark.parametrize("case", ["outdir-is-a-file", "no-mesh", "bad-head", "bad-json",
                                  "unknown-column", "no-path", "bad-override", "bad-workers",
                                  "foreign-files"])
def test_bad_input_is_one_error_line(case, tmp_path, capsys):
    shutil.copy(EXAMPLE_MESH, tmp_path / "fox.ply")
    out = tmp_path / "out"
    args, pattern = [tmp_path, "-o", out], ""
    if case == "outdir-is-a-file":
        out.write_text("x")
        pattern = "it is a file"
    elif case == "no-mesh":
        (tmp_path / "empty_dir").mkdir()
        args[0], pattern = tmp_path / "empty_dir", "no mesh found"
    elif case == "bad-head":
        (tmp_path / "m.csv").write_text("path,head\nfox.ply,148\nfox.ply,abc\n")
        args[0], pattern = tmp_path / "m.csv", "row 3: head must be a vertex index"
    elif case == "bad-json":
        (tmp_path / "m.jsonl").write_text('{"path": "fox.ply", "head": 148}\n{"path": \n')
        args[0], pattern = tmp_path / "m.jsonl", "line 2: not valid JSON"
    elif case == "unknown-column":
        (tmp_path / "m.csv").write_text("path,hed\nfox.ply,148\n")
        args[0], pattern = tmp_path / "m.csv", "got path, hed"
    elif case == "no-path":
        (tmp_path / "m.jsonl").write_text('{"head": 148}\n')
        args[0], pattern = tmp_path / "m.jsonl", "line 1: no path"
    elif case == "bad-override":
        (tmp_path / "m.jsonl").write_text('{"path": "fox.ply", "head": 148, "set": ["graph.nope=1"]}\n')
        args[0], pattern = tmp_path / "m.jsonl", "line 1: unknown parameter for graph stage"
    elif case == "bad-workers":
        args += ["--workers", 0]
        pattern = "--workers must be at least 1"
    elif case == "foreign-files":
        (out / "fox").mkdir(parents=True)
        (out / "fox" / "mine.txt").write_text("x")
        pattern = "holds files skelframe did not write (mine.txt)"
    _one_error(capsys, args, pattern)
    if case not in ("outdir-is-a-file", "foreign-files"):
        assert not out.exists()                         # nothing made before the checks pass


def test_dask_cluster_gives_the_local_results(library, tmp_path, monkeypatch, capsys):
    pytest.importorskip("distributed", reason="Dask's distributed is not installed (pip install \"skelframe[dask]\")")
    from distributed import LocalCluster

    root, _, _ = library
    (root / "dask.jsonl").write_text('{"path": "in/fox_a.ply", "head": 148}\n'
                                     '{"path": "in/sub/fox_b.ply", "head": 148}\n')
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        code, out, err = batch_here(["dask.jsonl", "-o", tmp_path / "dask", "--scheduler",
                                     cluster.scheduler_address], root, monkeypatch, capsys)
    assert code == 0, err + out
    rows = rows_of(tmp_path / "dask")
    local = rows_of(root / "out")
    for d, l in (("in__fox_a", "fox_a"), ("in__sub__fox_b", "sub__fox_b")):
        assert rows[d]["status"] == "ok" and rows[d]["config_sha256"] == local[l]["config_sha256"]
        assert rows[d]["peak_rss_mb"] > 10
        for f in ("skeleton.usda", "skeleton.bvh", "preview.png", ".skelframe-outputs.json"):
            assert (tmp_path / "dask" / d / f).read_bytes() == (root / "out" / l / f).read_bytes(), f
        a, b = (json.loads((p / "skeleton.json").read_text()) for p in (tmp_path / "dask" / d, root / "out" / l))
        assert without_timings(a) == without_timings(b)
