"""The pipeline: stages run in order, each timed, the exact config recorded.

    mesh ─repair─▶ Mesh ─endpoints─▶ Endpoints ─field─▶ ScalarField ─graph─▶ ContourGraph
         ─embedder─▶ Skeleton ─template─▶ Skeleton ─▶ Rig ─exporters─▶ files
"""
from __future__ import annotations

import copy
import os
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .artifacts import ContourGraph, Endpoints, Mesh, Rig, ScalarField, Skeleton
from .atomic import publish_dir
from .config import DEFAULT_CONFIG, STAGE_TABLES, merge
from .meshio import check_mesh
from .errors import ConfigError, SkelframeError, StageError
from .progress import Progress
from .registry import Registry, get_registry
from .topology import mesh_report

__all__ = ["Pipeline", "RunResult"]


@dataclass
class RunResult:
    """Everything a run produced.

    Attributes
    ----------
    mesh : Mesh
        The input mesh (what exporters bind to).
    work_mesh : Mesh
        The mesh the skeleton was computed on (the input, or a repaired proxy).
    endpoints, field, graph : artifacts of those stages
    raw_skeleton : Skeleton
        The embedder's output, before any template.
    skeleton : Skeleton
        The final skeleton.
    config : dict
        The config that ran, every stage's parameters resolved: feed it back to repeat the run.
    timings : dict
        Seconds per stage kind, plus ``load`` (if the pipeline read the file) and ``total``.
    info : dict
        Per-stage reports (repair, template decision, graph counts ...).
    """

    mesh: Mesh
    work_mesh: Mesh
    endpoints: Endpoints
    field: ScalarField
    graph: ContourGraph
    raw_skeleton: Skeleton
    skeleton: Skeleton
    config: dict
    timings: dict
    info: dict = field(default_factory=dict)

    @property
    def rig(self) -> Rig:
        return Rig(self.skeleton, self.mesh)


class Pipeline:
    """A configured sequence of stages.

    Parameters
    ----------
    config : dict, optional
        Tables by stage kind (``{"field": {"name": "harmonic"}}``), merged over
        :data:`skelframe.config.DEFAULT_CONFIG`.
    registry : Registry, optional
        Defaults to the process-wide registry of installed plugins.

    Examples
    --------
    >>> from skelframe import Pipeline, load_mesh
    >>> result = Pipeline({"template": {"name": "none"}}).run(load_mesh("fox.ply"), head=148)
    >>> result.skeleton.joints.shape            # doctest: +SKIP
    (23, 3)
    """

    def __init__(self, config: dict | None = None, registry: Registry | None = None):
        self.registry = registry or get_registry()
        self.config = merge(DEFAULT_CONFIG, config or {})
        # build every explicitly named stage now, so a bad name or parameter fails before work
        self._stages = {}
        for kind in STAGE_TABLES:
            table = dict(self.config[kind])
            name = table.pop("name", None)
            if name is None:
                raise ConfigError(f"config: [{kind}] needs a name")
            if name in ("auto", "none") and kind in ("repair", "template"):
                if table:
                    raise ConfigError(f"config: [{kind}] name = {name!r} takes no parameters, got {', '.join(table)}")
                self._stages[kind] = name
            else:
                self._stages[kind] = self.registry.create(kind, name, table)
        self.export_formats = self._resolve_formats(self.config["export"].get("formats", "default"))
        extra = set(self.config["export"]) - {"formats"} - set(self.registry.names("exporter"))
        if extra:
            raise ConfigError(f"config: [export] has unknown key(s) {', '.join(sorted(extra))}; "
                              f"it takes formats and one sub-table per exporter")
        self._exporters = {fmt: self.registry.create("exporter", fmt, self.config["export"].get(fmt, {}))
                           for fmt in self.export_formats}

    # -- running ------------------------------------------------------------------------
    def run(self, mesh: Mesh, head: int, progress: Progress | None = None,
            load_seconds: float = 0.0) -> RunResult:
        """Run every stage on ``mesh`` from the head vertex ``head``.

        Parameters
        ----------
        mesh : Mesh
        head : int
            Vertex id on the middle of the head.
        progress : Progress, optional
        load_seconds : float
            Time already spent reading the mesh, counted in ``timings["total"]``.
        """
        progress = progress or Progress(enabled=False)
        progress.total = progress.total or 6
        check_mesh(mesh)   # the CLI's reader checks too; code calling the API gets the same errors
        if not 0 <= int(head) < mesh.n_vertices:
            raise SkelframeError(f"head vertex {head} is out of range (the mesh has {mesh.n_vertices} vertices)")
        timings: dict[str, float] = {}
        if load_seconds:
            timings["load"] = round(load_seconds, 6)
        info: dict[str, Any] = {}
        ran = copy.deepcopy(self.config)
        t_start = time.perf_counter()

        def timed(kind, label, fn):
            t0 = time.perf_counter()
            with progress.step(label):
                out = fn()
            timings[kind] = round(time.perf_counter() - t0, 6)
            return out

        # repair
        repair = self._stages["repair"]
        fs = self._stages["field"]
        if repair in ("auto", "none"):
            # most meshes need no repair: let the field stage start on this one now, in the
            # background, while the mesh report and the endpoints run (a repaired mesh is a
            # new object, so a start made here for nothing changes no result)
            fs.prepare(mesh)
        if repair == "auto":
            repair = self._auto_repair(mesh)
        if repair == "none":
            work, report = mesh, {"stage": "none", "input": mesh_report(mesh)}
            progress.count += 1
            ran["repair"] = {"name": "none"}
        else:
            work, report = timed("repair", f"repair {repair.name}", lambda: repair.run(mesh))
            ran["repair"] = {"name": repair.name, **repair.get_params()}
        info["repair"] = report
        if work is not mesh:
            fs.release(mesh)
            fs.prepare(work)
        whead = int(head) if work is mesh else _nearest_vertex(work, mesh.vertices[int(head)])

        ep_stage = self._stages["endpoints"]
        for v in getattr(ep_stage, "vertices", None) or ():
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or not 0 <= int(v) < mesh.n_vertices:
                raise SkelframeError(f"endpoint vertex {v!r} is out of range (the mesh has {mesh.n_vertices} vertices)")
        if work is not mesh and getattr(ep_stage, "vertices", None):
            ep_stage = type(ep_stage)(**{**ep_stage.get_params(),
                                          "vertices": [_nearest_vertex(work, mesh.vertices[int(v)]) for v in ep_stage.vertices]})
        run_ep = getattr(ep_stage, "for_field", lambda _f: ep_stage)(self._stages["field"])
        endpoints = timed("endpoints", f"endpoints {ep_stage.name}", lambda: run_ep.run(work, whead))
        ran["endpoints"] = {"name": ep_stage.name, **self._stages["endpoints"].get_params()}

        fld = timed("field", f"field {fs.name}", lambda: fs.run(work, endpoints))
        ran["field"] = {"name": fs.name, **fs.get_params()}

        gb = self._stages["graph"]
        graph = timed("graph", f"graph {gb.name}", lambda: gb.run(work, fld, endpoints))
        ran["graph"] = {"name": gb.name, **gb.get_params()}
        info["graph"] = graph.info

        em = self._stages["embedder"]
        raw = timed("embedder", f"embedder {em.name}", lambda: em.run(work, fld, graph))
        ran["embedder"] = {"name": em.name, **em.get_params()}

        tp = self._stages["template"]
        if tp == "auto":
            tp, decision = self._auto_template(work, fld, graph, raw)
            info["template"] = decision
        if tp == "none":
            skel = raw
            progress.count += 1
            ran["template"] = {"name": "none"}
        else:
            skel = timed("template", f"template {tp.name}", lambda: tp.run(work, fld, graph, raw))
            ran["template"] = {"name": tp.name, **tp.get_params()}
        if not isinstance(skel, Skeleton) or skel.n_joints == 0:
            raise StageError("the pipeline produced no joint")
        ran["export"] = {"formats": list(self.export_formats),
                         **{fmt: exp.get_params() for fmt, exp in self._exporters.items() if exp.get_params()}}
        timings["total"] = round(time.perf_counter() - t_start + load_seconds, 6)
        return RunResult(mesh=mesh, work_mesh=work, endpoints=endpoints, field=fld, graph=graph,
                         raw_skeleton=raw, skeleton=skel, config=ran, timings=timings, info=info)

    def _auto_repair(self, mesh: Mesh):
        """No repair for a closed connected manifold; else ``auto`` picks from what is registered."""
        rep = mesh_report(mesh)
        if rep["closed_manifold"] and rep["components"] == 1:
            if rep["unreferenced_vertices"] == 0 and rep["degenerate_faces"] == 0:
                return "none"
            # a closed surface with loose vertices or zero-area faces only needs cleaning
            if "clean" in self.registry.names("repair"):
                return self.registry.create("repair", "clean")
        names = self.registry.names("repair")
        for choice in ("wrap", "clean"):
            if choice in names:
                return self.registry.create("repair", choice)
        return "none"

    def _auto_template(self, mesh, fld, graph, raw):
        scores = {}
        best, best_score = "none", 0.0
        for info in self.registry.infos("template"):
            try:
                score, evidence = info.cls.match(mesh, fld, graph, raw)
            except SkelframeError as exc:
                score, evidence = 0.0, {"error": str(exc)}
            scores[info.name] = {"score": round(float(score), 4), **evidence}
            if score > best_score:
                best, best_score = info.name, float(score)
        decision = {"chosen": best, "candidates": scores}
        return (best if best == "none" else self.registry.create("template", best)), decision

    # -- exporting ----------------------------------------------------------------------
    def _resolve_formats(self, formats) -> list[str]:
        names = self.registry.names("exporter")
        if formats in ("default", None):
            return [n for n in names if self.registry.info("exporter", n).cls.default]
        if isinstance(formats, str):
            formats = [x.strip() for x in formats.split(",") if x.strip()]
        if not formats:
            raise ConfigError("export.formats is empty; available: " + ", ".join(names))
        for f in formats:
            self.registry.info("exporter", f)  # raises with the list of available ones
        return list(dict.fromkeys(formats))

    def export(self, result: RunResult, outdir: str | Path) -> list[Path]:
        """Write every selected format into ``outdir``; all files appear, or none.

        Files are written into a staging folder inside ``outdir`` and moved into place
        only when every exporter has succeeded.
        """
        outdir = Path(outdir)
        ensure_writable_dir(outdir)
        staging = Path(tempfile.mkdtemp(prefix=".skelframe-", dir=outdir))
        try:
            for exp in self._exporters.values():
                exp.write(result, staging / exp.filename)
            return publish_dir(staging, outdir)
        finally:
            if staging.exists():
                import shutil
                shutil.rmtree(staging, ignore_errors=True)


def ensure_writable_dir(outdir: Path, create: bool = True) -> None:
    """Raise a one-line error if ``outdir`` cannot be written; create it when ``create``.

    With ``create=False`` (the check the CLI makes before any work) nothing is made on disk:
    a missing folder is judged by its nearest existing parent, so a run that fails later
    leaves no empty output folder behind.
    """
    outdir = Path(outdir)
    try:
        if create:
            outdir.mkdir(parents=True, exist_ok=True)
        if outdir.exists():
            if not outdir.is_dir():
                raise NotADirectoryError(20, "Not a directory")
            probe = tempfile.NamedTemporaryFile(dir=outdir, prefix=".skelframe-probe-", delete=True)
            probe.close()
            return
        parent = outdir.parent
        while not parent.exists() and parent != parent.parent:
            parent = parent.parent
        if not parent.is_dir():
            raise NotADirectoryError(20, f"{parent} is not a folder")
        if not os.access(parent, os.W_OK | os.X_OK):
            raise PermissionError(13, "Permission denied")
    except OSError as exc:
        raise SkelframeError(f"cannot write to output folder {outdir}: {exc.strerror or exc}") from None


def _nearest_vertex(mesh: Mesh, p: np.ndarray) -> int:
    return int(np.argmin(np.linalg.norm(mesh.vertices - p, axis=1)))
