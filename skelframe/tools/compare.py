"""Compare scalar fields (or any parameter) on one mesh: ``skelframe compare``.

The same pipeline runs once per *variant*: a value of ``field.name`` (``--field``), of any
``TABLE.KEY`` (``--vary graph.sigma=0.005,0.01``), or one combination of several (the
cartesian product). Everything is written into one folder::

    DIR/report.html                      self-contained: CSS inline, pictures as data URIs
    DIR/summary.png                      one column per variant: field on top, skeleton below
    DIR/variants/<slug>/skeleton.json    the json exporter's record of that run
    DIR/variants/<slug>/field.png, skeleton.png

How the comparison is kept fair
-------------------------------
* **Endpoints are detected once.** A first run of the base config (the variants' common
  part) repairs the mesh if needed and detects the head's extremities with the configured
  detector; every variant then runs with ``endpoints.name = "manual"`` at exactly those
  vertices. The manual detector gives each extremity the same Dirichlet value as ``auto``
  (the Dijkstra surface distance from the head), so every field sees the same constraints,
  and a variant's ``skeleton.json`` repeats its run with ``skelframe run --config``.
* **Repair runs once too.** When the mesh needs a repair, the variants run on the repaired
  proxy of the detection run (``repair = none``, the proxy's endpoint ids): the pipeline's
  manual endpoints are input-mesh ids snapped to the proxy, and a proxy's tip need not be
  the nearest vertex of any input vertex, so going through input ids would move endpoints.
  Each result is then given back the input mesh (the skeleton is drawn over it and exported
  with it), the repair report, and, in its recorded config, the detection run's repair and
  endpoint tables: both are deterministic, so ``skelframe run MESH --config`` on that
  ``skeleton.json`` repeats the variant from the input file.
* **Timings are cold.** Each variant is its own pipeline run, and what stages share (the
  Laplacian, the heat factorisation, the graph analysis) lives on that run's context
  (:class:`skelframe.context.RunContext`), so no variant profits from another's set-up.
  Only the mesh's own connectivity (edges, adjacency), built on first use and kept by the
  immutable mesh, is shared: the detection run builds it, so every variant finds it built.
  The detection run's load, repair and endpoint times are reported once, apart.
* **A failing variant is a result.** Any exception a stage raises while a variant runs is
  caught and shown in the report with the stage it happened in; only bad command-line input
  (unknown field, bad parameter, unreadable mesh or truth) stops the command, before any
  work, as a one-line error.

Comparing skinning methods (``--skinning rigid,heat``)
----------------------------------------------------
:mod:`skelframe.tools.compare_skinning` computes the skeleton once and runs every skinning
stage on it. It reuses this module's :class:`CompareResult`, its staging and publishing of the
outputs, its command-line helpers and its report page (``_page``); :func:`run_from_args` hands
``--skinning`` over to it.

Outputs are built in a staging folder inside ``DIR`` and moved into place only when every
variant has been run and every file written: a failed or interrupted command leaves the
previous report (if any) as it was. ``report.html`` is moved last.

The module uses only the core: :class:`~skelframe.pipeline.Pipeline`, the registry,
:mod:`skelframe.tools.render` and :mod:`skelframe.tools.evaluation`.
"""
from __future__ import annotations

import base64
import copy
import html
import itertools
import json
import os
import re
import shutil
import sys
import tempfile
import textwrap
import time
import uuid
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from .. import __version__
from ..artifacts import Endpoints, Mesh
from ..config import STAGE_TABLES, apply_overrides, load_config, merge
from ..jsonable import to_jsonable
from ..errors import ConfigError, SkelframeError
from ..progress import Progress
from ..registry import Registry, get_registry

__all__ = ["Variant", "VariantOutcome", "CompareResult", "plan_variants", "parse_vary",
           "field_extrema", "compare", "write_report", "run_from_args", "CRITICAL_KEYS",
           "STAGE_ORDER"]

#: the critical-point counts shown, before -> after filtering
CRITICAL_KEYS = ("min", "max", "saddle", "loops")
#: the per-stage timings shown, in pipeline order
STAGE_ORDER = tuple(STAGE_TABLES)
#: per-variant pictures: (width, height) in pixels, two views each
PICTURE_SIZE = (720, 400)
PICTURE_VIEWS = ("front", "side")
#: drawing more faces than this makes no visible difference at PICTURE_SIZE
PICTURE_FACES = 12000


# ---------------------------------------------------------------------------------------
# planning the variants
# ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Variant:
    """One run of the comparison.

    Attributes
    ----------
    name : str
        Human label: ``"geodesic"``, ``"graph.sigma=0.01"``, ``"poisson, graph.sigma=0.01"``.
    slug : str
        Folder name under ``variants/``, unique within the comparison.
    overrides : tuple of str
        ``TABLE.KEY=VALUE`` strings applied over the base config, in order (as ``--set``).
    config : dict
        The base config with the overrides applied (endpoints not yet fixed).
    """

    name: str
    slug: str
    overrides: tuple
    config: dict


def _split_values(text: str) -> list[str]:
    """Split ``"0.005,0.01"`` on commas outside brackets and quotes (``"[1,2],[3]"`` -> 2)."""
    out, depth, quote, cur = [], 0, None, []
    for ch in text:
        if quote:
            quote = None if ch == quote else quote
        elif ch in "\"'":
            quote = ch
        elif ch in "[{":
            depth += 1
        elif ch in "]}":
            depth -= 1
        elif ch == "," and depth == 0:
            out.append("".join(cur).strip())
            cur = []
            continue
        cur.append(ch)
    out.append("".join(cur).strip())
    return out


def parse_vary(item: str) -> tuple[str, list[str]]:
    """``"graph.sigma=0.005,0.01"`` -> ``("graph.sigma", ["0.005", "0.01"])``.

    Values stay strings here; they are parsed as TOML literals (as ``--set`` does) when
    the override is applied.

    Raises
    ------
    ConfigError
        Not ``TABLE.KEY=V1,V2,...``, an empty value or a repeated value.
    """
    key, sep, values = item.partition("=")
    key = key.strip()
    table, dot, param = key.partition(".")
    if not sep or not dot or not table or not param:
        raise ConfigError(f"--vary expects TABLE.KEY=V1,V2,... (e.g. graph.sigma=0.005,0.01), got {item!r}")
    vals = _split_values(values)
    if any(not v for v in vals):
        raise ConfigError(f"--vary {key}: empty value in {values!r}")
    if len(set(vals)) != len(vals):
        raise ConfigError(f"--vary {key}: a value is given twice in {values!r}")
    return key, vals


def _slug(text: str) -> str:
    s = re.sub(r"[^A-Za-z0-9.+-]+", "-", text).strip("-.").lower()
    return s or "variant"


def plan_variants(base: dict, fields: list[str] | None = None, vary: list[str] | tuple = (),
                  registry: Registry | None = None) -> list[Variant]:
    """The variants to run: the cartesian product of the field axis and the ``--vary`` axes.

    Parameters
    ----------
    base : dict
        Config tables every variant shares (from ``--config``, ``--set``, ``--template``).
    fields : list of str, optional
        Field solvers to compare. ``None`` means every registered one when ``vary`` is
        empty, and only the base config's field otherwise.
    vary : sequence of str
        ``TABLE.KEY=V1,V2,...`` items; each is one axis.
    registry : Registry, optional

    Returns
    -------
    list of Variant
        Field axis outermost, then the ``vary`` axes in the order given. Every variant's
        config has been checked by building its :class:`~skelframe.pipeline.Pipeline`, so an
        unknown stage or a bad parameter value fails here, before any work.

    Raises
    ------
    ConfigError
        A bad axis, a key varied twice, an unknown field, a value a stage refuses.
    """
    from ..pipeline import Pipeline

    registry = registry or get_registry()
    axes: list[tuple[str, list[str]]] = []
    keys = set()
    for item in vary or ():
        key, vals = parse_vary(item)
        if key in keys:
            raise ConfigError(f"--vary {key} is given twice; list all its values in one --vary")
        keys.add(key)
        axes.append((key, vals))
    if "field.name" in keys and fields is not None:
        raise ConfigError("give the fields either with --field or with --vary field.name=..., not both")
    if fields is None and not axes:
        fields = registry.names("field")
    if fields is not None:
        fields = [f.strip() for f in fields if f.strip()]
        if not fields:
            raise ConfigError("--field got an empty list; available: " + ", ".join(registry.names("field")))
        if len(set(fields)) != len(fields):
            raise ConfigError(f"--field: a field is given twice in {','.join(fields)}")
        for f in fields:
            registry.info("field", f)   # one-line error with the available names
        # field.name first: changing a table's name drops its other keys (config.merge), so
        # a --vary field.method=... must come after it
        axes.insert(0, ("field.name", fields))
    if not axes:   # pragma: no cover - fields defaults above
        raise ConfigError("nothing to compare: give --field or --vary")
    variants, slugs = [], set()
    for combo in itertools.product(*[[(k, v) for v in vals] for k, vals in axes]):
        overrides = tuple(f"{k}={v}" for k, v in combo)
        name = ", ".join(v if k == "field.name" else f"{k}={v}" for k, v in combo)
        cfg = apply_overrides(base, list(overrides))
        try:
            Pipeline(cfg, registry=registry)
        except ConfigError as exc:
            raise ConfigError(f"variant {name}: {exc}") from None
        slug = base_slug = _slug(name.replace(", ", "_").replace("=", "-"))
        k = 2
        while slug in slugs:
            slug, k = f"{base_slug}-{k}", k + 1
        slugs.add(slug)
        variants.append(Variant(name, slug, overrides, cfg))
    return variants


# ---------------------------------------------------------------------------------------
# figures of one run
# ---------------------------------------------------------------------------------------
def field_extrema(mesh: Mesh, values: np.ndarray, endpoints: Endpoints,
                  rank: np.ndarray | None = None) -> dict:
    """Strict local minima and maxima of a field on the mesh edge graph, ties by vertex id.

    Computed here rather than read from ``ScalarField.info`` so that every field, whatever
    its plugin reports, is counted the same way.

    Parameters
    ----------
    mesh : Mesh
        The mesh the field lives on (``values (n,)``).
    values : (n,) float64
    endpoints : Endpoints
        ``free_*`` counts exclude the head and the extremities.
    rank : (n,) int64, optional
        The field's own order (``ScalarField.rank``); default ``(value, vertex id)``.

    Returns
    -------
    dict
        ``minima``, ``maxima``, ``free_minima``, ``free_maxima`` (int).
    """
    x = np.asarray(values, dtype=np.float64).reshape(-1)
    n = len(x)
    if rank is None:
        rank = np.empty(n, dtype=np.int64)
        rank[np.lexsort((np.arange(n), x))] = np.arange(n)   # simulation of simplicity
    e = mesh.edges
    if len(e) == 0:
        return {"minima": 0, "maxima": 0, "free_minima": 0, "free_maxima": 0}
    a, b = e[:, 0], e[:, 1]
    lo = np.where(rank[a] < rank[b], a, b)
    hi = np.where(rank[a] < rank[b], b, a)
    has_higher = np.zeros(n, dtype=bool)
    has_lower = np.zeros(n, dtype=bool)
    has_higher[lo] = True
    has_lower[hi] = True
    connected = has_higher | has_lower
    minima = connected & ~has_lower
    maxima = connected & ~has_higher
    free = np.ones(n, dtype=bool)
    free[endpoints.all_vertices] = False
    return {"minima": int(minima.sum()), "maxima": int(maxima.sum()),
            "free_minima": int((minima & free).sum()), "free_maxima": int((maxima & free).sum())}


@dataclass
class VariantOutcome:
    """What one variant produced, or how it failed.

    Attributes
    ----------
    variant : Variant
    ok : bool
    error : str or None
        One line, ``"StageError: ..."``; ``None`` when ``ok``.
    failed_stage : str or None
        The pipeline step that was running (``"field geodesic-integral"``), or
        ``"pictures"`` / ``"evaluation"`` / ``"export"`` when the run itself succeeded.
    figures : dict
        JSON-serialisable: ``critical_points`` (``before`` / ``after``), ``joints``,
        ``template``, ``timings``, ``extrema``, ``endpoints``, ``config``, ``metrics``
        (with a truth), ``seconds`` (wall time of the variant, pictures included).
    pictures : dict
        ``{"field": bytes, "skeleton": bytes}`` PNG data of what could be drawn.
    """

    variant: Variant
    ok: bool = False
    error: str | None = None
    failed_stage: str | None = None
    figures: dict = field(default_factory=dict)
    pictures: dict = field(default_factory=dict)


@dataclass
class CompareResult:
    """A whole comparison.

    Attributes
    ----------
    outcomes : list of VariantOutcome (or SkinOutcome)
    context : dict
        Mesh, head, shared endpoints and their detection, repair, truth, shared timings.
    files : list of Path
        What was written (``report.html`` last).
    pictures : dict
        PNG data of pictures shared by the outcomes (a skinning comparison's
        ``truth_skin``: the artist's weights).
    """

    outcomes: list
    context: dict
    files: list = field(default_factory=list)
    pictures: dict = field(default_factory=dict)


class _StageTracker(Progress):
    """A silent Progress that remembers the step running, to say where a variant failed."""

    def __init__(self):
        super().__init__(enabled=False)
        self.current: str | None = None

    @contextmanager
    def step(self, label: str):
        self.current = label
        with super().step(label):
            yield


def _one_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
    if isinstance(exc, SkelframeError):
        return f"{type(exc).__name__}: {text}" if text else type(exc).__name__
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


# ---------------------------------------------------------------------------------------
# running
# ---------------------------------------------------------------------------------------
def compare(mesh: Mesh, head: int, outdir: str | Path, variants: list[Variant], base: dict,
            truth=None, truth_path: str | None = None, registry: Registry | None = None,
            progress: Progress | None = None, load_seconds: float = 0.0,
            command: str | None = None) -> CompareResult:
    """Run every variant on ``mesh`` from ``head`` and write the report into ``outdir``.

    Parameters
    ----------
    mesh : Mesh
        The input mesh, ``vertices (n, 3)``, ``faces (m, 3)``.
    head : int
        Vertex id on the head.
    outdir : str or Path
        Created if needed; ``report.html``, ``summary.png`` and ``variants/`` are replaced.
    variants : list of Variant
        From :func:`plan_variants`.
    base : dict
        The config the variants share; its repair and endpoint tables are used for the one
        detection run.
    truth : Skeleton, optional
        An artist's skeleton of ``mesh``: adds CD-J2J / CD-J2B / CD-B2B and F1.
    truth_path : str, optional
        Shown in the report.
    registry : Registry, optional
    progress : Progress, optional
        One step per variant; default: on a terminal only.
    load_seconds : float
        Time spent reading the mesh, reported with the shared stages.
    command : str, optional
        The command line, shown in the report.

    Returns
    -------
    CompareResult

    Raises
    ------
    SkelframeError
        The detection run failed (no endpoints, no comparison), or the output folder
        cannot be written. A failing *variant* does not raise.
    """
    from ..pipeline import Pipeline, ensure_writable_dir

    registry = registry or get_registry()
    out = Path(outdir)
    ensure_writable_dir(out)
    progress = progress or Progress()
    progress.total = len(variants) + 2
    if not variants:
        raise ConfigError("nothing to compare: no variant")

    # 1. the shared part: repair and endpoints, once
    det_pipe = Pipeline(merge(base, {"export": {"formats": ["json"]}}), registry=registry)
    tracker = _StageTracker()
    with progress.step("detecting the endpoints (one run of the base config)"):
        try:
            det = det_pipe.run(mesh, head, progress=tracker)
        except SkelframeError as exc:
            raise SkelframeError(f"the endpoint detection run failed in {tracker.current}: {exc}") from None
    repaired = det.work_mesh is not det.mesh
    work_ids = [int(v) for v in det.endpoints.vertices]
    # Manual endpoints are input-mesh ids that the pipeline snaps to the nearest vertex of a
    # repaired proxy; a proxy's tips need not be the nearest vertex of any input vertex
    # (brainstem: 2 feet of 4 moved). So on a repaired mesh the variants run on the proxy
    # itself, with the proxy's ids, and the result is re-dressed with the input mesh.
    if repaired:
        run_mesh, run_head = det.work_mesh, int(det.endpoints.head)
        redress = {"mesh": mesh, "repair_report": det.info.get("repair", {}),
                   "repair": det.config["repair"], "endpoints": det.config["endpoints"]}
    else:
        run_mesh, run_head, redress = mesh, int(head), None
    shared_timings = {k: det.timings[k] for k in ("repair", "endpoints") if k in det.timings}
    if load_seconds:
        shared_timings = {"load": round(load_seconds, 6), **shared_timings}
    # One camera up for every picture: the up the renderer infers from the detection run's
    # skeleton, snapped to the nearest signed coordinate axis. Unsnapped it tilts with the
    # pose (brainstem's striding legs give (0, 0.59, 0.81)), and left to each picture it
    # would differ between a field drawn alone and a skeleton with named limbs.
    from .render import view_frames

    head_point = np.asarray(mesh.vertices[int(head)], dtype=float)
    u = view_frames(mesh, ("front",), skeletons=(det.skeleton,), head=head_point)[0][1][1]
    k = int(np.argmax(np.abs(u)))
    up = np.zeros(3)
    up[k] = np.sign(u[k])
    context = {
        "skelframe": __version__,
        "command": command,
        "mesh": {"path": mesh.path, "vertices": mesh.n_vertices, "faces": mesh.n_faces},
        "head": int(head),
        "repair": {"config": det.config["repair"], "summary": det.info.get("repair", {}).get("summary"),
                   "work_vertices": det.work_mesh.n_vertices, "work_faces": det.work_mesh.n_faces}
        if repaired else None,
        "endpoints": {"detector": det.config["endpoints"], "method": det.endpoints.method,
                      "vertices": work_ids,
                      "values": [float(x) for x in det.endpoints.values]},
        "shared_timings": shared_timings,
        "truth": truth_path,
        "variants": len(variants),
        "up": [float(x) for x in up],
    }

    staging = Path(tempfile.mkdtemp(prefix=".skelframe-compare-", dir=out))
    try:
        outcomes = []
        for var in variants:
            with progress.step(f"variant {var.name}"):
                oc = _run_variant(var, run_mesh, run_head, work_ids, redress, registry,
                                  staging / "variants" / var.slug, truth, mesh, up, head_point)
            if not oc.ok:
                progress.say(f"  {var.name}: failed in {oc.failed_stage}: {oc.error}")
            outcomes.append(oc)
        result = CompareResult(outcomes, to_jsonable(context))
        with progress.step("writing report.html and summary.png"):
            (staging / "variants").mkdir(exist_ok=True)
            _summary_png(result, staging / "summary.png")
            (staging / "report.html").write_text(report_html(result), encoding="utf-8")
            result.files = _publish(staging, out)
        return result
    finally:
        shutil.rmtree(staging, ignore_errors=True)


def _run_variant(var: Variant, run_mesh: Mesh, head: int, work_ids: list[int], redress: dict | None,
                 registry: Registry, vdir: Path, truth, input_mesh: Mesh, up,
                 head_point) -> VariantOutcome:
    """Run one variant; every exception of the run becomes part of the outcome.

    ``run_mesh`` is the input mesh, or the repaired proxy when ``redress`` is given: then the
    variant runs there with ``repair = none``, and its result gets back the input mesh, the
    repair report and a config that repeats the run from the input file (the repair and the
    endpoint detection are deterministic).
    """
    from .evaluation import evaluate
    from ..pipeline import Pipeline
    from .render import render_field, render_skeleton

    oc = VariantOutcome(var)
    t0 = time.perf_counter()
    over = {"endpoints": {"name": registry.vertex_detector(), "vertices": list(work_ids)},
            "export": {"formats": ["json"]}}
    if redress is not None:
        over["repair"] = {"name": "none"}
    cfg = merge(var.config, over)
    tracker = _StageTracker()
    stage = "config"
    try:
        pipe = Pipeline(cfg, registry=registry)
        stage = None
        res = pipe.run(run_mesh, head, progress=tracker)
        if redress is not None:
            stage = "pipeline"
            res = replace(res, mesh=redress["mesh"],
                          info={**res.info, "repair": redress["repair_report"]},
                          config={**res.config, "repair": copy.deepcopy(redress["repair"]),
                                  "endpoints": copy.deepcopy(redress["endpoints"])})
    except Exception as exc:  # noqa: BLE001 - a variant that fails is a result to report
        oc.error, oc.failed_stage = _one_line(exc), stage or tracker.current or "pipeline"
        oc.figures = {"config": to_jsonable(cfg), "seconds": round(time.perf_counter() - t0, 6)}
        return oc
    fig = {
        "critical_points": to_jsonable(res.graph.info.get("critical_points", {})),
        "joints": int(res.skeleton.n_joints),
        "template": res.skeleton.template,
        "timings": dict(res.timings),
        "extrema": field_extrema(res.work_mesh, res.field.values, res.endpoints, rank=res.field.rank),
        "endpoints": [int(v) for v in res.endpoints.vertices],
        # False would mean the snap to a repaired proxy moved an endpoint (see _input_ids_for)
        "endpoints_as_detected": [int(v) for v in res.endpoints.vertices] == list(work_ids),
        "config": to_jsonable(res.config),
        "sigma": to_jsonable(res.graph.info.get("sigma")),
        "beta": to_jsonable(res.graph.info.get("beta")),
    }
    oc.figures = fig
    vdir.mkdir(parents=True, exist_ok=True)
    try:
        stage = "export"
        pipe.export(res, vdir)
        if truth is not None:
            stage = "evaluation"
            ev = evaluate(res.skeleton, truth, input_mesh)
            fig["metrics"] = to_jsonable({k: ev["metrics"][k] for k in
                                        ("cd_j2j", "cd_j2b", "cd_b2b", "precision", "recall", "f1")})
            fig["metrics"]["joints_used"] = ev["pred"]["joints_used"]
        stage = "pictures"
        # the field lives on the mesh it was computed on (a repaired proxy, perhaps); the
        # skeleton is drawn over the input mesh, as `skelframe run`'s preview does
        render_field(res.work_mesh, res.field.values, vdir / "field.png", views=PICTURE_VIEWS,
                     size=PICTURE_SIZE, up=up, head=head_point, max_faces=PICTURE_FACES,
                     label=f"{res.field.name}")
        oc.pictures["field"] = (vdir / "field.png").read_bytes()
        render_skeleton(res.mesh, res.skeleton, vdir / "skeleton.png", views=PICTURE_VIEWS,
                        size=PICTURE_SIZE, up=up, head=head_point, max_faces=PICTURE_FACES)
        oc.pictures["skeleton"] = (vdir / "skeleton.png").read_bytes()
    except Exception as exc:  # noqa: BLE001 - the run stands; say what could not be done
        oc.error, oc.failed_stage = _one_line(exc), stage
        fig["seconds"] = round(time.perf_counter() - t0, 6)
        oc.ok = stage == "pictures"   # figures are complete, only a picture is missing
        return oc
    fig["seconds"] = round(time.perf_counter() - t0, 6)
    oc.ok = True
    return oc


def _publish(staging: Path, out: Path) -> list[Path]:
    """Move the staged report into ``out``: ``variants/`` first, ``report.html`` last.

    Each move is a rename on one file system; the old ``variants/`` is moved aside before
    the new one takes its place, so no stale variant folder survives.
    """
    files = []
    old = out / "variants"
    trash = out / f".skelframe-old-{uuid.uuid4().hex[:8]}"
    if old.exists() or old.is_symlink():
        os.replace(old, trash)
    try:
        os.replace(staging / "variants", old)
        files.append(old)
        for name in ("summary.png", "report.html"):
            os.replace(staging / name, out / name)
            files.append(out / name)
    finally:
        if trash.exists():
            shutil.rmtree(trash, ignore_errors=True) if trash.is_dir() else trash.unlink()
    return files


# ---------------------------------------------------------------------------------------
# the pictures and the report
# ---------------------------------------------------------------------------------------
def _fmt(x, digits=3) -> str:
    if x is None:
        return "n/a"
    if isinstance(x, float):
        return f"{x:.{digits}f}"
    return str(x)


def _crit(cp: dict) -> str:
    return " / ".join(str(cp.get(k, "?")) for k in CRITICAL_KEYS)


def _short_figures(oc: VariantOutcome) -> str:
    f = oc.figures
    if not f.get("critical_points"):
        return "failed"
    cp = f["critical_points"]
    line = (f"{f['joints']} joints, {f['timings'].get('total', 0):.2f} s\n"
            f"crit. min/max/saddle/loops {_crit(cp.get('before', {}))} -> {_crit(cp.get('after', {}))}")
    if f.get("metrics"):
        m = f["metrics"]
        line += f"\nCD-J2J {_fmt(m['cd_j2j'], 2)} %, F1 {_fmt(m['f1'], 2)}"
    return line


def _summary_png(result: CompareResult, path: Path) -> None:
    """A grid: one column per variant, the field on top, the skeleton below."""
    from io import BytesIO

    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.image import imread

    from ..atomic import atomic_path

    n = len(result.outcomes)
    w, h = PICTURE_SIZE
    head_px = 90
    dpi = 100
    fig = Figure(figsize=(n * w / dpi, (2 * h + head_px) / dpi), dpi=dpi, facecolor="white")
    FigureCanvasAgg(fig)
    top = 1 - head_px / (2 * h + head_px)
    gs = fig.add_gridspec(2, n, left=0, right=1, bottom=0, top=top, wspace=0.0, hspace=0.0)
    for col, oc in enumerate(result.outcomes):
        for row, key in enumerate(("field", "skeleton")):
            ax = fig.add_subplot(gs[row, col])
            ax.set_axis_off()
            data = oc.pictures.get(key)
            if data:
                ax.imshow(imread(BytesIO(data), format="png"), interpolation="none")
            elif row == 0:
                msg = f"failed in {oc.failed_stage}:\n" + "\n".join(textwrap.wrap(oc.error or "", 48))
                ax.text(0.5, 0.5, msg, ha="center", va="center", fontsize=10, color="#b00020",
                        transform=ax.transAxes)
        x = (col + 0.5) / n
        fig.text(x, 1 - 8 / (2 * h + head_px), oc.variant.name, ha="center", va="top",
                 fontsize=13, weight="bold")
        fig.text(x, 1 - 32 / (2 * h + head_px), _short_figures(oc), ha="center", va="top",
                 fontsize=9, color="#333333", linespacing=1.3)
    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, format="png", dpi=dpi, facecolor="white")


_CSS = """
body{font:14px/1.45 system-ui,-apple-system,"Segoe UI",sans-serif;margin:24px;color:#1d1d1f;max-width:1500px}
h1{font-size:22px;margin:0 0 6px} h2{font-size:17px;margin:28px 0 8px}
table{border-collapse:collapse;margin:10px 0 18px;font-variant-numeric:tabular-nums}
th,td{border:1px solid #d4d4d8;padding:4px 8px;text-align:right;white-space:nowrap}
th{background:#f4f4f5;font-weight:600} td.name,th.name{text-align:left}
tr.failed td{background:#fff1f2} .err{color:#b00020;white-space:normal;text-align:left}
dl{display:grid;grid-template-columns:max-content auto;gap:2px 14px;margin:8px 0}
dt{color:#555} dd{margin:0} code{background:#f4f4f5;padding:0 3px;border-radius:3px}
.pics{display:flex;flex-wrap:wrap;gap:10px} .pics figure{margin:0}
.pics img{max-width:720px;width:100%;border:1px solid #e4e4e7}
figcaption{font-size:12px;color:#555} .muted{color:#666;font-size:12px}
"""


def _img(data: bytes | None, alt: str) -> str:
    if not data:
        return f'<p class="muted">({html.escape(alt)}: no picture)</p>'
    b64 = base64.b64encode(data).decode("ascii")
    return f'<img alt="{html.escape(alt)}" src="data:image/png;base64,{b64}">'


def _td(key: str, text: str, cls: str = "") -> str:
    c = f' class="{cls}"' if cls else ""
    return f'<td data-key="{html.escape(key)}"{c}>{html.escape(text)}</td>'


def _page(title: str, lines: list, table_id: str, head: list, rows: list, notes: str,
          sections: list, data: dict) -> str:
    """The page both reports share: title, context list, table, notes, sections, JSON data.

    Parameters
    ----------
    title : str
        Plain text (escaped here): the page's ``<title>`` and ``<h1>``.
    lines : list of (str, object)
        The context list: plain-text term and description (``str()`` and escaped here).
    table_id : str
        The ``id`` of the table (``"variants"``, ``"methods"``).
    head : list of str
        The table's ``<th>`` cells, HTML.
    rows : list of str
        The table's ``<tr>`` rows, HTML.
    notes : str
        HTML of the paragraph under the table that explains the columns.
    sections : list of str
        HTML of the sections below, one per variant or method.
    data : dict
        JSON-serialisable (no NaN): the figures for tools, in
        ``<script type="application/json" id="skelframe-compare">``.
    """
    e = html.escape
    dl = "".join(f"<dt>{e(k)}</dt><dd>{e(str(v))}</dd>" for k, v in lines)
    text = json.dumps(data, allow_nan=False)
    text = text.replace("</", "<\\/")   # no "</script>" inside the script element
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>{e(title)}</title>
<style>{_CSS}</style></head>
<body>
<h1>{e(title)}</h1>
<dl>{dl}</dl>
<table id="{table_id}">
<thead><tr>{"".join(head)}</tr></thead>
<tbody>
{chr(10).join(rows)}
</tbody></table>
<p class="muted">{notes}</p>
{chr(10).join(sections)}
<script type="application/json" id="skelframe-compare">{text}</script>
</body></html>
"""


def _page_title(mode: str, ctx: dict) -> str:
    """``"skelframe compare: fox.ply"`` (``mode`` is ``""`` or ``" --skinning"``)."""
    return f"skelframe compare{mode}: {Path(str(ctx['mesh']['path'] or 'mesh')).name}"


def _stages_present(result: CompareResult) -> list[str]:
    seen = set()
    for oc in result.outcomes:
        seen.update(oc.figures.get("timings", {}))
    return [k for k in STAGE_ORDER if k in seen]


def report_html(result: CompareResult) -> str:
    """The self-contained HTML report of a comparison (no external resource)."""
    ctx = result.context
    has_truth = bool(ctx.get("truth"))
    stages = _stages_present(result)
    e = html.escape
    head = ["<th class=\"name\">variant</th>", "<th>status</th>",
            "<th>critical points before<br>min / max / saddle / loops</th>",
            "<th>after filtering<br>min / max / saddle / loops</th>",
            "<th>field extrema<br>min / max (free)</th>", "<th>joints</th>", "<th>template</th>"]
    head += [f"<th>{e(s)} s</th>" for s in stages] + ["<th>total s</th>"]
    if has_truth:
        head += ["<th>CD-J2J %</th>", "<th>CD-J2B %</th>", "<th>CD-B2B %</th>", "<th>F1</th>"]
    rows = []
    for oc in result.outcomes:
        f = oc.figures
        cp = f.get("critical_points")
        cells = [_td("name", oc.variant.name, "name")]
        status = "ok" if oc.ok and not oc.error else ("ok (no picture)" if oc.ok else f"failed in {oc.failed_stage}")
        if f.get("endpoints_as_detected") is False:
            status += f" (endpoints {f['endpoints']})"
        cells.append(_td("status", status))
        if cp:
            ex = f["extrema"]
            cells += [_td("critical_before", _crit(cp.get("before", {}))),
                      _td("critical_after", _crit(cp.get("after", {}))),
                      _td("extrema", f"{ex['minima']} / {ex['maxima']} "
                                     f"({ex['free_minima']} + {ex['free_maxima']})"),
                      _td("joints", str(f["joints"])), _td("template", str(f["template"]))]
            cells += [_td(f"time_{s}", _fmt(f["timings"].get(s))) for s in stages]
            cells.append(_td("time_total", _fmt(f["timings"].get("total"))))
            if has_truth:
                m = f.get("metrics") or {}
                cells += [_td("cd_j2j", _fmt(m.get("cd_j2j"), 2)), _td("cd_j2b", _fmt(m.get("cd_j2b"), 2)),
                          _td("cd_b2b", _fmt(m.get("cd_b2b"), 2)), _td("f1", _fmt(m.get("f1"), 3))]
        else:
            span = len(head) - 2
            cells.append(f'<td class="err" colspan="{span}">{e(oc.error or "")}</td>')
        cls = "variant" + ("" if oc.ok else " failed")
        rows.append(f'<tr class="{cls}" data-slug="{e(oc.variant.slug)}">{"".join(cells)}</tr>')

    # context
    ep = ctx["endpoints"]
    det = ep["detector"]
    det_params = ", ".join(f"{k} = {v!r}" for k, v in det.items() if k != "name")
    lines = [("mesh", f"{ctx['mesh']['path']} ({ctx['mesh']['vertices']} vertices, {ctx['mesh']['faces']} faces)"),
             ("head", f"vertex {ctx['head']}")]
    if ctx.get("repair"):
        r = ctx["repair"]
        lines.append(("repair", f"{r['config'].get('name')}: {r.get('summary') or ''} "
                                f"({r['work_vertices']} vertices, {r['work_faces']} faces); every variant "
                                f"repairs the same way, the field picture shows the repaired mesh"))
    lines.append(("endpoints", f"detected once by '{det.get('name')}'"
                               f"{' (' + det_params + ')' if det_params else ''}: "
                               f"{len(ep['vertices'])} extremities, vertices {ep['vertices']}"))
    lines.append(("how", "every variant then runs with endpoints.name = \"manual\" at those vertices; "
                         "manual endpoints get the same Dirichlet values as auto (surface distance "
                         "from the head), so every variant has the same constraints. Each variant "
                         "runs on its own copy of the mesh: its timings include the set-up "
                         "(adjacency, Laplacian, factorisations) it needs."))
    st = ctx.get("shared_timings") or {}
    if st:
        lines.append(("shared", ", ".join(f"{k} {v:.3f} s" for k, v in st.items())
                      + " (the detection run; not in the variants' timings)"))
    if has_truth:
        lines.append(("truth", f"{ctx['truth']}: distances in % of the mesh's largest bounding-box "
                               f"side, F1 of joints within 5 % of it (docs/evaluation.md)"))
    if ctx.get("command"):
        lines.append(("command", ctx["command"]))
    lines.append(("skelframe", ctx.get("skelframe", "")))

    sections = []
    for oc in result.outcomes:
        v = oc.variant
        over = ", ".join(v.overrides)
        parts = [f'<h2 id="{e(v.slug)}">{e(v.name)}</h2>',
                 f'<p class="muted">overrides: <code>{e(over)}</code>; files: '
                 f'<code>variants/{e(v.slug)}/</code></p>']
        if oc.error:
            parts.append(f'<p class="err">failed in {e(str(oc.failed_stage))}: {e(oc.error)}</p>')
        cfg = oc.figures.get("config") or {}
        if cfg:
            fcfg = cfg.get("field", {})
            gcfg = cfg.get("graph", {})
            parts.append('<p class="muted">field: <code>' + e(json.dumps(fcfg)) + '</code>; graph: <code>'
                         + e(json.dumps(gcfg)) + "</code>"
                         + (f"; σ used {e(_fmt(oc.figures.get('sigma'), 4))}, β used "
                            f"{e(_fmt(oc.figures.get('beta'), 4))}" if "sigma" in oc.figures else "")
                         + "</p>")
        if oc.pictures:
            parts.append('<div class="pics">'
                         f'<figure>{_img(oc.pictures.get("field"), "field " + v.name)}'
                         f'<figcaption>field on the mesh</figcaption></figure>'
                         f'<figure>{_img(oc.pictures.get("skeleton"), "skeleton " + v.name)}'
                         f'<figcaption>skeleton</figcaption></figure></div>')
        sections.append("\n".join(parts))

    data = {"context": ctx, "variants": [
        {"name": oc.variant.name, "slug": oc.variant.slug, "overrides": list(oc.variant.overrides),
         "ok": oc.ok, "error": oc.error, "failed_stage": oc.failed_stage, **oc.figures}
        for oc in result.outcomes]}
    notes = """Critical points: nodes of the contour graph by kind, before and after σ/β filtering
(loops = independent cycles). Field extrema: strict local minima / maxima of the field on the mesh
edges, in brackets those that are neither the head nor an extremity. Timings in seconds per stage of
each variant's run, cold (see "how")."""
    return _page(_page_title("", ctx), lines, "variants", head, rows, notes, sections, data)


def write_report(result: CompareResult, outdir: str | Path) -> Path:
    """Write (again) ``report.html`` of an existing :class:`CompareResult` into ``outdir``."""
    from ..atomic import write_text_atomic

    path = Path(outdir) / "report.html"
    write_text_atomic(path, report_html(result))
    return path


# ---------------------------------------------------------------------------------------
# the command line
# ---------------------------------------------------------------------------------------
def _base_config(args) -> dict:
    """The config every variant shares, built as ``skelframe run`` builds its own."""
    config = load_config(args.config) if args.config else {}
    if args.template is not None:
        config = merge(config, {"template": {"name": args.template}})
    config = apply_overrides(config, args.overrides)
    if args.endpoints is not None and args.endpoints.strip() == "auto":
        config = merge(config, {"endpoints": {"name": "auto"}})
    return config


def _plural(n: int, word: str) -> str:
    """``1 variant``, ``2 variants``."""
    return f"{n} {word}{'' if n == 1 else 's'}"


def _mesh_and_head(args, base: dict, registry):
    """The mesh of ``args.mesh`` and the seconds reading it took, its head vertex
    (``--head``; ``auto`` found once, so that every variant starts from the same head) and
    ``base`` with the endpoints ``--endpoints`` names."""
    from ..meshio import load_mesh
    from ..picking import named_endpoints, resolve_head

    t0 = time.perf_counter()
    mesh = load_mesh(args.mesh)
    load_s = time.perf_counter() - t0
    head = resolve_head(mesh, args.head)
    if head == "auto":
        head = _found_head(mesh, base, registry)
    return mesh, load_s, head, named_endpoints(base, mesh, args.endpoints, registry)


def _found_head(mesh, base: dict, registry) -> int:
    """``--head auto``: the ``head`` stage of the base config finds it (or the comparison
    stops with its reason); the vertex is printed."""
    from ..pipeline import Pipeline

    found = Pipeline(base, registry=registry).find_head(mesh)
    print(f"head: vertex {found.vertex} found from the shape ({found.method}, confidence "
          f"{found.confidence:.2f})", file=sys.stderr)
    return found.vertex


def _command_line(args) -> str:
    import shlex

    parts = ["skelframe", "compare", args.mesh, "--head", args.head, "-o", args.out]
    for opt, val in (("--field", args.field), ("--skinning", getattr(args, "skinning", None)),
                     ("--truth", args.truth), ("--truth-skin", getattr(args, "truth_skin", None)),
                     ("--config", args.config), ("--endpoints", args.endpoints),
                     ("--template", args.template)):
        if val is not None:
            parts += [opt, val]
    for v in args.vary:
        parts += ["--vary", v]
    for s in args.overrides:
        parts += ["--set", s]
    return " ".join(shlex.quote(str(p)) for p in parts)


def run_from_args(args) -> int:
    """``skelframe compare``: check every input, run the variants, print where the report is."""
    from .evaluation import read_skeleton
    from ..pipeline import ensure_writable_dir

    if getattr(args, "skinning", None) is not None:
        from .compare_skinning import _run_skinning_from_args   # it imports this module

        return _run_skinning_from_args(args)
    if getattr(args, "truth_skin", None) is not None:
        raise ConfigError("--truth-skin scores skin weights: it goes with --skinning A,B,...")
    registry = get_registry()
    base = _base_config(args)
    fields = None if args.field is None else [f for f in args.field.split(",")]
    variants = plan_variants(base, fields, args.vary, registry)  # bad input fails here
    truth = read_skeleton(args.truth) if args.truth else None
    out = Path(args.out)
    ensure_writable_dir(out, create=False)    # made when the work starts, after the checks
    mesh, load_s, head, base = _mesh_and_head(args, base, registry)
    progress = Progress()
    progress.say(f"{mesh.path}: {mesh.n_vertices} vertices, {mesh.n_faces} faces; head {head}; "
                 f"{_plural(len(variants), 'variant')}")
    result = compare(mesh, head, out, variants, base, truth=truth, truth_path=args.truth,
                     registry=registry, progress=progress, load_seconds=load_s,
                     command=_command_line(args))
    failed = [oc for oc in result.outcomes if not oc.ok]
    print(f"compared {_plural(len(result.outcomes), 'variant')}"
          + (f" ({len(failed)} failed: {', '.join(oc.variant.name for oc in failed)})" if failed else ""))
    print(f"report: {out / 'report.html'}")
    print(f"summary: {out / 'summary.png'}")
    return 0
