"""Rig an asset library: ``skelframe batch INPUTS -o OUTDIR``.

Every asset (a mesh and its head) runs the pipeline exactly as ``skelframe run`` would, in a
worker process of its own, and its files land in ``OUTDIR/<asset>/``; the batch writes::

    OUTDIR/<asset>/                    what ``skelframe run MESH --head H -o OUTDIR/<asset>`` writes
    OUTDIR/<asset>/.skelframe-batch.json   the input and config hashes the outputs were made from
    OUTDIR/results.jsonl, results.csv  one row per asset, rewritten (atomically) after each one
    OUTDIR/index.html                  one self-contained page: thumbnails, status, figures

How an asset runs
-----------------
* **One process per task.** Each attempt is a fresh Python interpreter (``subprocess``: fork
  then exec, never a bare fork, after which open3d is known to hang), started with
  ``OMP_NUM_THREADS``, ``OPENBLAS_NUM_THREADS``, ``MKL_NUM_THREADS`` (and the like) set in its
  environment, before numpy loads, to the cores per worker (1 when there are as many workers
  as cores, the default; on a Dask cluster 1), and open3d limited the same way should it be
  imported, so that ``--workers`` processes do not oversubscribe the cores. The parent never
  loads a mesh (so never imports open3d); it builds each asset's pipeline only to check the
  config before any work.
* **A hang or a crash is one row.** A task still running at ``--timeout`` seconds (counted from
  its process start) is killed (SIGKILL) and recorded as ``timeout``; a worker that dies (a
  segfault, the OOM killer) is an ``error`` row; the batch goes on.
* **Retries** (``--retries N``) are for failures that may not repeat: a worker that died, or
  an unexpected exception (an ``internal error``). An input error (a corrupt mesh, a head out of
  range: the one-line errors of ``skelframe run``) is deterministic and a timeout would cost
  another full timeout, so neither is retried.
* **Nothing half-written.** A worker exports into a private staging folder; the parent moves
  the files into ``OUTDIR/<asset>/`` following :mod:`skelframe.outputs` (the folder ends up as
  ``skelframe run`` would leave it) and then writes the hashes. Ctrl-C never cuts that short:
  the batch stops at its next step, kills its running workers, rewrites the tables with what
  finished and exits with status 130.
* **Resume.** ``--resume`` skips an asset whose folder holds every recorded output and whose
  ``.skelframe-batch.json`` has the same input hash (sha256 of the file), config hash (sha256
  of the resolved config: every stage's parameters, defaults included), head and endpoints.

With ``--scheduler ADDRESS`` the same tasks run on a Dask ``distributed`` cluster
(:class:`_DaskRunner`): each Dask task runs the same worker process on its machine and sends
the files back, so the outputs are the ones a local batch writes.
"""
from __future__ import annotations

import copy
import csv
import glob
import hashlib
import io
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path

from ..errors import SkelframeError

__all__ = ["Asset", "BatchOptions", "collect_assets", "read_heads", "read_manifest",
           "asset_config", "resolved_config", "config_hash", "file_hash", "run_task",
           "run_batch", "BatchResult", "write_tables", "summary", "run_from_args",
           "RESULT_COLUMNS", "MARKER"]

#: the file in each asset folder that records what its outputs were made from
MARKER = ".skelframe-batch.json"
#: the per-batch files in OUTDIR (an asset is never named like one of them)
RESULTS_JSONL, RESULTS_CSV, INDEX_HTML = "results.jsonl", "results.csv", "index.html"
#: the columns of results.csv before the timings (``time_<stage>``)
RESULT_COLUMNS = ("asset", "path", "head", "head_vertex", "status", "error", "template", "joints",
                  "input_sha256", "config_sha256", "attempts", "resumed", "wall_seconds",
                  "peak_rss_mb")
#: thread counts set in every worker's environment, before numpy, SciPy or open3d load
_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
                "VECLIB_MAXIMUM_THREADS", "NUMEXPR_NUM_THREADS")
_MANIFEST_KEYS = ("path", "head", "template", "endpoints", "set")
_WORKER_CODE = "from skelframe.tools.batch import _worker_main; _worker_main()"


# ---------------------------------------------------------------------------------------
# what to run
# ---------------------------------------------------------------------------------------
@dataclass
class Asset:
    """One mesh of the batch.

    Attributes
    ----------
    name : str
        Its folder in OUTDIR: the path relative to the input folder without extension,
        ``/`` replaced by ``__``, made unique (``-2``, ``-3`` ...).
    path : str
        The mesh file as the pipeline is given it (what ``skeleton.json`` records).
    head : str or None
        A vertex index or ``x,y,z``, as ``--head`` takes it; None when nothing gave one.
    rel : str
        The path relative to the input folder (what ``--heads`` keys are matched against).
    template, endpoints : str or None
        Per-asset ``--template`` and ``--endpoints`` (from a manifest).
    overrides : list of str
        Per-asset ``KEY=VALUE`` overrides, applied after the batch's ``--set``.
    source : str
        Where the asset came from, for error messages (``manifest.csv row 3``).
    """

    name: str
    path: str
    head: str | None = None
    rel: str = ""
    template: str | None = None
    endpoints: str | None = None
    overrides: list = field(default_factory=list)
    source: str = ""


@dataclass
class BatchOptions:
    """How :func:`run_batch` runs.

    Attributes
    ----------
    outdir : Path
    workers : int
        Worker processes running at once.
    timeout : float or None
        Seconds per attempt, from its process start; None: no limit.
    retries : int
        Further attempts for an asset whose worker died or hit an internal error.
    resume, fail_fast : bool
    progress : str
        ``"tty"`` (one status line updated in place), ``"lines"`` (one line per finished
        asset) or ``"quiet"`` (the summary only).
    scheduler : str or None
        A Dask scheduler address; None runs local worker processes.
    """

    outdir: Path
    workers: int = 1
    timeout: float | None = 600.0
    retries: int = 0
    resume: bool = False
    fail_fast: bool = False
    progress: str = "quiet"
    scheduler: str | None = None


def _check_head(value, where: str) -> str | None:
    """``value`` (an int, ``"123"``, ``"x,y,z"`` or a list of 3 numbers) as a ``--head`` string;
    None for an empty value. The range is checked by the worker, which has the mesh."""
    if value is None or (isinstance(value, str) and not value.strip()):
        return None
    if isinstance(value, bool):
        raise SkelframeError(f"{where}: head must be a vertex index or a point x,y,z, got {value!r}")
    if isinstance(value, int):
        return str(value)
    if isinstance(value, (list, tuple)):
        if len(value) == 3 and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in value):
            return ",".join(repr(float(x)) for x in value)
        raise SkelframeError(f"{where}: head must be a vertex index or a point x,y,z, got {value!r}")
    text = str(value).strip()
    if text.lower() == "auto":
        return "auto"
    parts = [p.strip() for p in text.split(",")]
    try:
        if len(parts) == 1:
            int(parts[0])
        elif len(parts) == 3:
            [float(p) for p in parts]
        else:
            raise ValueError
    except ValueError:
        raise SkelframeError(f"{where}: head must be a vertex index or a point x,y,z, "
                             f"got {text!r}") from None
    return text


def _is_mesh_name(name: str) -> bool:
    from ..meshio import SUPPORTED_EXTENSIONS

    return not name.startswith(".") and os.path.splitext(name)[1].lower() in SUPPORTED_EXTENSIONS


def _asset_names(rels: list[str]) -> list[str]:
    """Folder names from relative paths: no extension, ``/`` → ``__``, unique (case-blind)."""
    taken = {n.casefold() for n in (RESULTS_JSONL, RESULTS_CSV, INDEX_HTML)}
    names = []
    for rel in rels:
        stem = os.path.splitext(rel.replace("\\", "/"))[0]
        base = "__".join(p for p in stem.split("/") if p not in ("", ".")) or "asset"
        base = base.replace("..", "_")
        if base.startswith("."):
            base = "_" + base[1:]
        name, k = base, 1
        while name.casefold() in taken:
            k += 1
            name = f"{base}-{k}"
        taken.add(name.casefold())
        names.append(name)
    return names


def _glob_base(pattern: str) -> str:
    """The folder part of a glob before its first wildcard."""
    parts = Path(pattern).parts
    keep = []
    for p in parts:
        if glob.has_magic(p):
            break
        keep.append(p)
    return str(Path(*keep)) if keep else "."


def _rel(path: str, base: str) -> str | None:
    """``path`` relative to the folder ``base`` (posix), or None when it is outside."""
    rel = os.path.relpath(os.path.abspath(path), os.path.abspath(base))
    return None if rel == ".." or rel.startswith("../") else Path(rel).as_posix()


def read_manifest(path: str | Path) -> list[Asset]:
    """The assets of a CSV or JSONL manifest.

    Each row has a ``path`` (relative paths are taken from the manifest's folder) and
    optionally ``head`` (an index or ``x,y,z``), ``template``, ``endpoints`` and ``set``
    (``KEY=VALUE`` overrides: a ``;``-separated string in CSV; in JSONL a list of such
    strings or an object ``{"graph.sigma": 0.01}``).

    Raises
    ------
    SkelframeError
        An unreadable manifest or a bad row (no path, an unknown column, a malformed head
        or override), naming the row.
    """
    p = Path(path)
    text = _read_text(p, "manifest")
    rows: list[tuple[str, dict]] = []
    if p.suffix.lower() == ".csv":
        reader = csv.DictReader(io.StringIO(text))
        cols = [c.strip() for c in (reader.fieldnames or [])]
        bad = [c for c in cols if c not in _MANIFEST_KEYS]
        if "path" not in cols or bad:
            raise SkelframeError(f"manifest {p}: the header must name a path column and may name "
                                 f"{', '.join(_MANIFEST_KEYS[1:])}; got {', '.join(cols) or 'nothing'}")
        for i, row in enumerate(reader, start=2):
            if None in row:
                raise SkelframeError(f"manifest {p} row {i}: more cells than columns")
            row = {k.strip(): (v or "").strip() for k, v in row.items()}
            if not any(row.values()):
                continue
            if row.get("set"):
                row["set"] = [s.strip() for s in row["set"].split(";") if s.strip()]
            rows.append((f"manifest {p} row {i}", {k: v for k, v in row.items() if v != ""}))
    else:
        for i, line in enumerate(text.splitlines(), start=1):
            if not line.strip():
                continue
            where = f"manifest {p} line {i}"
            try:
                row = json.loads(line)
            except json.JSONDecodeError as exc:
                raise SkelframeError(f"{where}: not valid JSON ({exc.msg})") from None
            if not isinstance(row, dict):
                raise SkelframeError(f"{where}: must be a JSON object with a path, got {type(row).__name__}")
            bad = sorted(set(row) - set(_MANIFEST_KEYS))
            if bad:
                raise SkelframeError(f"{where}: unknown key(s) {', '.join(bad)}; "
                                     f"a row takes {', '.join(_MANIFEST_KEYS)}")
            rows.append((where, row))
    assets, rels = [], []
    paths = []
    for where, row in rows:
        mesh = row.get("path")
        if not isinstance(mesh, str) or not mesh.strip():
            raise SkelframeError(f"{where}: no path")
        mesh = mesh.strip()
        paths.append(mesh if os.path.isabs(mesh) else str(p.parent / mesh))
    base = str(p.parent)
    if any(_rel(q, base) is None for q in paths):
        base = os.path.commonpath([os.path.dirname(os.path.abspath(q)) for q in paths])
    for (where, row), mesh in zip(rows, paths):
        for key in ("template", "endpoints"):
            if key in row and not isinstance(row[key], str):
                raise SkelframeError(f"{where}: {key} must be a string, got {row[key]!r}")
        overrides = row.get("set", [])
        if isinstance(overrides, dict):
            overrides = [f"{k}={_literal(v, where)}" for k, v in overrides.items()]
        if not isinstance(overrides, list) or not all(isinstance(s, str) for s in overrides):
            raise SkelframeError(f"{where}: set must be a list of KEY=VALUE strings or an object")
        assets.append(Asset(name="", path=mesh, head=_check_head(row.get("head"), where),
                            template=row.get("template"), endpoints=row.get("endpoints"),
                            overrides=list(overrides), source=where))
        rels.append(_rel(mesh, base))
    for a, rel, name in zip(assets, rels, _asset_names(rels)):
        a.rel, a.name = rel, name
    return assets


def _literal(value, where: str) -> str:
    """A JSON value as the TOML literal ``--set`` parses."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float, str)) or (isinstance(value, list) and
                                                all(isinstance(v, (int, float, str)) for v in value)):
        return json.dumps(value)
    raise SkelframeError(f"{where}: set values must be numbers, strings, booleans or lists, got {value!r}")


def _read_text(p: Path, what: str) -> str:
    """The UTF-8 text of a manifest or heads file (a byte-order mark allowed), or one line."""
    try:
        return p.read_text(encoding="utf-8-sig")
    except OSError as exc:
        raise SkelframeError(f"cannot read {what} {p}: {exc.strerror or exc}") from None
    except UnicodeDecodeError:
        raise SkelframeError(f"{what} {p} is not UTF-8 text") from None


def read_heads(path: str | Path) -> dict[str, str]:
    """``--heads FILE``: file names to heads, from JSON (``{"fox.ply": 148}``, or a list of
    ``{"path": ..., "head": ...}``) or CSV (a header naming ``path``, ``file`` or ``name``,
    and ``head``). A key is matched against each asset's path relative to the input folder,
    then its file name, then its name without extension."""
    p = Path(path)
    text = _read_text(p, "heads file")
    pairs: list[tuple[str, object, str]] = []
    if p.suffix.lower() == ".csv":
        reader = csv.DictReader(io.StringIO(text))
        cols = [c.strip() for c in (reader.fieldnames or [])]
        key = next((c for c in ("path", "file", "name") if c in cols), None)
        if key is None or "head" not in cols:
            raise SkelframeError(f"heads file {p}: the header must name a path (or file, name) "
                                 f"column and a head column; got {', '.join(cols) or 'nothing'}")
        for i, row in enumerate(reader, start=2):
            row = {k.strip(): (v or "").strip() for k, v in row.items() if k is not None}
            if row.get(key):
                pairs.append((row[key], row.get("head"), f"heads file {p} row {i}"))
    else:
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise SkelframeError(f"heads file {p} is not valid JSON ({exc.msg}, line {exc.lineno}); "
                                 f"use an object {{\"file.ply\": 148}} or a CSV file") from None
        if isinstance(data, dict):
            pairs = [(k, v, f"heads file {p} entry {k!r}") for k, v in data.items()]
        elif isinstance(data, list) and all(isinstance(r, dict) for r in data):
            for i, r in enumerate(data):
                k = r.get("path", r.get("file", r.get("name")))
                if not isinstance(k, str):
                    raise SkelframeError(f"heads file {p} item {i}: no path")
                pairs.append((k, r.get("head"), f"heads file {p} item {i}"))
        else:
            raise SkelframeError(f"heads file {p}: expected an object {{\"file.ply\": 148}} "
                                 f"or a list of {{\"path\", \"head\"}}")
    out = {}
    for k, v, where in pairs:
        head = _check_head(v, where)
        if head is not None:
            out[Path(k.replace("\\", "/")).as_posix()] = head
    return out


def collect_assets(inputs: str, heads: dict[str, str] | None = None,
                   outdir: str | Path | None = None) -> tuple[list[Asset], list[str]]:
    """The assets of ``INPUTS``: a folder (every mesh in it, recursively, hidden files and
    ``outdir`` left out), a mesh file, a glob, or a manifest (``.csv``, ``.jsonl``).

    Returns
    -------
    assets : list of Asset
    unused : list of str
        ``heads`` keys that matched no asset (for a warning).
    """
    p = Path(inputs)
    skip = Path(outdir).resolve() if outdir is not None else None
    if p.is_dir():
        found = []
        for root, dirs, files in os.walk(p):
            here = Path(root)
            dirs[:] = sorted(d for d in dirs if not d.startswith(".") and (here / d).resolve() != skip)
            found += [here / f for f in files if _is_mesh_name(f) and (here / f).is_file()]
        rels = sorted(Path(os.path.relpath(f, p)).as_posix() for f in found)
        assets = [Asset(name=n, path=str(p / r), rel=r, source=str(p / r))
                  for r, n in zip(rels, _asset_names(rels))]
    elif p.is_file() and p.suffix.lower() in (".csv", ".jsonl"):
        assets = read_manifest(p)
    elif p.is_file():
        if not _is_mesh_name(p.name):
            from ..meshio import SUPPORTED_EXTENSIONS
            raise SkelframeError(f"{p}: not a folder, a manifest (.csv, .jsonl) or a mesh "
                                 f"({' '.join(SUPPORTED_EXTENSIONS)})")
        assets = [Asset(name=_asset_names([p.name])[0], path=str(p), rel=p.name, source=str(p))]
    elif glob.has_magic(str(inputs)):
        base = _glob_base(str(inputs))
        matches = sorted(m for m in glob.glob(str(inputs), recursive=True)
                         if _is_mesh_name(os.path.basename(m)) and os.path.isfile(m))
        rels = [_rel(m, base) or Path(m).name for m in matches]
        assets = [Asset(name=n, path=m, rel=r, source=m) for m, r, n in zip(matches, rels, _asset_names(rels))]
    else:
        raise SkelframeError(f"{inputs}: no such folder, manifest, mesh or glob")
    if not assets:
        raise SkelframeError(f"no mesh found in {inputs} (extensions "
                             f"{' '.join(_exts())}; hidden files are skipped)")
    used = set()
    for a in assets:
        if a.head is None and heads:
            for key in (a.rel, Path(a.rel).name, Path(a.rel).stem):
                if key in heads:
                    a.head = heads[key]
                    used.add(key)
                    break
    unused = sorted(set(heads or {}) - used)
    return assets, unused


def _exts():
    from ..meshio import SUPPORTED_EXTENSIONS
    return SUPPORTED_EXTENSIONS


# ---------------------------------------------------------------------------------------
# configs and hashes
# ---------------------------------------------------------------------------------------
def asset_config(base: dict, overrides: list[str], asset: Asset, registry) -> dict:
    """The config ``skelframe run --config ... --template T --set ... --endpoints E`` would
    build for ``asset`` (the manifest's ``set`` applied after the batch's ``--set``).
    Given endpoints select the vertex detector; their ids are resolved by the worker."""
    from ..config import apply_overrides, merge

    config = copy.deepcopy(base)
    if asset.template is not None:
        config = merge(config, {"template": {"name": asset.template}})
    config = apply_overrides(config, list(overrides) + list(asset.overrides))
    spec = asset.endpoints
    given = spec is not None and spec.strip() != "auto"
    if spec is not None and not given:
        config = merge(config, {"endpoints": {"name": "auto"}})
    if given:
        config = merge(config, {"endpoints": {"name": registry.vertex_detector()}})
    return config


def resolved_config(pipe) -> dict:
    """Every table of ``pipe``'s config with each stage's parameters, defaults included
    (for ``name = "auto"``: every candidate's), and the export formats: what a run's outputs
    depend on, besides the mesh, the head and the installed code."""
    from ..config import STAGE_TABLES
    from ..jsonable import to_jsonable

    reg = pipe.registry
    out: dict = {}
    for kind in STAGE_TABLES:
        table = copy.deepcopy(pipe.config[kind])
        name = table.pop("name")
        if name in ("auto", "none") and name not in reg.names(kind):   # the pipeline's own words
            out[kind] = {"name": name}
            if name == "auto":   # each candidate with the parameters it would run with
                out[kind]["candidates"] = {n: reg.create(kind, n, table.get(n, {})).get_params()
                                           for n in reg.names(kind)}
        else:
            out[kind] = {"name": name, **reg.create(kind, name, table).get_params()}
    out["export"] = {"formats": list(pipe.export_formats),
                     **{f: reg.create("exporter", f, pipe.config["export"].get(f, {})).get_params()
                        for f in pipe.export_formats}}
    return to_jsonable(out)


def config_hash(resolved: dict) -> str:
    """sha256 of the canonical JSON of a :func:`resolved_config`."""
    text = json.dumps(resolved, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def file_hash(path: str | Path) -> str | None:
    """sha256 of a file's bytes, or None when it cannot be read (the worker says why)."""
    h = hashlib.sha256()
    try:
        with open(path, "rb") as fh:
            for chunk in iter(lambda: fh.read(1 << 20), b""):
                h.update(chunk)
    except OSError:
        return None
    return h.hexdigest()


# ---------------------------------------------------------------------------------------
# the worker: one asset, in a process of its own
# ---------------------------------------------------------------------------------------
def run_task(task: dict) -> dict:
    """Run one asset as ``skelframe run`` would and export into ``task["out"]``.

    Parameters
    ----------
    task : dict
        ``path`` (the mesh), ``head`` (as ``--head``), ``endpoints`` (as ``--endpoints``, or
        None), ``config`` (from :func:`asset_config`), ``out`` (a folder to create).

    Returns
    -------
    dict
        ``status`` (``ok`` or ``error``), ``error`` (one line or None), ``retry`` (whether
        another attempt may do better), ``template``, ``joints``, ``timings``, ``outputs``
        (file names) and ``peak_rss_mb`` (this process's peak resident memory).
    """
    row = {"status": "error", "error": None, "retry": False, "template": None, "joints": None,
           "timings": {}, "outputs": []}
    try:
        result, files, head = _rig(task)
        row.update(status="ok", head_vertex=head,
                   template=result.skeleton.template, joints=int(result.skeleton.n_joints),
                   timings=dict(result.timings), outputs=sorted(Path(f).name for f in files))
    except SkelframeError as exc:
        row["error"] = _one_line(str(exc))
    except MemoryError:
        row.update(error="out of memory", retry=True)
    except Exception as exc:  # a bug or an unexpected failure: one line, and worth a retry
        row.update(error=_one_line(f"internal error ({type(exc).__name__}: {exc})"), retry=True)
    row["peak_rss_mb"] = _peak_rss_mb()
    return row


def _one_line(text: str, limit: int = 500) -> str:
    text = " ".join(text.split())
    return text if len(text) <= limit else text[:limit - 3] + "..."


def _rig(task: dict):
    """The steps of ``skelframe run`` for one asset: config, mesh, head, run, export; returns
    the result, the files written and the head vertex the run started from."""
    from ..meshio import load_mesh
    from ..picking import named_endpoints, resolve_head
    from ..pipeline import Pipeline

    pipe = Pipeline(task["config"])
    t0 = time.perf_counter()
    mesh = load_mesh(task["path"])
    load_s = time.perf_counter() - t0
    head = resolve_head(mesh, task["head"])
    spec = task.get("endpoints")
    if spec is not None and spec.strip() != "auto":
        pipe = Pipeline(named_endpoints(pipe.config, mesh, spec, pipe.registry), registry=pipe.registry)
    result = pipe.run(mesh, head, load_seconds=load_s)
    files = pipe.export(result, task["out"])
    if head == "auto":         # the vertex the run started from: the one the head stage found
        head = result.info["head"]["vertex"]
    return result, files, int(head)


def _peak_rss_mb() -> float | None:
    try:
        import resource
    except ImportError:  # not on this platform
        return None
    kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return round(kb / (1024 * 1024 if sys.platform == "darwin" else 1024), 1)


class _Open3dThreads:
    """An import hook: when open3d is first imported, limit it to ``OMP_NUM_THREADS`` threads
    (open3d uses TBB, which ignores that variable). Importing open3d costs about a second, so
    the worker does not import it unless the asset needs it."""

    def find_spec(self, name, path=None, target=None):
        if name != "open3d":
            return None
        import importlib.util

        sys.meta_path.remove(self)
        spec = importlib.util.find_spec(name)
        loader = getattr(spec, "loader", None)
        if loader is None or not hasattr(loader, "exec_module"):
            return spec
        run = loader.exec_module

        def exec_module(module):
            run(module)
            try:
                module.utility.set_max_threads(max(1, int(os.environ.get("OMP_NUM_THREADS", "1"))))
            except Exception:  # an open3d without the setting, a bad value: its default then
                pass

        loader.exec_module = exec_module
        return spec


def _worker_main() -> None:
    """Entry point of a worker process: ``python -c ... TASK.json``; writes ``result.json``
    beside the task file (atomically), whatever happens short of the process dying."""
    from ..atomic import write_text_atomic

    sys.meta_path.insert(0, _Open3dThreads())
    task_file = Path(sys.argv[-1])
    task = json.loads(task_file.read_text(encoding="utf-8"))
    row = run_task(task)
    write_text_atomic(task_file.with_name("result.json"), json.dumps(row))


def _worker_env(threads: int = 1) -> dict:
    """This process's environment with the thread counts of numpy's BLAS, OpenMP and the
    like set to ``threads``."""
    env = dict(os.environ)
    env.update({k: str(max(1, int(threads))) for k in _THREAD_VARS})
    return env


def _launch(jobdir: Path, task: dict, threads: int = 1) -> subprocess.Popen:
    """Start a worker process on ``task`` (written to ``jobdir/task.json``) with ``threads``
    threads; its output goes to ``jobdir/log.txt``."""
    from ..atomic import write_text_atomic

    jobdir.mkdir(parents=True, exist_ok=True)
    write_text_atomic(jobdir / "task.json", json.dumps(task))
    cwd = task.get("cwd")
    with open(jobdir / "log.txt", "wb") as log:
        return subprocess.Popen([sys.executable, "-c", _WORKER_CODE, str(jobdir / "task.json")],
                                stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT,
                                env=_worker_env(threads), cwd=cwd if cwd and os.path.isdir(cwd) else None)


def _outcome(returncode: int, jobdir: Path) -> dict:
    """The worker's row, or an error row for a worker that died without one."""
    try:
        return json.loads((jobdir / "result.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        pass
    if returncode < 0:
        try:
            sig = signal.Signals(-returncode).name
        except ValueError:
            sig = f"signal {-returncode}"
        why = f"the worker process died ({sig})"
    else:
        why = f"the worker process exited with status {returncode} without a result"
        tail = _last_line(jobdir / "log.txt")
        if tail:
            why += f": {tail}"
    return {"status": "error", "error": why, "retry": True, "template": None, "joints": None,
            "timings": {}, "outputs": [], "peak_rss_mb": None}


def _last_line(path: Path) -> str:
    try:
        lines = [x.strip() for x in path.read_text(encoding="utf-8", errors="replace").splitlines()]
    except OSError:
        return ""
    lines = [x for x in lines if x]
    return lines[-1][:300] if lines else ""


@dataclass
class _Job:
    index: int
    asset: Asset
    task: dict
    attempt: int = 0
    jobdir: Path | None = None
    proc: subprocess.Popen | None = None
    started: float = 0.0
    future: object = None


class _LocalRunner:
    """Worker processes on this machine, one per task, at most ``workers`` at once."""

    def __init__(self, workers: int, timeout: float | None):
        self.capacity = workers
        self.threads = max(1, _cores() // workers)
        self.timeout = timeout
        self.running: list[_Job] = []

    def start(self, job: _Job) -> None:
        job.task["out"] = str(job.jobdir / "out")
        job.started = time.monotonic()
        job.proc = _launch(job.jobdir, job.task, self.threads)
        self.running.append(job)

    def poll(self, wait: float) -> list[tuple[_Job, dict, float]]:
        """Finished jobs as ``(job, row, wall seconds)``; kills those past the timeout."""
        deadline = time.monotonic() + wait
        while True:
            done = []
            now = time.monotonic()
            for job in list(self.running):
                rc = job.proc.poll()
                if rc is None and self.timeout and now - job.started > self.timeout:
                    _kill(job.proc)
                    row = {"status": "timeout", "error": f"timed out after {self.timeout:g} s (killed)",
                           "retry": False, "template": None, "joints": None, "timings": {},
                           "outputs": [], "peak_rss_mb": None}
                    done.append((job, row, now - job.started))
                elif rc is not None:
                    done.append((job, _outcome(rc, job.jobdir), now - job.started))
            for job, _, _ in done:
                self.running.remove(job)
            if done or time.monotonic() >= deadline or not self.running:
                return done
            time.sleep(0.02)

    def stop(self) -> None:
        for job in self.running:
            _kill(job.proc)
        self.running = []


def _kill(proc: subprocess.Popen) -> None:
    try:
        proc.kill()
    except OSError:
        pass
    proc.wait()


def _remote_task(task: dict, timeout: float | None) -> dict:
    """What a Dask worker runs: the same worker process, in a temporary folder of its machine;
    returns ``{"row", "wall", "files": {name: bytes}}`` (the exported files)."""
    root = Path(tempfile.mkdtemp(prefix="skelframe-batch-"))
    try:
        task = {**task, "out": str(root / "out")}
        t0 = time.monotonic()
        proc = _launch(root, task)
        try:
            proc.wait(timeout=timeout or None)
        except subprocess.TimeoutExpired:
            _kill(proc)
            row = {"status": "timeout", "error": f"timed out after {timeout:g} s (killed)",
                   "retry": False, "template": None, "joints": None, "timings": {},
                   "outputs": [], "peak_rss_mb": None}
            return {"row": row, "wall": time.monotonic() - t0, "files": {}}
        row = _outcome(proc.returncode, root)
        out = root / "out"
        files = {}
        if row.get("status") == "ok" and out.is_dir():
            files = {f.name: f.read_bytes() for f in out.iterdir() if f.is_file()}
        return {"row": row, "wall": time.monotonic() - t0, "files": files}
    finally:
        shutil.rmtree(root, ignore_errors=True)


class _DaskRunner:
    """The same tasks on a Dask ``distributed`` cluster (``--scheduler ADDRESS``)."""

    def __init__(self, address: str, timeout: float | None):
        try:
            from distributed import Client
        except ImportError:
            raise SkelframeError("--scheduler needs Dask's distributed package: "
                                 "pip install \"skelframe[dask]\"") from None
        try:
            self.client = Client(address, timeout=30, set_as_default=False)
        except (OSError, TimeoutError, ValueError) as exc:
            raise SkelframeError(f"cannot reach the Dask scheduler at {address}: {exc}") from None
        workers = self.client.scheduler_info().get("workers", {})
        self.capacity = max(1, sum(int(w.get("nthreads", 1)) for w in workers.values())) * 2
        self.timeout = timeout
        self.running: list[_Job] = []

    def start(self, job: _Job) -> None:
        job.task["out"] = None
        job.started = time.monotonic()
        job.future = self.client.submit(_remote_task, job.task, self.timeout, pure=False,
                                        key=f"skelframe-batch-{job.index}-{job.attempt}-{os.urandom(4).hex()}")
        self.running.append(job)

    def poll(self, wait: float) -> list[tuple[_Job, dict, float]]:
        deadline = time.monotonic() + wait
        while self.running and not any(j.future.done() for j in self.running) \
                and time.monotonic() < deadline:
            time.sleep(0.02)
        done = []
        for job in [j for j in self.running if j.future.done()]:
            self.running.remove(job)
            try:
                res = job.future.result()
            except Exception as exc:  # a lost worker, a scheduler error: worth another attempt
                row = {"status": "error", "error": _one_line(f"dask: {type(exc).__name__}: {exc}"), "retry": True,
                       "template": None, "joints": None, "timings": {}, "outputs": [], "peak_rss_mb": None}
                done.append((job, row, time.monotonic() - job.started))
                continue
            out = job.jobdir / "out"
            out.mkdir(parents=True, exist_ok=True)
            for name, data in res["files"].items():
                (out / name).write_bytes(data)
            done.append((job, res["row"], res["wall"]))
        return done

    def stop(self) -> None:
        for job in self.running:
            job.future.cancel()
        self.running = []
        if self.client is not None:
            self.client.close()
            self.client = None


# ---------------------------------------------------------------------------------------
# the batch
# ---------------------------------------------------------------------------------------
@dataclass
class BatchResult:
    """What :func:`run_batch` did: ``rows`` in asset order, and how it ended."""

    rows: list
    total: int
    seconds: float
    interrupted: bool = False
    stopped: bool = False       # --fail-fast stopped it

    @property
    def failed(self) -> int:
        return sum(r["status"] != "ok" for r in self.rows)


class _Progress:
    """The batch's own progress on stdout: a status line (terminal), a line per asset, or
    nothing but the summary."""

    def __init__(self, mode: str, total: int, to_run: int):
        self.mode, self.total, self.to_run = mode, total, to_run
        self.t0 = time.monotonic()
        self.done = self.failed = self.run_done = 0

    def finished(self, row: dict, ran: bool = True, line: bool = True) -> None:
        """Count ``row``; ``ran``: a task of this batch finished (not a resumed asset, nor
        one without a head); ``line``: print its line (in ``lines`` mode; on a terminal, the
        failures only)."""
        self.done += 1
        self.failed += row["status"] != "ok"
        self.run_done += ran
        if line and (self.mode == "lines" or (self.mode == "tty" and row["status"] != "ok")):
            detail = (f"{row['joints']} joints, {row['template']}, {row['wall_seconds']:.1f} s"
                      if row["status"] == "ok" else row["error"])
            clear = "\r\x1b[K" if self.mode == "tty" else ""   # a terminal: above the status line
            print(f"{clear}[{self.done}/{self.total}] {row['status']:<7} {row['asset']}: {detail}",
                  flush=True)
        self.status()

    def status(self) -> None:
        if self.mode != "tty":
            return
        elapsed = time.monotonic() - self.t0
        line = f"batch: {self.done}/{self.total} done, {self.failed} failed"
        if self.run_done and elapsed > 0:
            rate = self.run_done / elapsed * 60
            left = self.to_run - self.run_done
            line += f", {rate:.1f} assets/min" + (f", about {_duration(left / rate * 60)} left" if left else "")
        print(f"\r\x1b[K{line}", end="", flush=True)

    def close(self) -> None:
        if self.mode == "tty":
            print("\r\x1b[K", end="", flush=True)


def _duration(s: float) -> str:
    return f"{s:.0f} s" if s < 90 else f"{s / 60:.0f} min"


class _Interrupt:
    """Ctrl-C sets a flag that the batch's loop checks, so that no file move is cut short."""

    def __init__(self):
        self.hit = False
        self._old = None

    def __enter__(self):
        import threading

        if threading.current_thread() is threading.main_thread():
            self._old = signal.signal(signal.SIGINT, self._handle)
        return self

    def _handle(self, signum, frame):
        self.hit = True

    def __exit__(self, *exc):
        if self._old is not None:
            signal.signal(signal.SIGINT, self._old)
        return False


def _row(asset: Asset, input_sha: str | None, config_sha: str) -> dict:
    return {"asset": asset.name, "path": asset.path, "head": asset.head, "head_vertex": None,
            "status": "error", "error": None, "template": None, "joints": None, "input_sha256": input_sha,
            "config_sha256": config_sha, "attempts": 0, "resumed": False, "wall_seconds": None,
            "peak_rss_mb": None, "timings": {}, "outputs": []}


def _marker_doc(asset: Asset, row: dict) -> dict:
    from .. import __version__

    return {"schema": "skelframe.batch-asset", "version": 1, "skelframe": __version__,
            "path": asset.path, "head": asset.head, "endpoints": asset.endpoints,
            "input_sha256": row["input_sha256"], "config_sha256": row["config_sha256"], "row": row}


def _unchanged(folder: Path, asset: Asset, input_sha, config_sha) -> dict | None:
    """The recorded row when ``folder`` holds complete outputs made from the same input,
    config, head and endpoints; else None."""
    from ..outputs import RECORD

    try:
        doc = json.loads((folder / MARKER).read_text(encoding="utf-8"))
        files = json.loads((folder / RECORD).read_text(encoding="utf-8"))["files"]
        row = doc["row"]
    except (OSError, ValueError, KeyError, TypeError):
        return None
    same = (input_sha is not None and doc.get("input_sha256") == input_sha
            and doc.get("config_sha256") == config_sha and doc.get("head") == asset.head
            and doc.get("endpoints") == asset.endpoints and row.get("status") == "ok")
    if not same or not files or not all((folder / f).is_file() for f in files):
        return None
    return row


def _foreign(folder: Path, known) -> list[str]:
    from ..outputs import owned_files

    if not folder.is_dir():
        return []
    owned = owned_files(folder, known)
    return sorted(p.name for p in folder.iterdir() if not p.name.startswith(".") and p.name not in owned)


def _publish(staged: Path, target: Path, known) -> None:
    """Move a worker's exported files into ``target`` as ``Pipeline.export`` would have."""
    from ..outputs import RECORD, publish

    (staged / RECORD).unlink(missing_ok=True)
    foreign = _foreign(target, known)
    if foreign:
        raise SkelframeError(f"output folder {target} holds files skelframe did not write "
                             f"({', '.join(foreign[:3])})")
    target.mkdir(parents=True, exist_ok=True)
    publish(staged, target, known)


def write_tables(outdir: Path, rows: list[dict]) -> None:
    """``results.jsonl`` and ``results.csv``, each written atomically."""
    from ..atomic import write_text_atomic

    write_text_atomic(outdir / RESULTS_JSONL, "".join(json.dumps(r, allow_nan=False) + "\n" for r in rows))
    from ..config import STAGE_TABLES

    order = ("load", *STAGE_TABLES, "total")        # the order the pipeline runs; others after
    keys = {k for r in rows for k in r.get("timings", {})}
    timing_cols = [k for k in order if k in keys] + sorted(keys - set(order))
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(list(RESULT_COLUMNS) + [f"time_{k}" for k in timing_cols])
    for r in rows:
        cells = [_cell(r.get(c)) for c in RESULT_COLUMNS]
        w.writerow(cells + [_cell(r.get("timings", {}).get(k)) for k in timing_cols])
    write_text_atomic(outdir / RESULTS_CSV, buf.getvalue())


def _cell(v) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    return str(v)


def run_batch(assets: list[Asset], opts: BatchOptions, base_config: dict | None = None,
              overrides: list[str] | tuple = ()) -> BatchResult:
    """Rig every asset; see the module's docstring for how.

    Parameters
    ----------
    assets : list of Asset
        From :func:`collect_assets`.
    opts : BatchOptions
    base_config : dict, optional
        The ``--config`` file's tables.
    overrides : list of str
        The batch's ``--set KEY=VALUE`` items.

    Returns
    -------
    BatchResult

    Raises
    ------
    SkelframeError
        Before any work: a bad config (naming the asset whose overrides made it), an output
        folder that cannot be written, an asset folder holding files skelframe did not write.
    KeyboardInterrupt
        After Ctrl-C, once the finished assets are in place and the tables rewritten.
    """
    from ..pipeline import Pipeline, ensure_writable_dir
    from ..registry import get_registry

    outdir = Path(opts.outdir)
    ensure_writable_dir(outdir, create=False)
    registry = get_registry()
    base_config = base_config or {}
    # every config is checked, and hashed, before any work
    pipes: dict[str, tuple[dict, str]] = {}
    plans = []
    for a in assets:
        try:
            config = asset_config(base_config, list(overrides), a, registry)
            key = json.dumps(config, sort_keys=True, default=str)
            if key not in pipes:
                pipes[key] = (config, config_hash(resolved_config(Pipeline(config, registry=registry))))
        except SkelframeError as exc:
            raise type(exc)(f"{a.source}: {exc}" if a.overrides or a.template or a.endpoints else str(exc)) from None
        plans.append(pipes[key])
    known = Pipeline(plans[0][0], registry=registry).output_names() if plans else []
    for a in assets:
        foreign = _foreign(outdir / a.name, known)
        if foreign:
            raise SkelframeError(f"output folder {outdir / a.name} (asset {a.path}) holds files "
                                 f"skelframe did not write ({', '.join(foreign[:3])}); choose another "
                                 f"OUTDIR or move them")

    # a scheduler that cannot be reached is bad input too: before OUTDIR is made
    runner = (_DaskRunner(opts.scheduler, opts.timeout) if opts.scheduler
              else _LocalRunner(opts.workers, opts.timeout))
    try:
        return _run_jobs(assets, plans, opts, runner, known)
    finally:
        runner.stop()


def _run_jobs(assets, plans, opts: BatchOptions, runner, known) -> BatchResult:
    """The body of :func:`run_batch`, once every input is checked."""
    from ..atomic import write_text_atomic
    from ..pipeline import ensure_writable_dir
    from . import batch_report

    outdir = Path(opts.outdir)
    ensure_writable_dir(outdir)
    rows: dict[int, dict] = {}
    thumbs: dict[str, str | None] = {}
    jobs: deque[_Job] = deque()
    order = []
    for i, (a, (config, csha)) in enumerate(zip(assets, plans)):
        row = _row(a, file_hash(a.path), csha)
        order.append(row)
        if a.head is None:
            row["error"] = "no head given (add it to the manifest or the --heads file, or use --head auto)"
            rows[i] = row
            continue
        if opts.resume:
            old = _unchanged(outdir / a.name, a, row["input_sha256"], csha)
            if old is not None:
                rows[i] = {**old, "asset": a.name, "path": a.path, "resumed": True}
                continue
        task = {"path": a.path, "head": a.head, "endpoints": a.endpoints, "config": config,
                "cwd": os.getcwd()}
        jobs.append(_Job(index=i, asset=a, task=task))

    progress = _Progress(opts.progress, len(assets), len(jobs))
    resumed = sum(r.get("resumed", False) for r in rows.values())
    if resumed and opts.progress == "lines":
        print(f"resume: {resumed} unchanged asset{'s' if resumed != 1 else ''} skipped", flush=True)
    for i in sorted(rows):
        progress.finished(rows[i], ran=False, line=not rows[i].get("resumed"))
        if rows[i]["status"] == "ok":
            thumbs[rows[i]["asset"]] = batch_report.thumbnail(outdir / rows[i]["asset"] / "preview.png")

    def tables():
        write_tables(outdir, [rows[i] for i in sorted(rows)])

    tables()
    stopped = opts.fail_fast and any(r["status"] != "ok" for r in rows.values())
    staging = Path(tempfile.mkdtemp(prefix=".skelframe-batch-", dir=outdir))
    t0 = time.monotonic()
    with _Interrupt() as interrupt:
        try:
            def refill():
                while jobs and len(runner.running) < runner.capacity and not stopped and not interrupt.hit:
                    job = jobs.popleft()
                    job.attempt += 1
                    job.jobdir = staging / f"{job.index}-{job.attempt}"
                    runner.start(job)

            while (jobs or runner.running) and not stopped and not interrupt.hit:
                refill()
                for job, out, wall in runner.poll(0.25):
                    if interrupt.hit and out.get("status") != "ok":
                        continue          # Ctrl-C reached the workers too: not a result
                    if out.get("status") == "ok" or not opts.fail_fast:
                        refill()          # the next asset starts while this one is published
                    row = rows.get(job.index) or dict(order[job.index])
                    row.update({k: out.get(k) for k in ("status", "error", "head_vertex", "template",
                                                        "joints", "peak_rss_mb")},
                               timings=out.get("timings") or {}, outputs=out.get("outputs") or [],
                               attempts=job.attempt, wall_seconds=round(wall, 3))
                    if out.get("status") == "error" and out.get("retry") and job.attempt <= opts.retries:
                        shutil.rmtree(job.jobdir, ignore_errors=True)
                        jobs.append(job)
                        continue
                    if row["status"] == "ok":
                        try:
                            _publish(job.jobdir / "out", outdir / job.asset.name, known)
                            write_text_atomic(outdir / job.asset.name / MARKER,
                                              json.dumps(_marker_doc(job.asset, row), indent=1) + "\n")
                            thumbs[row["asset"]] = batch_report.thumbnail(outdir / row["asset"] / "preview.png")
                        except (OSError, SkelframeError) as exc:
                            row.update(status="error", error=f"cannot write the outputs: "
                                                             f"{getattr(exc, 'strerror', None) or exc}")
                    shutil.rmtree(job.jobdir, ignore_errors=True)
                    rows[job.index] = row
                    tables()
                    progress.finished(row)
                    if row["status"] != "ok" and opts.fail_fast:
                        stopped = True
                progress.status()
        finally:
            runner.stop()
            shutil.rmtree(staging, ignore_errors=True)
            progress.close()
            done = [rows[i] for i in sorted(rows)]
            tables()
            write_text_atomic(outdir / INDEX_HTML, batch_report.index_html(done, thumbs, title=str(outdir)))
    result = BatchResult(rows=done, total=len(assets), seconds=time.monotonic() - t0,
                         interrupted=interrupt.hit, stopped=stopped)
    if interrupt.hit:
        raise KeyboardInterrupt
    return result


# ---------------------------------------------------------------------------------------
# the command line
# ---------------------------------------------------------------------------------------
def _cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def summary(result: BatchResult, outdir: Path) -> str:
    """The closing line: counts by status, time, where the tables are."""
    rows = result.rows
    n_ok = sum(r["status"] == "ok" for r in rows)
    skipped = sum(bool(r.get("resumed")) for r in rows)
    errors = sum(r["status"] == "error" for r in rows)
    timeouts = sum(r["status"] == "timeout" for r in rows)
    parts = [f"{n_ok} ok" + (f" ({skipped} unchanged, skipped)" if skipped else "")]
    if errors or timeouts:
        parts.append(f"{errors + timeouts} failed ({errors} error, {timeouts} timeout)")
    text = f"batch: {result.total} asset{'s' if result.total != 1 else ''}: " + ", ".join(parts)
    not_run = result.total - len(rows)
    if result.stopped and not_run:
        text += f"; stopped at the first failure (--fail-fast), {not_run} not run"
    elif result.interrupted:
        text += f"; interrupted, {not_run} not run"
    return text + f"; {result.seconds:.1f} s; results in {outdir / RESULTS_CSV}, {outdir / INDEX_HTML}"


def run_from_args(args) -> int:
    """``skelframe batch``: 0 when every asset is ok, 1 when some failed, 2 for bad input."""
    from ..config import load_config

    if args.workers is not None and args.workers < 1:
        raise SkelframeError(f"--workers must be at least 1, got {args.workers}")
    if args.timeout is not None and not (args.timeout >= 0):
        raise SkelframeError(f"--timeout must be a number of seconds (0 for no limit), got {args.timeout:g}")
    if args.retries < 0:
        raise SkelframeError(f"--retries must be 0 or more, got {args.retries}")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise SkelframeError(f"cannot write to output folder {out}: it is a file")
    base = load_config(args.config) if args.config else {}
    heads = read_heads(args.heads) if args.heads else None
    assets, unused = collect_assets(args.inputs, heads, outdir=out)
    if getattr(args, "head", None) == "auto":
        for a in assets:
            a.head = a.head or "auto"
    for key in unused:
        print(f"warning: --heads entry {key!r} matches no asset", file=sys.stderr)
    mode = "quiet" if args.quiet else ("tty" if sys.stdout.isatty() else "lines")
    opts = BatchOptions(outdir=out, workers=args.workers or _cores(),
                        timeout=args.timeout or None, retries=args.retries, resume=args.resume,
                        fail_fast=args.fail_fast, progress=mode,
                        scheduler=getattr(args, "scheduler", None))
    try:
        result = run_batch(assets, opts, base, args.overrides)
    except KeyboardInterrupt:
        print(f"batch interrupted: the finished assets are in {out} and in {out / RESULTS_CSV}",
              file=sys.stderr)
        raise
    print(summary(result, out), flush=True)
    return 1 if result.failed else 0
