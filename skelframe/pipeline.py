"""The pipeline: stages run in order, each timed, the exact config recorded.

    (head ─▶ Head: only for head="auto" or an exporter's source_up_axis = "auto")
    mesh ─repair─▶ Mesh ─endpoints─▶ Endpoints ─field─▶ ScalarField ─graph─▶ ContourGraph
         ─embedder─▶ Skeleton ─template─▶ Skeleton ─skinning─▶ Rig ─exporters─▶ files
"""
from __future__ import annotations

import copy
import dataclasses
import inspect
import operator
import os
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .artifacts import ContourGraph, Endpoints, Head, Mesh, Rig, ScalarField, Skeleton
from .config import DEFAULT_CONFIG, STAGE_TABLES, merge
from .context import RunContext
from .limb_audit import dropped_limbs
from .meshio import check_mesh
from .outputs import check_outdir, publish
from .errors import ConfigError, SkelframeError, StageError
from .progress import Progress
from .registry import Registry, get_registry
from .picking import nearest_vertex
from .topology import mesh_report

__all__ = ["Pipeline", "RunResult"]


@dataclass
class RunResult:
    """Everything a run produced.

    Attributes
    ----------
    mesh : Mesh
        The input mesh (what exporters bind to).
    work_mesh : Mesh or None
        The mesh the skeleton was computed on (the input, or a repaired proxy); ``None`` when
        no skeleton was computed (``skelframe skin`` binds a skeleton read from a file).
    endpoints, field, graph : artifacts of those stages, or None
        ``None`` when those stages did not run (``skelframe skin``); exporters then write
        nothing about them.
    raw_skeleton : Skeleton or None
        The embedder's output, before any template (``None`` when no embedder ran).
    skeleton : Skeleton
        The final skeleton (required).
    config : dict
        The config that ran, every stage's parameters resolved: feed it back to repeat the run
        (a ``skelframe skin`` result holds only its ``skinning`` and ``export`` tables).
    timings : dict
        Seconds per stage kind, plus ``load`` (if the pipeline read the file) and ``total``.
    info : dict
        Per-stage reports (repair, template decision, graph counts ...); a ``skelframe skin``
        result has ``source_skeleton``, the record of the file it read
        (:meth:`skelframe.skeletonio.SkeletonFile.record`).
    rig : Rig
        ``skeleton`` bound to ``mesh``: with the skinning stage's ``weights`` (``(n, j)``
        sparse), or without weights (``weights is None``, exporters then bind each vertex
        rigidly) when no skinning ran (``skinning.name = "none"``, or a result built by hand).
    """

    # the fields keep their positions; those after the optional ones need defaults too, and
    # skeleton (required) is checked in __post_init__. ``field = None`` below shadows
    # dataclasses.field in the class body, hence dataclasses.field after it
    mesh: Mesh
    work_mesh: Mesh | None = None
    endpoints: Endpoints | None = None
    field: ScalarField | None = None
    graph: ContourGraph | None = None
    raw_skeleton: Skeleton | None = None
    skeleton: Skeleton | None = None
    config: dict = dataclasses.field(default_factory=dict)
    timings: dict = dataclasses.field(default_factory=dict)
    info: dict = dataclasses.field(default_factory=dict)
    rig: Rig | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.skeleton, Skeleton):
            raise TypeError(f"RunResult needs a skeleton, got {type(self.skeleton).__name__}")
        if self.rig is None:
            self.rig = Rig(self.skeleton, self.mesh)


#: the margin a template's score must have over the runner-up's for ``template = "auto"`` to
#: choose it (:meth:`Pipeline._auto_template`); ``[template] min_confidence`` overrides it.
#: Chosen by benchmarks/template_confidence.py on each half of the dev meshes (0.4 on one
#: half, 0.2 on the other): the smaller, which keeps every right decision of both halves
TEMPLATE_MIN_CONFIDENCE = 0.2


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
    The fox that ships with skelframe (run from the repository's root), head at vertex 148:

    >>> from skelframe import Pipeline, load_mesh
    >>> mesh = load_mesh("examples/fox/fox.ply")
    >>> result = Pipeline({"template": {"name": "none"}}).run(mesh, head=148)
    >>> result.skeleton.joints.shape
    (28, 3)
    >>> result.endpoints.info["head"]["why"]     # the click was on the top of the snout
    'moved to the tip of the head, then onto the mirror plane'
    >>> result.skeleton.template
    'none'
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
            if name == "auto" and kind == "template":
                # each candidate decides (match) and runs with its own configured parameters:
                # [template] name = "auto" plus optional [template.biped] ... sub-tables
                self._stages[kind] = name
                self._candidates = self._template_candidates(table)
            elif (name in ("auto", "none") and kind in ("repair", "template")) or (
                    name == "none" and kind == "skinning"):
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

    def _template_candidates(self, tables: dict) -> dict:
        """The templates ``auto`` chooses from, built with their sub-tables' parameters, and
        ``min_confidence`` (see :meth:`_auto_template`)."""
        names = self.registry.names("template")
        tables = dict(tables)
        mc = tables.pop("min_confidence", TEMPLATE_MIN_CONFIDENCE)
        if isinstance(mc, bool) or not isinstance(mc, (int, float)) or not 0 <= mc <= 1:
            raise ConfigError(f"config: template.min_confidence must be a number in [0, 1], got {mc!r}")
        self._min_confidence = float(mc)
        for key, value in tables.items():
            if key not in names or not isinstance(value, dict):
                raise ConfigError(f"config: [template] name = \"auto\" takes one sub-table per template "
                                  f"({', '.join(names)}), got {key!r}")
        return {n: self.registry.create("template", n, tables.get(n, {})) for n in names}

    # -- running ------------------------------------------------------------------------
    def run(self, mesh: Mesh, head: int | str, progress: Progress | None = None,
            load_seconds: float = 0.0) -> RunResult:
        """Run every stage on ``mesh`` from the head vertex ``head``.

        Parameters
        ----------
        mesh : Mesh
        head : int or "auto"
            Vertex id on the middle of the head, or ``"auto"``: the ``head`` stage finds it
            from the shape, and the run stops with a :class:`~skelframe.errors.SkelframeError`
            when that stage is not confident (``result.info["head"]`` records what it found).
        progress : Progress, optional
        load_seconds : float
            Time already spent reading the mesh, counted in ``timings["total"]``.
        """
        if not (isinstance(head, str) and head == "auto"):
            try:   # an int or a numpy integer; not a bool, a float, a string or a point
                if isinstance(head, bool):
                    raise TypeError
                head = operator.index(head)
            except TypeError:
                shown = " ".join(repr(head).split())
                shown = shown if len(shown) <= 60 else shown[:57] + "..."
                raise SkelframeError(f"head must be an integer vertex id or \"auto\", got {type(head).__name__} "
                                     f"{shown}; pass a vertex id, or resolve a point first with "
                                     f"skelframe.picking.resolve_vertex(mesh, \"x,y,z\")") from None
        progress = progress or Progress(enabled=False)
        progress.total = progress.total or 7
        check_mesh(mesh)   # the CLI's reader checks too; code calling the API gets the same errors
        if head != "auto" and not 0 <= int(head) < mesh.n_vertices:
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

        head = self._find_head(mesh, head, timed, progress, ran, info)
        # one context per run: the derived data the stages share lives and dies with it
        context = RunContext(stages=self._stages)
        try:
            skel, work, endpoints, fld, graph, raw, rig = self._run_stages(
                mesh, int(head), context, timed, progress, ran, info)
        finally:
            context.close()
        if not isinstance(skel, Skeleton) or skel.n_joints == 0:
            raise StageError("the pipeline produced no joint")
        ran["export"] = {"formats": list(self.export_formats),
                         **{fmt: exp.get_params() for fmt, exp in self._exporters.items() if exp.get_params()}}
        timings["total"] = round(time.perf_counter() - t_start + load_seconds, 6)
        return RunResult(mesh=mesh, work_mesh=work, endpoints=endpoints, field=fld, graph=graph,
                         raw_skeleton=raw, skeleton=skel, config=ran, timings=timings, info=info, rig=rig)

    def needs_up_axis(self) -> bool:
        """Whether an exporter is set to ``source_up_axis = "auto"``: the run then asks the
        ``head`` stage for the file's up axis, even with a given head."""
        return any(exp.get_params().get("source_up_axis") == "auto" for exp in self._exporters.values())

    def find_head(self, mesh: Mesh, head: int | None = None, *, strict: bool = True) -> Head:
        """Run the ``head`` stage on ``mesh``: find the head (``head`` None) or keep ``head``,
        and find the file's up axis.

        Parameters
        ----------
        mesh : Mesh
        head : int, optional
            A given head vertex.
        strict : bool
            Refuse a found head the stage is not confident of (for rigging from it); False
            returns it anyway (its up axis is still the body's).

        Returns
        -------
        Head

        Raises
        ------
        SkelframeError
            ``strict``, asked to find the head, and the stage is not confident (its reason,
            one line).
        """
        finder = self._stages["head"]
        found = finder.run(mesh, head)
        if not isinstance(found, Head) or not 0 <= found.vertex < mesh.n_vertices:
            raise StageError(f"head {finder.name}: run(mesh, head) must return a Head with a vertex of "
                             f"the mesh, got {type(found).__name__}")
        if strict and head is None and not found.confident:
            raise SkelframeError(f"head auto: {found.reason}; give the head (--head VERTEX)")
        return found

    def _find_head(self, mesh: Mesh, head, timed, progress, ran, info) -> int:
        """The head vertex: ``head``, or the ``head`` stage's find for ``"auto"``; the stage
        also runs for a given head when an exporter needs the up axis. Records what it found
        under ``info["head"]``."""
        finder = self._stages["head"]
        ran["head"] = {"name": finder.name, **finder.get_params()}
        if head != "auto" and not self.needs_up_axis():
            return int(head)
        progress.total += 1
        found = timed("head", f"head {finder.name}",
                      lambda: self.find_head(mesh, None if head == "auto" else int(head)))
        info["head"] = found.record()
        return found.vertex

    def _run_stages(self, mesh: Mesh, head: int, context: RunContext, timed, progress, ran, info):
        """The stages of :meth:`run` in order, sharing ``context``; returns what they made."""
        repair = self._stages["repair"]
        fs = self._stages["field"]
        ep_stage = self._stages["endpoints"]
        ep_stage.check_mesh(mesh)            # a vertex the input does not have: before any work
        if repair in ("auto", "none"):
            # most meshes need no repair: let the field stage start on this one now, in the
            # background, while the mesh report and the endpoints run (a repaired mesh is a
            # new object, so a start made here for nothing changes no result)
            _call(fs.prepare, mesh, context=context)
        if repair == "auto":
            repair = self._auto_repair(mesh, context)
        if repair == "none":
            work, report = mesh, {"stage": "none", "input": mesh_report(mesh, context.store(mesh))}
            progress.count += 1
            ran["repair"] = {"name": "none"}
        else:
            work, report = timed("repair", f"repair {repair.name}", lambda: _call(repair.run, mesh, context=context))
            ran["repair"] = {"name": repair.name, **repair.get_params()}
        info["repair"] = report
        if work is not mesh:
            context.forget(mesh)             # lets go of a background build started on the input
            fs.release(mesh)
            _call(fs.prepare, work, context=context)
        whead = head if work is mesh else nearest_vertex(work, mesh.vertices[head])

        run_ep = ep_stage.for_mesh(mesh, work)
        endpoints = timed("endpoints", f"endpoints {ep_stage.name}", lambda: _call(run_ep.run, work, whead, context=context))
        ran["endpoints"] = {"name": ep_stage.name, **self._stages["endpoints"].get_params()}

        fld = timed("field", f"field {fs.name}", lambda: _call(fs.run, work, endpoints, context=context))
        ran["field"] = {"name": fs.name, **fs.get_params()}

        gb = self._stages["graph"]
        graph = timed("graph", f"graph {gb.name}", lambda: _call(gb.run, work, fld, endpoints, context=context))
        ran["graph"] = {"name": gb.name, **gb.get_params()}
        info["graph"] = graph.info

        em = self._stages["embedder"]
        raw = timed("embedder", f"embedder {em.name}", lambda: _call(em.run, work, fld, graph, context=context))
        ran["embedder"] = {"name": em.name, **em.get_params()}

        tp = self._stages["template"]
        if tp == "auto":
            tp, decision = self._auto_template(work, fld, graph, raw, context)
            info["template"] = decision
        if tp == "none":
            skel = raw
            progress.count += 1
            ran["template"] = {"name": "none"}
        else:
            skel = timed("template", f"template {tp.name}", lambda: _call(tp.run, work, fld, graph, raw, context=context))
            ran["template"] = {"name": tp.name, **tp.get_params()}
        # no limb disappears silently: the graph's pruned endpoints and the ones the template
        # left out, with the stage and the reason (skelframe.limb_audit)
        info["dropped_endpoints"] = dropped_limbs(raw, skel, endpoints, work.vertices,
                                                  graph.info.get("pruned_endpoints", ()),
                                                  "" if tp == "none" else tp.name)

        # skin weights bind the *input* mesh (what the exporters write) to the final skeleton
        sk = self._stages["skinning"]
        if sk == "none" or not isinstance(skel, Skeleton) or skel.n_joints == 0:
            rig = Rig(skel, mesh) if isinstance(skel, Skeleton) else None
            progress.count += 1
            ran["skinning"] = {"name": "none"}
        else:
            rig = timed("skinning", f"skinning {sk.name}", lambda: _call(sk.run, mesh, skel, context=context))
            if not isinstance(rig, Rig) or rig.mesh is not mesh or rig.skeleton is not skel:
                raise StageError(f"skinning {sk.name}: run(mesh, skeleton) must return a Rig of that "
                                 f"mesh and skeleton, got {type(rig).__name__}")
            ran["skinning"] = {"name": sk.name, **sk.get_params()}
            info["skinning"] = dict(rig.info)
        return skel, work, endpoints, fld, graph, raw, rig

    def _auto_repair(self, mesh: Mesh, context: RunContext):
        """No repair for a closed connected manifold with nothing to clean; else the registered
        repair stage that suits the mesh best (:meth:`RepairStage.suits`; ties: by name)."""
        rep = mesh_report(mesh, context.store(mesh))
        if (rep["closed_manifold"] and rep["components"] == 1 and rep["unreferenced_vertices"] == 0
                and rep["degenerate_faces"] == 0):
            return "none"
        best, best_score = "none", 0.0
        for name in sorted(self.registry.names("repair")):
            stage = self.registry.create("repair", name)
            score = float(stage.suits(rep))
            if score > best_score:
                best, best_score = stage, score
        return best

    def _auto_template(self, mesh, fld, graph, raw, context: RunContext):
        """Every registered template scores the run (its ``match``, on the instance that would
        run, with its configured parameters); the highest positive score wins, if it wins
        clearly.

        The decision's ``confidence`` is the winner's margin over the runner-up (scores are in
        [0, 1]: biped and quadruped share the paper's dot products, so a body they both half
        fit has a margin near 0). Below ``template.min_confidence`` the run abstains: the plain
        graph skeleton, with the reason recorded and printed, rather than a template that may
        be confidently wrong."""
        scores = {}
        best, best_score = "none", 0.0
        for info in self.registry.infos("template"):
            stage = self._candidates[info.name]
            try:
                score, evidence = _call(stage.match, mesh, fld, graph, raw, context=context)
            except SkelframeError as exc:
                score, evidence = 0.0, {"error": str(exc)}
            scores[info.name] = {"score": round(float(score), 4), **evidence}
            if score > best_score:
                best, best_score = stage, float(score)
        ranked = sorted((c["score"] for c in scores.values()), reverse=True) + [0.0, 0.0]
        confidence = round(ranked[0] - ranked[1], 4)
        decision = {"chosen": best if best == "none" else best.name, "candidates": scores,
                    "confidence": confidence, "min_confidence": self._min_confidence}
        if best != "none" and confidence < self._min_confidence:
            runner = max((n for n in scores if n != best.name), key=lambda n: (scores[n]["score"], n),
                         default=None)
            decision["chosen"] = "none"
            decision["abstained_from"] = best.name
            decision["reason"] = (f"{best.name} scored {scores[best.name]['score']:g}"
                                  + (f", {runner} {scores[runner]['score']:g}" if runner else "")
                                  + f": confidence {confidence:g} is below template.min_confidence "
                                    f"{self._min_confidence:g}")
            return "none", decision
        if best == "none":
            # say why, from each candidate's own evidence ("why" or "error" when it gives one)
            decision["reason"] = "no template scored above 0: " + "; ".join(
                f"{n} ({c.get('why') or c.get('error') or 'score 0'})" for n, c in scores.items())
        return best, decision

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

    def export(self, result: RunResult, outdir: str | Path, force: bool = False) -> list[Path]:
        """Write every selected format into ``outdir``; all files appear, or none.

        Files are written into a staging folder inside ``outdir`` and moved into place
        only when every exporter has succeeded; then the files of an earlier run that this
        one did not write again are removed (:mod:`skelframe.outputs`). A folder holding
        files skelframe did not write is refused unless ``force``.
        """
        outdir = Path(outdir)
        known = self.output_names()
        check_outdir(outdir, known, force)
        ensure_writable_dir(outdir)
        staging = Path(tempfile.mkdtemp(prefix=".skelframe-", dir=outdir))
        try:
            for exp in self._exporters.values():
                exp.write(result, staging / exp.filename)
            return publish(staging, outdir, known)
        finally:
            if staging.exists():
                import shutil
                shutil.rmtree(staging, ignore_errors=True)

    def output_names(self) -> list[str]:
        """The file names every registered exporter writes (what :mod:`skelframe.outputs`
        counts as skelframe's own in an output folder)."""
        return sorted({i.cls.filename for i in self.registry.infos("exporter") if i.cls.filename})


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


def _call(method, *args, context: RunContext):
    """``method(*args, context=context)`` when the stage method takes a ``context`` keyword,
    else ``method(*args)`` (a stage written without one keeps working)."""
    if takes_context(method):
        return method(*args, context=context)
    return method(*args)


def takes_context(method) -> bool:
    """Whether a stage method accepts a ``context`` keyword (by name or through ``**kwargs``);
    ``False`` when its signature cannot be read."""
    try:
        params = inspect.signature(method).parameters
    except (TypeError, ValueError):
        return False
    return "context" in params or any(p.kind is p.VAR_KEYWORD for p in params.values())


_takes_context = takes_context   # the name it had before
