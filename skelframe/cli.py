"""The ``skelframe`` command line.

    skelframe run MESH --head HEAD|auto -o OUTDIR [--endpoints auto|SPEC] [--template auto|none|NAME]
                  [--config FILE] [--set KEY=VALUE ...] [--export usd,bvh,json,png] [--force]
    skelframe skin MESH SKELETON -o OUTDIR [--config FILE] [--set skinning.KEY=VALUE ...]
                   [--export usd,bvh,json,png] [--force]
    skelframe plugins
    skelframe eval PRED.json TRUTH.json --mesh MESH
    skelframe compare MESH --head HEAD -o DIR [--field A,B] [--vary KEY=V1,V2] [--truth T.json]
    skelframe compare MESH --head HEAD -o DIR --skinning A,B [--truth T.json [--truth-skin S.json]]
    skelframe batch INPUTS -o OUTDIR [--heads FILE] [--head auto] [--workers N] [--resume] ...

Every error is one line, ``error: ...`` on stderr, with exit status 2 (set
``SKELFRAME_DEBUG=1`` to see the traceback instead).
"""
from __future__ import annotations

import argparse
import os
import sys
import time

from . import __version__
from .errors import SkelframeError

__all__ = ["main"]


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, not argparse's usage block
        raise SkelframeError(f"{message} (see '{self.prog} --help')")


def _build_parser(formats: str | None = None) -> argparse.ArgumentParser:
    """The command line; ``formats`` lists the exporters in ``run --help`` (loading the
    registry for it costs half a second, so only the help asks for it)."""
    p = _Parser(prog="skelframe", description="Animation skeletons from triangle meshes.")
    p.add_argument("--version", action="version", version=f"skelframe {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

    r = sub.add_parser("run", help="build a skeleton for a mesh")
    r.add_argument("mesh", metavar="MESH", help="mesh file (.obj .ply .stl .off .glb .gltf)")
    r.add_argument("--head", required=True, metavar="HEAD",
                   help="vertex on the middle of the head: an index (123), a point x,y,z, or auto "
                        "(found from the shape; stops with an error when unsure)")
    r.add_argument("-o", "--out", required=True, metavar="OUTDIR", help="output folder")
    r.add_argument("--endpoints", default=None, metavar="auto|SPEC",
                   help="'auto' (default) or a ';'-separated list of vertex indices or points")
    r.add_argument("--template", default=None, metavar="auto|none|NAME",
                   help="anatomy template (default auto)")
    r.add_argument("--config", default=None, metavar="FILE",
                   help="TOML/JSON config, or a previous skeleton.json to repeat its run")
    r.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a config value, e.g. graph.sigma=0.01 (repeatable)")
    r.add_argument("--export", default=None, metavar="FORMATS",
                   help="comma-separated formats to write" + (f": {formats}" if formats else "")
                        + " (default: every exporter marked as a default)")
    r.add_argument("--force", action="store_true",
                   help="write into an output folder that holds files skelframe did not write "
                        "(only skelframe's own files are replaced)")

    k = sub.add_parser("skin", help="bind a mesh to a skeleton from a file (an edited skeleton.json, "
                                    "an artist's joint list, a BVH) and write what run writes")
    k.add_argument("mesh", metavar="MESH", help="mesh file (.obj .ply .stl .off .glb .gltf), bound as loaded")
    k.add_argument("skeleton", metavar="SKELETON",
                   help="skeleton.json, a {\"joints\": [{\"name\", \"parent\", \"position\"}]} file, "
                        "or a .bvh in the mesh's units and up axis")
    k.add_argument("-o", "--out", required=True, metavar="OUTDIR", help="output folder")
    k.add_argument("--config", default=None, metavar="FILE",
                   help="TOML/JSON config or a previous skeleton.json: its [skinning] and [export] tables")
    k.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a skinning or export value, e.g. skinning.name=heat (repeatable)")
    k.add_argument("--export", default=None, metavar="FORMATS",
                   help="comma-separated formats to write" + (f": {formats}" if formats else "")
                        + " (default: every exporter marked as a default)")
    k.add_argument("--force", action="store_true",
                   help="write into an output folder that holds files skelframe did not write "
                        "(only skelframe's own files are replaced)")

    sub.add_parser("plugins", help="list every registered stage by kind")

    e = sub.add_parser("eval", help="compare a skeleton with a reference skeleton")
    e.add_argument("pred", metavar="PRED.json")
    e.add_argument("truth", metavar="TRUTH.json")
    e.add_argument("--mesh", required=True, metavar="MESH",
                   help="the mesh both skeletons belong to, in the same units and space (a skeleton "
                        "mostly outside its bounding box is an error)")
    e.add_argument("--json", action="store_true", help="print the figures as JSON")

    c = sub.add_parser("compare", help="run the pipeline once per field (or parameter value) "
                                       "and write an HTML report")
    c.add_argument("mesh", metavar="MESH", help="mesh file (.obj .ply .stl .off .glb .gltf)")
    c.add_argument("--head", required=True, metavar="HEAD",
                   help="vertex on the middle of the head: an index (123), a point x,y,z, or auto")
    c.add_argument("-o", "--out", required=True, metavar="DIR", help="output folder")
    c.add_argument("--field", default=None, metavar="A,B,...",
                   help="field solvers to compare (default: every registered one, "
                        "or only the config's when --vary is given)")
    c.add_argument("--vary", action="append", default=[], metavar="KEY=V1,V2,...",
                   help="also vary a config value, e.g. graph.sigma=0.005,0.01 "
                        "(repeatable: the cartesian product is run)")
    c.add_argument("--truth", default=None, metavar="TRUTH.json",
                   help="an artist's skeleton of the mesh: adds CD-J2J/CD-J2B/CD-B2B and F1 "
                        "(with --skinning: every method also skins it)")
    c.add_argument("--skinning", default=None, metavar="A,B,...",
                   help="compare skinning methods instead of fields: the skeleton is computed "
                        "once and each registered skinning stage named (or 'all') skins it")
    c.add_argument("--truth-skin", dest="truth_skin", default=None, metavar="SKIN.json",
                   help="with --skinning and --truth: the artist's skin weights "
                        "({\"joints\", \"indices\", \"weights\"}): adds RigNet's precision, "
                        "recall and L1 on the artist's skeleton")
    c.add_argument("--endpoints", default=None, metavar="auto|SPEC",
                   help="'auto' (default, detected once for all variants) or a ';'-separated list")
    c.add_argument("--template", default=None, metavar="auto|none|NAME",
                   help="anatomy template (default auto)")
    c.add_argument("--config", default=None, metavar="FILE",
                   help="TOML/JSON config every variant starts from")
    c.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a config value for every variant (repeatable)")

    b = sub.add_parser("batch", help="rig many meshes (a folder, a glob or a manifest) on "
                                     "worker processes: OUTDIR/<asset>/, results.csv, index.html")
    b.add_argument("inputs", metavar="INPUTS",
                   help="a folder (every mesh in it, recursively), a glob, a mesh, or a manifest "
                        "(.csv or .jsonl rows: path, head, optional template, endpoints, set)")
    b.add_argument("-o", "--out", required=True, metavar="OUTDIR", help="output folder")
    b.add_argument("--heads", default=None, metavar="FILE",
                   help="JSON or CSV mapping file names to heads (a vertex index, x,y,z or auto)")
    b.add_argument("--head", default=None, metavar="auto", choices=["auto"],
                   help="the head of every asset that the manifest or --heads leaves without one: "
                        "auto (found from the shape; an asset where it is unsure fails with the reason)")
    b.add_argument("--workers", type=int, default=None, metavar="N",
                   help="worker processes at once (default: the number of cores)")
    b.add_argument("--config", default=None, metavar="FILE", help="TOML/JSON config for every asset")
    b.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a config value for every asset (repeatable)")
    b.add_argument("--timeout", type=float, default=600.0, metavar="S",
                   help="kill an asset's worker after S seconds, recorded as timeout "
                        "(default 600; 0: no limit)")
    b.add_argument("--retries", type=int, default=0, metavar="N",
                   help="run an asset again up to N times when its worker crashed or hit an "
                        "internal error (input errors and timeouts are not retried)")
    b.add_argument("--resume", action="store_true",
                   help="skip assets whose outputs were made from the same input and config")
    b.add_argument("--fail-fast", action="store_true", help="stop at the first failed asset")
    b.add_argument("--quiet", action="store_true", help="print only the final summary")
    b.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="run on a Dask cluster, e.g. tcp://host:8786 (pip install \"skelframe[dask]\")")
    return p


def _cmd_run(args) -> int:
    from pathlib import Path

    from .config import apply_overrides, load_config, merge
    from .meshio import load_mesh
    from .picking import named_endpoints, resolve_head
    from .pipeline import Pipeline, ensure_writable_dir
    from .progress import Progress
    from .outputs import check_outdir
    from .registry import get_registry

    config = load_config(args.config) if args.config else {}
    cli: dict = {}
    if args.template is not None:
        cli["template"] = {"name": args.template}
    if args.export is not None:
        cli["export"] = {"formats": args.export}
    config = merge(config, cli)
    config = apply_overrides(config, args.overrides)
    given = args.endpoints is not None and args.endpoints.strip() != "auto"
    if args.endpoints is not None and not given:
        config = merge(config, {"endpoints": {"name": "auto"}})
    if given:
        config = merge(config, {"endpoints": {"name": get_registry().vertex_detector()}})
    pipe = Pipeline(config)  # unknown stages and parameters fail here, before any work
    out = Path(args.out)
    ensure_writable_dir(out, create=False)   # made only when the outputs are ready
    check_outdir(out, pipe.output_names(), args.force)      # before any work, too

    progress = Progress(total=8)   # seven stages, then the export
    t0 = time.perf_counter()
    mesh = load_mesh(args.mesh)
    load_s = time.perf_counter() - t0
    head = resolve_head(mesh, args.head)
    if given:
        pipe = Pipeline(named_endpoints(pipe.config, mesh, args.endpoints, pipe.registry), registry=pipe.registry)
    progress.say(f"{mesh.path}: {mesh.n_vertices} vertices, {mesh.n_faces} faces; head {head}")
    result = pipe.run(mesh, head, progress=progress, load_seconds=load_s)
    _say_head(result.info.get("head"))
    with progress.step("export " + ",".join(pipe.export_formats)):
        files = pipe.export(result, out, force=args.force)
    sk = result.skeleton
    rep = result.info.get("repair", {})
    if rep.get("summary"):
        print(f"repair ({rep.get('stage')}): {rep['summary']}")
    left = [d for d in result.info.get("dropped_endpoints", []) if d["stage"] != "graph"]
    if left:
        print(f"{left[0]['stage']} left out {len(left)} of the {len(result.endpoints.vertices)} extremities "
              f"(endpoint vertices {', '.join(str(d['vertex']) for d in left)}): no slot of it takes "
              f"them; skeleton.json lists them under dropped_endpoints", file=sys.stderr)
    moved = (result.endpoints.info.get("head") or {}) if result.endpoints is not None else {}
    if moved.get("used", moved.get("given")) != moved.get("given"):
        on = "" if result.work_mesh is result.mesh else " of the repaired proxy"
        where = moved.get("why", "moved onto the mirror plane").replace("the mirror plane", "the body's mirror plane")
        # part of the summary (stdout), not a warning: moving the click is what the default does
        print(f"head: vertex {moved['given']}{on} {where}, to vertex {moved['used']} "
              f"({100 * moved['moved']:.1f} % of the model's size away); "
              f"--set endpoints.head_on_plane=false keeps the click")
    reason = result.info.get("template", {}).get("reason")
    if reason:
        print(f"template auto: {reason}; the skeleton is the plain graph embedding "
              f"(choose one with --template NAME)", file=sys.stderr)
    print(f"skeleton: {sk.n_joints} joints, template {sk.template}, "
          f"{result.timings['total']:.2f} s from reading the mesh to the skeleton")
    for f in files:
        print(f"wrote {f}")
    return 0


def _say_head(found: dict | None) -> None:
    """One line on stderr for what the ``head`` stage found, when it ran."""
    if not found:
        return
    if found.get("found"):
        print(f"head: vertex {found['vertex']} found from the shape ({found['method']}, confidence "
              f"{found['confidence']:.2f}); file up +{found['up_axis']}", file=sys.stderr)
    else:
        print(f"head: file up +{found['up_axis']} ({found['reason'].partition('; up ')[2] or found['reason']})",
              file=sys.stderr)


def _skin_up_axis(pipe, mesh, skel) -> dict:
    """The ``head`` stage's record for ``skin``: the up axis, with the vertex nearest to the
    skeleton's head joint as the head (it only breaks a tie), or the finder's own guess."""
    import numpy as np

    heads = [i for i, (n, lab) in enumerate(zip(skel.names, skel.labels))
             if lab == "head" or n.lower().split(":")[-1] == "head"]
    vertex = None
    if heads:
        vertex = int(np.argmin(np.linalg.norm(mesh.vertices - skel.joints[heads[0]], axis=1)))
    # not strict: an unsure head guess still gives the body's up axis
    return pipe.find_head(mesh, vertex, strict=False).record()


#: the config tables ``skin`` uses: a config file's other tables are ignored, --set on them refused
_SKIN_TABLES = ("skinning", "export")


def _cmd_skin(args) -> int:
    """Bind MESH to the skeleton of a file with the configured skinning stage; write the
    outputs of ``run`` through the same exporters and output-folder contract."""
    from pathlib import Path

    from .artifacts import Rig
    from .config import apply_overrides, load_config, merge
    from .errors import StageError
    from .meshio import load_mesh
    from .outputs import check_outdir
    from .pipeline import Pipeline, RunResult, ensure_writable_dir
    from .progress import Progress
    from .skeletonio import check_skeleton_for_mesh, read_skeleton_file

    # --config may be a run's skeleton.json: its skinning and export settings carry over
    config = load_config(args.config) if args.config else {}
    config = {k: v for k, v in config.items() if k in _SKIN_TABLES}
    for item in args.overrides:
        key = item.partition("=")[0].strip()
        if "." in key and key.partition(".")[0] not in _SKIN_TABLES:
            raise SkelframeError(f"skin runs only the skinning stage and the exporters: --set {item} would "
                                 f"change nothing (use skinning.KEY=VALUE or export.KEY=VALUE)")
    if args.export is not None:
        config = merge(config, {"export": {"formats": args.export}})
    config = apply_overrides(config, args.overrides)
    pipe = Pipeline(config)      # an unknown stage, parameter or format fails here, before any work
    out = Path(args.out)
    ensure_writable_dir(out, create=False)   # made only when the outputs are ready
    check_outdir(out, pipe.output_names(), args.force)

    # every check on the inputs comes before the first file is written
    source = read_skeleton_file(args.skeleton)
    t0 = time.perf_counter()
    mesh = load_mesh(args.mesh)              # bound as loaded: no repair, the exporters' mesh
    load_s = time.perf_counter() - t0
    skel = source.skeleton
    check_skeleton_for_mesh(skel, mesh, str(args.skeleton))
    if source.moved:
        print(f"{args.skeleton}: lists {len(source.moved)} joint(s) before their parent "
              f"({', '.join(source.moved[:3])}{' ...' if len(source.moved) > 3 else ''}); the outputs list "
              f"every joint after its parent, names unchanged (skeleton.json: source_skeleton.file_index)",
              file=sys.stderr)

    progress = Progress(total=2)
    table = dict(pipe.config["skinning"])
    name = table.pop("name")
    t1 = time.perf_counter()
    info: dict = {"source_skeleton": source.record()}
    if name == "none":            # as in run: the exporters then bind each vertex rigidly
        rig, ran = Rig(skel, mesh), {"name": "none"}
        progress.count += 1
    else:
        stage = pipe.registry.create("skinning", name, table)
        with progress.step(f"skinning {stage.name}"):
            rig = stage.run(mesh, skel)
        if not isinstance(rig, Rig) or rig.mesh is not mesh or rig.skeleton is not skel:
            raise StageError(f"skinning {stage.name}: run(mesh, skeleton) must return a Rig of that "
                             f"mesh and skeleton, got {type(rig).__name__}")
        ran = {"name": stage.name, **stage.get_params()}
        info["skinning"] = dict(rig.info)
    skin_s = time.perf_counter() - t1
    exporters = {fmt: pipe.registry.create("exporter", fmt, pipe.config["export"].get(fmt, {})).get_params()
                 for fmt in pipe.export_formats}
    config_ran = {"skinning": ran, "export": {"formats": list(pipe.export_formats),
                                              **{f: p for f, p in exporters.items() if p}}}
    timings = {"load": round(load_s, 6), "skinning": round(skin_s, 6), "total": round(load_s + skin_s, 6)}
    if pipe.needs_up_axis():      # source_up_axis = "auto": the head stage finds the file's up axis
        info["head"] = _skin_up_axis(pipe, mesh, skel)
        _say_head(info["head"])
    result = RunResult(mesh=mesh, skeleton=skel, config=config_ran, timings=timings, info=info, rig=rig)
    with progress.step("export " + ",".join(pipe.export_formats)):
        files = pipe.export(result, out, force=args.force)

    deforming = sum(skel.info.get("deforms", [True] * skel.n_joints))
    dropped = f"; dropped {', '.join(source.dropped)}" if source.dropped else ""
    print(f"skeleton: {skel.n_joints} joints ({deforming} deforming) from {args.skeleton} ({source.format}{dropped})")
    if "skinning" in info:
        used = info["skinning"]
        k = used.get("max_influences_used", "?")
        print(f"skinning {ran['name']}: {used.get('joints_weighted', '?')} of {skel.n_joints} joints weighted, "
              f"up to {k} influence{'' if k == 1 else 's'} per vertex, {skin_s:.2f} s")
        if used.get("placement_roots"):
            names = ", ".join(used["placement_roots"])
            print(f"skinning {ran['name']}: no weight for {names}: a root outside the body, the rig's place on "
                  f"the floor (skinning.placement_roots = \"as_flagged\" to weight it as flagged)")
    for f in files:
        print(f"wrote {f}")
    return 0


def _cmd_plugins(args) -> int:
    from .registry import get_registry

    reg = get_registry()
    for kind in reg.kinds():
        infos = reg.infos(kind)
        print(f"{kind}:")
        if not infos:
            print("  (none)")
        for info in infos:
            print(f"  {info.name:<18} {info.description}  [{info.source}; plugin {info.plugin}]")
            params = ", ".join(f"{k}={v!r}" for k, v in info.params.items())
            if params:
                print(f"  {'':<18} params: {params}")
    return 0


def _cmd_eval(args) -> int:
    from .tools.evaluation import evaluate_files, format_report

    report = evaluate_files(args.pred, args.truth, args.mesh)
    for warning in report.get("warnings", []):  # one line each, on stderr; the figures still print
        print(f"warning: {warning}", file=sys.stderr)
    if args.json:
        import json
        print(json.dumps(report, indent=1))
    else:
        print(format_report(report))
    return 0


def _cmd_compare(args) -> int:
    from .tools.compare import run_from_args

    return run_from_args(args)


_VALUE_OPTIONS = ("--head", "--endpoints")


def _join_negative_values(argv: list[str]) -> list[str]:
    """``--head -4.5,53,66`` would read as an option to argparse: make it ``--head=-4.5,53,66``."""
    out: list[str] = []
    i = 0
    while i < len(argv):
        a = argv[i]
        if a in _VALUE_OPTIONS and i + 1 < len(argv) and argv[i + 1][:1] == "-" and \
                argv[i + 1][1:2].replace(".", "0").isdigit():
            out.append(f"{a}={argv[i + 1]}")
            i += 2
            continue
        out.append(a)
        i += 1
    return out


def _export_formats() -> str:
    """``usd (default), bvh (default), json ...``: the registered exporters, for the help."""
    from .registry import get_registry

    reg = get_registry()
    return ", ".join(f"{n} (default)" if reg.info("exporter", n).cls.default else n
                     for n in reg.names("exporter"))


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    wants_help = bool(argv) and argv[0] in ("run", "skin") and ("-h" in argv or "--help" in argv)
    try:
        parser = _build_parser(_export_formats() if wants_help else None)
        argv = _join_negative_values(argv)
        args = parser.parse_args(argv)
        if args.command is None:
            parser.print_help()
            return 2
        cmd = {"run": _cmd_run, "skin": _cmd_skin, "plugins": _cmd_plugins, "eval": _cmd_eval,
               "compare": _cmd_compare,
               "batch": lambda a: __import__("skelframe.tools.batch", fromlist=["_"]).run_from_args(a)
               }[args.command]
        return cmd(args)
    except SkelframeError as exc:
        if os.environ.get("SKELFRAME_DEBUG"):
            raise
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # "skelframe run ... | head": the outputs are written; stay quiet
        try:
            sys.stdout = open(os.devnull, "w")
        except OSError:
            pass
        return 0
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        return 130
    except MemoryError:
        print("error: out of memory", file=sys.stderr)
        return 2
    except Exception as exc:  # a bug, still reported as one line; SKELFRAME_DEBUG=1 shows it
        if os.environ.get("SKELFRAME_DEBUG"):
            raise
        print(f"error: internal error ({type(exc).__name__}: {exc}); "
              f"rerun with SKELFRAME_DEBUG=1 and report it", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
