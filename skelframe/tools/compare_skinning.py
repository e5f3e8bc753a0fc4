"""Compare skinning methods on one mesh: ``skelframe compare --skinning rigid,heat``.

:func:`compare_skinning` computes the skeleton **once** (one run of the base config with
``skinning = none``, recorded as ``DIR/variants/skeleton.json``) and runs every skinning stage
on that skeleton and the input mesh, each cold on a fresh run context; with ``--truth`` every
method also skins the artist's skeleton (its ``deforms`` flags honoured), and with
``--truth-skin`` those weights are scored against the artist's, RigNet's way
(:mod:`skelframe.tools.skin_scores`): only weights on the same joints can be compared joint
by joint, so skelframe's skeleton gets pictures and figures but no scores::

    DIR/report.html, DIR/summary.png     one row per method and skeleton; weights pictures
    DIR/variants/skeleton.json           the one skeleton run
    DIR/variants/<method>/weights.png    on skelframe's skeleton (weights_truth.png: the artist's)
    DIR/variants/truth_skin.png          the artist's weights (with --truth-skin)

The outputs are staged and published as :mod:`skelframe.tools.compare` does (a failed or
interrupted command leaves the previous report as it was), into the same
:class:`~skelframe.tools.compare.CompareResult` and the same report page; a failing method
is a result, shown in the report.
"""
from __future__ import annotations

import copy
import html
import json
import os
import shutil
import tempfile
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from .. import __version__
from ..artifacts import Mesh
from ..config import merge
from ..errors import ConfigError, SkelframeError
from ..jsonable import to_jsonable
from ..progress import Progress
from ..registry import Registry, get_registry
from .compare import (PICTURE_FACES, PICTURE_SIZE, PICTURE_VIEWS, CompareResult, _StageTracker, _mesh_and_head,
                      _base_config, _command_line, _fmt, _img, _one_line, _page, _page_title,
                      _plural, _publish, _slug, _td)

__all__ = ["SkinMethod", "SkinOutcome", "plan_skinning", "compare_skinning",
           "skinning_report_html", "with_deforms", "SKELETONS"]

#: the skeletons a skinning comparison skins: skelframe's (always) and the artist's (--truth)
SKELETONS = {"skelframe": "skelframe's skeleton", "truth": "artist's skeleton"}


@dataclass(frozen=True)
class SkinMethod:
    """One skinning stage of a comparison.

    Attributes
    ----------
    name : str
        The registered skinning stage.
    slug : str
        Folder name under ``variants/``.
    params : dict
        Its parameters: the base config's ``[skinning]`` table when that names this stage,
        else none (the stage's defaults).
    """

    name: str
    slug: str
    params: dict


@dataclass
class SkinOutcome:
    """What one method made on one skeleton, or how it failed.

    Attributes
    ----------
    method : SkinMethod
    skeleton : str
        A key of :data:`SKELETONS`.
    ok : bool
    error, failed_stage : str or None
        As :class:`VariantOutcome` (``"skinning heat"``, ``"pictures"``).
    figures : dict
        JSON-serialisable: ``seconds`` (the stage's run), ``imported`` (packages the run
        imported first in this process, whose import is in ``seconds``), the
        :func:`~skelframe.tools.skin_scores.skin_figures` (``joints``, ``joints_weighted``,
        ``max_influences``, ``mean_influences``, ``vertices_weighted``), ``params``,
        ``info`` (the rig's), and ``scores`` (precision, recall, l1, weighted) on the
        artist's skeleton with a truth skin.
    pictures : dict
        ``{"weights": bytes}``: the weights preview.
    """

    method: SkinMethod
    skeleton: str
    ok: bool = False
    error: str | None = None
    failed_stage: str | None = None
    figures: dict = field(default_factory=dict)
    pictures: dict = field(default_factory=dict)

    @property
    def slug(self) -> str:
        """The table row's id: the method's slug, ``-truth`` on the artist's skeleton."""
        return self.method.slug + ("" if self.skeleton == "skelframe" else f"-{self.skeleton}")

    @property
    def picture_name(self) -> str:
        return "weights.png" if self.skeleton == "skelframe" else f"weights_{self.skeleton}.png"


def plan_skinning(base: dict, methods, registry: Registry | None = None) -> list[SkinMethod]:
    """The skinning stages to compare, each built once to check its parameters.

    Parameters
    ----------
    base : dict
        The shared config; its ``[skinning]`` table gives the parameters of the stage it
        names (``--set skinning.name=heat --set skinning.c=3``); the others run with their
        defaults.
    methods : sequence of str
        Registered skinning stage names, or ``["all"]``: every registered one.
    registry : Registry, optional

    Raises
    ------
    ConfigError
        An empty list, a name given twice, ``none``, an unknown stage, a parameter the
        stage refuses.
    """
    registry = registry or get_registry()
    names = [m.strip() for m in methods if m.strip()]
    avail = ", ".join(registry.names("skinning")) or "none"
    if names == ["all"]:
        names = list(registry.names("skinning"))
    if not names:
        raise ConfigError(f"--skinning got an empty list; available: {avail}")
    if len(set(names)) != len(names):
        raise ConfigError(f"--skinning: a method is given twice in {','.join(names)}")
    if "none" in names:
        raise ConfigError(f"--skinning: 'none' skips skinning, it has no weights to compare; available: {avail}")
    table = dict(base.get("skinning") or {})
    configured = table.pop("name", None)
    out, slugs = [], set()
    for name in names:
        if name not in registry.names("skinning"):
            raise ConfigError(f"--skinning: unknown skinning stage {name!r}; available: {avail}")
        params = table if name == configured else {}
        try:
            registry.create("skinning", name, params)
        except ConfigError as exc:
            raise ConfigError(f"--skinning {name}: {exc}") from None
        slug = base_slug = _slug(name)
        k = 2
        while slug in slugs:
            slug, k = f"{base_slug}-{k}", k + 1
        slugs.add(slug)
        out.append(SkinMethod(name, slug, copy.deepcopy(params)))
    return out


def with_deforms(skeleton, path) -> object:
    """``skeleton`` read from ``path`` (:func:`~skelframe.tools.evaluation.read_skeleton`)
    with the file's ``"deforms"`` flags in ``info["deforms"]``, matched by joint name.

    The skinning stages give no weight to a joint flagged false (a game rig's floor root);
    without any flag in the file the skeleton is returned as it is.
    """
    if "deforms" in (skeleton.info or {}):        # the reader kept them already
        return skeleton
    try:
        doc = json.loads(Path(path).read_text(encoding="utf-8"))
        records = {str(j.get("name")): j for j in doc["joints"] if isinstance(j, dict)}
    except (OSError, ValueError, KeyError, TypeError):
        return skeleton
    if not any("deforms" in r for r in records.values()):
        return skeleton
    flags = [bool(records.get(n, {}).get("deforms", True)) for n in skeleton.names]
    return replace(skeleton, info={**dict(skeleton.info or {}), "deforms": flags})


def _skin_once(stage, mesh: Mesh, skeleton):
    """(rig, seconds, packages first imported) of one cold run of a skinning stage."""
    import sys

    from ..artifacts import Rig
    from ..context import RunContext
    from ..errors import StageError
    from ..pipeline import takes_context

    before = set(sys.modules)
    t0 = time.perf_counter()
    with RunContext() as ctx:
        rig = stage.run(mesh, skeleton, context=ctx) if takes_context(stage.run) else stage.run(mesh, skeleton)
    seconds = time.perf_counter() - t0
    new = sorted({m.split(".")[0] for m in set(sys.modules) - before}
                 - {"skelframe", "skelframe_plugins"})
    new = [m for m in new if not m.startswith("_")]
    if not isinstance(rig, Rig) or rig.weights is None:
        raise StageError(f"skinning {stage.name}: run(mesh, skeleton) must return a Rig with weights, "
                         f"got {type(rig).__name__}")
    shape = (mesh.n_vertices, skeleton.n_joints)
    if tuple(rig.weights.shape) != shape:
        raise StageError(f"skinning {stage.name}: weights of shape {tuple(rig.weights.shape)}, expected {shape}")
    return rig, seconds, new


def _skin_variant(method: SkinMethod, key: str, skeleton, mesh: Mesh, registry: Registry,
                  vdir: Path, truth_skin, up, head_point) -> SkinOutcome:
    """One method on one skeleton; every exception of the run becomes part of the outcome."""
    from .render import render_skeleton
    from .skin_scores import scores, skin_figures

    oc = SkinOutcome(method, key)
    stage_label = f"skinning {method.name}"
    try:
        stage = registry.create("skinning", method.name, method.params)
        rig, seconds, imported = _skin_once(stage, mesh, skeleton)
        fig = {"seconds": round(seconds, 6), "imported": imported, **skin_figures(rig.weights),
               "params": to_jsonable(stage.get_params()), "info": to_jsonable(dict(rig.info))}
        if truth_skin is not None and key == "truth":
            stage_label = "scores"
            fig["scores"] = scores(rig.weights, truth_skin)
    except Exception as exc:  # noqa: BLE001 - a method that fails is a result to report
        oc.error, oc.failed_stage = _one_line(exc), stage_label
        return oc
    oc.figures = fig
    try:
        vdir.mkdir(parents=True, exist_ok=True)
        path = vdir / oc.picture_name
        render_skeleton(mesh, skeleton, path, views=PICTURE_VIEWS, size=PICTURE_SIZE, up=up,
                        head=head_point, max_faces=PICTURE_FACES, weights=rig.weights)
        oc.pictures["weights"] = path.read_bytes()
    except Exception as exc:  # noqa: BLE001 - the figures stand; say what could not be drawn
        oc.error, oc.failed_stage = _one_line(exc), "pictures"
    oc.ok = True
    return oc


def compare_skinning(mesh: Mesh, head: int, outdir: str | Path, methods: list[SkinMethod],
                     base: dict, truth=None, truth_path: str | None = None, truth_skin=None,
                     truth_skin_path: str | None = None, registry: Registry | None = None,
                     progress: Progress | None = None, load_seconds: float = 0.0,
                     command: str | None = None) -> CompareResult:
    """Compute the skeleton once, skin it with every method, write the report into ``outdir``.

    Parameters
    ----------
    mesh : Mesh
        The input mesh (``vertices (n, 3)``): what every method binds.
    head : int
    outdir : str or Path
        ``report.html``, ``summary.png`` and ``variants/`` are replaced, as by :func:`compare`.
    methods : list of SkinMethod
        From :func:`plan_skinning`.
    base : dict
        The config of the one skeleton run (its ``[skinning]`` table is not run there).
    truth : Skeleton, optional
        An artist's skeleton of ``mesh`` (:func:`with_deforms`): every method skins it too,
        and skelframe's skeleton is evaluated against it.
    truth_skin : (n, j) float array, optional
        The artist's weights on ``truth``'s joints
        (:func:`~skelframe.tools.skin_scores.read_skin`): adds RigNet's precision, recall
        and L1 to the rows on the artist's skeleton.
    truth_path, truth_skin_path, registry, progress, load_seconds, command
        As :func:`compare`.

    Returns
    -------
    CompareResult
        ``outcomes``: one :class:`SkinOutcome` per method and skeleton, method outermost.

    Raises
    ------
    SkelframeError
        The skeleton run failed, or the output folder cannot be written. A failing method
        does not raise.
    """
    from ..pipeline import Pipeline, ensure_writable_dir
    from .render import render_skeleton, view_frames
    from .skin_scores import skin_figures

    registry = registry or get_registry()
    if not methods:
        raise ConfigError("nothing to compare: no skinning method")
    if truth_skin is not None and truth is None:
        raise ConfigError("a truth skin needs the truth skeleton its joints belong to")
    out = Path(outdir)
    ensure_writable_dir(out)
    progress = progress or Progress()
    keys = ["skelframe"] + (["truth"] if truth is not None else [])
    progress.total = 2 + len(methods) * len(keys)

    cfg = merge(base, {"skinning": {"name": "none"}, "export": {"formats": ["json"]}})
    pipe = Pipeline(cfg, registry=registry)
    tracker = _StageTracker()
    with progress.step("the skeleton (one run of the base config, without skinning)"):
        try:
            res = pipe.run(mesh, head, progress=tracker)
        except SkelframeError as exc:
            raise SkelframeError(f"the skeleton run failed in {tracker.current}: {exc}") from None
    skeletons = {"skelframe": res.skeleton}
    if truth is not None:
        skeletons["truth"] = truth
    head_point = np.asarray(mesh.vertices[int(head)], dtype=float)
    u = view_frames(mesh, ("front",), skeletons=(res.skeleton,), head=head_point)[0][1][1]
    k = int(np.argmax(np.abs(u)))
    up = np.zeros(3)
    up[k] = np.sign(u[k])
    context = {
        "mode": "skinning",
        "skelframe": __version__,
        "command": command,
        "mesh": {"path": mesh.path, "vertices": mesh.n_vertices, "faces": mesh.n_faces},
        "head": int(head),
        "skeleton": {"joints": int(res.skeleton.n_joints), "template": res.skeleton.template,
                     "timings": dict(res.timings), "config": to_jsonable(res.config)},
        "shared_timings": {"load": round(load_seconds, 6)} if load_seconds else {},
        "truth": truth_path,
        "truth_joints": int(truth.n_joints) if truth is not None else None,
        "truth_skin": truth_skin_path,
        "truth_skin_figures": skin_figures(truth_skin) if truth_skin is not None else None,
        "methods": [m.name for m in methods],
        "up": [float(x) for x in up],
    }
    if truth is not None:
        from .evaluation import evaluate

        try:
            ev = evaluate(res.skeleton, truth, mesh)
            context["skeleton"]["metrics"] = to_jsonable(
                {k: ev["metrics"][k] for k in ("cd_j2j", "cd_b2b", "f1")})
        except SkelframeError as exc:
            context["skeleton"]["metrics_error"] = str(exc)

    staging = Path(tempfile.mkdtemp(prefix=".skelframe-compare-", dir=out))
    try:
        (staging / "variants").mkdir()
        # variants/skeleton.json: the json exporter's record of the skeleton run (exported
        # apart, so that only the exporter's own file lands in variants/)
        for f in pipe.export(res, staging / "run"):
            os.replace(f, staging / "variants" / f.name)
        pictures = {}
        if truth_skin is not None:
            path = staging / "variants" / "truth_skin.png"
            render_skeleton(mesh, truth, path, views=PICTURE_VIEWS, size=PICTURE_SIZE, up=up,
                            head=head_point, max_faces=PICTURE_FACES, weights=truth_skin)
            pictures["truth_skin"] = path.read_bytes()
        outcomes = []
        for m in methods:
            for key in keys:
                with progress.step(f"{m.name} on {SKELETONS[key]}"):
                    oc = _skin_variant(m, key, skeletons[key], mesh, registry,
                                       staging / "variants" / m.slug, truth_skin, up, head_point)
                if oc.error:
                    progress.say(f"  {m.name} on {SKELETONS[key]}: failed in {oc.failed_stage}: {oc.error}")
                outcomes.append(oc)
        result = CompareResult(outcomes, to_jsonable(context), pictures=pictures)
        with progress.step("writing report.html and summary.png"):
            _skinning_summary_png(result, staging / "summary.png")
            (staging / "report.html").write_text(skinning_report_html(result), encoding="utf-8")
            result.files = _publish(staging, out)
        return result
    finally:
        shutil.rmtree(staging, ignore_errors=True)


def _skin_short(oc: SkinOutcome) -> str:
    f = oc.figures
    if "seconds" not in f:
        return f"failed in {oc.failed_stage}"
    line = (f"{f['seconds']:.3f} s{' (incl. first imports)' if f.get('imported') else ''}, "
            f"{f['joints_weighted']}/{f['joints']} joints, {f['max_influences']} infl. max")
    if f.get("scores"):
        s = f["scores"]
        line += f"\nprecision {s['precision']:.3f}, recall {s['recall']:.3f}, L1 {s['l1']:.3f}"
    return line


def _skinning_summary_png(result: CompareResult, path: Path) -> None:
    """A grid (Pillow): one column per method, one row per skeleton, the key figures above
    each picture; with a truth skin, the artist's weights in a last column."""
    from io import BytesIO

    from PIL import Image, ImageDraw

    from ..atomic import atomic_path
    from .sheet import font, line_height

    methods = list(dict.fromkeys(oc.method.slug for oc in result.outcomes))
    names = {oc.method.slug: oc.method.name for oc in result.outcomes}
    keys = list(dict.fromkeys(oc.skeleton for oc in result.outcomes))
    cells = {(oc.method.slug, oc.skeleton): oc for oc in result.outcomes}
    extra = result.pictures.get("truth_skin")
    cols = len(methods) + (1 if extra else 0)
    w, h = PICTURE_SIZE
    title_f, cap_f = font(18), font(13)
    head_h = int(line_height(title_f)) + 12
    cap_h = 2 * int(line_height(cap_f)) + 10
    im = Image.new("RGB", (cols * w, head_h + len(keys) * (cap_h + h)), "white")
    draw = ImageDraw.Draw(im)

    def cell(col, row, data, text, colour="#333333"):
        x, y = col * w, head_h + row * (cap_h + h)
        for i, line in enumerate(text.split("\n")):
            draw.text((x + w / 2, y + 4 + i * line_height(cap_f)), line, font=cap_f, fill=colour, anchor="ma")
        if data:
            with Image.open(BytesIO(data)) as pic:
                im.paste(pic.convert("RGB"), (x, y + cap_h))

    for c, slug in enumerate(methods):
        draw.text((c * w + w / 2, 6), names[slug], font=title_f, fill="#111111", anchor="ma")
        for r, key in enumerate(keys):
            oc = cells.get((slug, key))
            if oc is None:
                continue
            text = f"{SKELETONS[key]}: " + _skin_short(oc)
            cell(c, r, oc.pictures.get("weights"), text,
                 "#b00020" if "seconds" not in oc.figures else "#333333")
    if extra:
        c = len(methods)
        draw.text((c * w + w / 2, 6), "artist's weights", font=title_f, fill="#111111", anchor="ma")
        tf = result.context.get("truth_skin_figures") or {}
        cell(c, keys.index("truth"), extra,
             f"{SKELETONS['truth']}: {tf.get('joints_weighted')}/{tf.get('joints')} joints, "
             f"{tf.get('max_influences')} infl. max\n(the reference of the scores)")
    with atomic_path(path, suffix=".png") as tmp:
        im.save(tmp, format="PNG", compress_level=6)


def skinning_report_html(result: CompareResult) -> str:
    """The self-contained HTML report of a skinning comparison (no external resource)."""
    ctx = result.context
    e = html.escape
    has_scores = bool(ctx.get("truth_skin"))
    head = ['<th class="name">method</th>', '<th class="name">skeleton</th>', "<th>status</th>",
            "<th>seconds</th>", "<th>joints weighted</th>", "<th>max influences</th>",
            "<th>mean influences</th>", "<th>vertices weighted</th>"]
    if has_scores:
        head += ["<th>precision</th>", "<th>recall</th>", "<th>L1</th>"]
    rows = []
    for oc in result.outcomes:
        f = oc.figures
        cells = [_td("name", oc.method.name, "name"), _td("skeleton", SKELETONS[oc.skeleton], "name")]
        status = "ok" if oc.ok and not oc.error else (
            f"ok (no picture: {oc.error})" if oc.ok else f"failed in {oc.failed_stage}")
        cells.append(_td("status", status))
        if "seconds" in f:
            sec = _fmt(f["seconds"])
            if f.get("imported"):
                n_new = len(f["imported"])
                sec += f" (incl. first imports: {_plural(n_new, 'package')})"
            cells += [_td("seconds", sec),
                      _td("joints_weighted", f"{f['joints_weighted']} / {f['joints']}"),
                      _td("max_influences", str(f["max_influences"])),
                      _td("mean_influences", _fmt(f["mean_influences"], 2)),
                      _td("vertices_weighted", _fmt(f["vertices_weighted"], 3))]
            if has_scores:
                s = f.get("scores") or {}
                cells += [_td("precision", _fmt(s.get("precision"))), _td("recall", _fmt(s.get("recall"))),
                          _td("l1", _fmt(s.get("l1")))]
        else:
            cells.append(f'<td class="err" colspan="{len(head) - 3}">{e(oc.error or "")}</td>')
        cls = "variant" + ("" if oc.ok else " failed")
        rows.append(f'<tr class="{cls}" data-slug="{e(oc.slug)}">{"".join(cells)}</tr>')
    tf = ctx.get("truth_skin_figures")
    if tf:
        cells = [_td("name", "artist's weights", "name"), _td("skeleton", SKELETONS["truth"], "name"),
                 _td("status", "reference"), _td("seconds", ""),
                 _td("joints_weighted", f"{tf['joints_weighted']} / {tf['joints']}"),
                 _td("max_influences", str(tf["max_influences"])),
                 _td("mean_influences", _fmt(tf["mean_influences"], 2)),
                 _td("vertices_weighted", _fmt(tf["vertices_weighted"], 3)),
                 _td("precision", ""), _td("recall", ""), _td("l1", "")]
        rows.append(f'<tr class="reference" data-slug="truth-skin">{"".join(cells)}</tr>')

    sk = ctx["skeleton"]
    lines = [("mesh", f"{ctx['mesh']['path']} ({ctx['mesh']['vertices']} vertices, {ctx['mesh']['faces']} faces)"),
             ("head", f"vertex {ctx['head']}"),
             ("skeleton", f"computed once: {sk['joints']} joints, template {sk['template']}, "
                          f"{sk['timings'].get('total', 0):.3f} s (variants/skeleton.json; "
                          "skinning none in that run)")]
    if ctx.get("truth"):
        m = sk.get("metrics")
        lines.append(("truth", f"{ctx['truth']} ({ctx['truth_joints']} joints)"
                               + (f"; skelframe's skeleton against it: CD-J2J {_fmt(m['cd_j2j'], 2)} %, "
                                  f"CD-B2B {_fmt(m['cd_b2b'], 2)} %, F1 {_fmt(m['f1'], 3)}" if m else "")))
    if ctx.get("truth_skin"):
        lines.append(("truth skin", f"{ctx['truth_skin']}: the artist's weights on the artist's skeleton"))
    lines.append(("how", "every method skins the input mesh with the same skeleton: the one computed "
                         "once above"
                         + (" and, in its own rows, the artist's (joints flagged deforms = false get no "
                            "weight)" if ctx.get("truth") else "")
                         + ". Each run is cold (a fresh run context: its seconds include the set-up it "
                           "needs, e.g. a Laplacian); a package a method imports for the first time "
                           "in the process is in that run's seconds and named there."
                         + (" Precision, recall and L1 compare the weights on the artist's skeleton "
                            "with the artist's, RigNet's way: weights below 1e-3 and below 0.15 x the "
                            "vertex's largest are dropped and the rest renormalised on both sides, "
                            "then per vertex the precision and recall of its set of joints and the L1 "
                            "distance of its weights (0 to 2), averaged over the vertices. Weights on "
                            "skelframe's skeleton have other joints, so they get no scores."
                            if has_scores else "")))
    if ctx.get("command"):
        lines.append(("command", ctx["command"]))
    lines.append(("skelframe", ctx.get("skelframe", "")))

    sections = []
    if result.pictures.get("truth_skin"):
        sections.append('<h2 id="truth-skin">artist\'s weights</h2><div class="pics"><figure>'
                        + _img(result.pictures["truth_skin"], "artist's weights")
                        + "<figcaption>the artist's weights on the artist's skeleton</figcaption></figure></div>")
    by_method: dict = {}
    for oc in result.outcomes:
        by_method.setdefault(oc.method.slug, []).append(oc)
    for slug, ocs in by_method.items():
        m = ocs[0].method
        params = ocs[0].figures.get("params", m.params)
        parts = [f'<h2 id="{e(slug)}">{e(m.name)}</h2>',
                 f'<p class="muted">parameters: <code>{e(json.dumps(params))}</code>; files: '
                 f'<code>variants/{e(slug)}/</code></p>']
        figs = []
        for oc in ocs:
            if oc.error:
                parts.append(f'<p class="err">{e(SKELETONS[oc.skeleton])}: failed in '
                             f'{e(str(oc.failed_stage))}: {e(oc.error)}</p>')
            if oc.figures.get("info"):
                parts.append(f'<p class="muted">{e(SKELETONS[oc.skeleton])}, the stage\'s report: '
                             f'<code>{e(json.dumps(oc.figures["info"]))}</code></p>')
            if oc.figures.get("imported"):
                parts.append(f'<p class="muted">{e(SKELETONS[oc.skeleton])}: packages imported for '
                             f'the first time in this process during the run (in its seconds): '
                             f'{e(", ".join(oc.figures["imported"]))}</p>')
            if oc.pictures.get("weights"):
                figs.append(f'<figure>{_img(oc.pictures["weights"], m.name + " on " + SKELETONS[oc.skeleton])}'
                            f'<figcaption>{e(m.name)} on {e(SKELETONS[oc.skeleton])}</figcaption></figure>')
        if figs:
            parts.append('<div class="pics">' + "".join(figs) + "</div>")
        sections.append("\n".join(parts))

    data = {"context": ctx, "methods": [
        {"name": oc.method.name, "slug": oc.slug, "skeleton": oc.skeleton, "ok": oc.ok,
         "error": oc.error, "failed_stage": oc.failed_stage, **oc.figures}
        for oc in result.outcomes]}
    notes = """Seconds: the skinning stage's run, cold (see "how"). Joints weighted: joints with a
weight on some vertex, of the skeleton's joints. Influences: joints with a weight on a vertex, at
most and on average. Vertices weighted: the share with a weight. Pictures: every vertex in the
blend of its joints' colours by its weights (one colour per joint; a joint's dot and the bones
leaving it in its colour)."""
    return _page(_page_title(" --skinning", ctx), lines, "methods", head, rows, notes, sections, data)


def _run_skinning_from_args(args) -> int:
    """``skelframe compare --skinning``: check every input, skin, print where the report is."""
    from .evaluation import read_skeleton
    from .skin_scores import read_skin
    from ..pipeline import Pipeline, ensure_writable_dir

    registry = get_registry()
    if args.field is not None or args.vary:
        raise ConfigError("--skinning compares skinning methods on one skeleton; it does not "
                          "combine with --field or --vary (run two comparisons)")
    base = _base_config(args)
    methods = plan_skinning(base, args.skinning.split(","), registry)   # bad input fails here
    Pipeline(merge(base, {"skinning": {"name": "none"}}), registry=registry)
    truth = with_deforms(read_skeleton(args.truth), args.truth) if args.truth else None
    skin_path = getattr(args, "truth_skin", None)
    if skin_path is not None and truth is None:
        raise ConfigError("--truth-skin needs --truth: the artist's skeleton its joints belong to")
    out = Path(args.out)
    ensure_writable_dir(out, create=False)    # made when the work starts, after the checks
    mesh, load_s, head, base = _mesh_and_head(args, base, registry)
    truth_skin = read_skin(skin_path, truth, mesh.n_vertices) if skin_path is not None else None
    progress = Progress()
    progress.say(f"{mesh.path}: {mesh.n_vertices} vertices, {mesh.n_faces} faces; head {head}; "
                 f"{_plural(len(methods), 'skinning method')}")
    result = compare_skinning(mesh, head, out, methods, base, truth=truth, truth_path=args.truth,
                              truth_skin=truth_skin, truth_skin_path=skin_path, registry=registry,
                              progress=progress, load_seconds=load_s, command=_command_line(args))
    failed = sorted({oc.method.name for oc in result.outcomes if not oc.ok})
    print(f"compared {_plural(len(methods), 'skinning method')}"
          + (f" ({len(failed)} failed: {', '.join(failed)})" if failed else ""))
    print(f"report: {out / 'report.html'}")
    print(f"summary: {out / 'summary.png'}")
    return 0
