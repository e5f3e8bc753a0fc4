"""Every dev mesh with an artist's skeleton: run, evaluate, picture (docs/evaluation.md).

    .venv/bin/python benchmarks/eval_dev_meshes.py [--img docs/img] [--template auto] [--peer pygel3d]
        [--set TABLE.KEY=VALUE ...] [NAME ...]

Prints a markdown table of the figures, grouped by the kind of character MANIFEST.md gives,
with the template expected for that kind beside the one chosen, a mean per kind and over
all, and writes docs/img/eval_<name>.png (both skeletons over the mesh). A model whose run
fails gets a row with the error. Meshes come from ../shared/data and are not copied.

``--peer pygel3d`` (the ``peers`` extra) also runs PyGEL3D's curve skeleton on every model
(benchmarks/peer_pygel.py, in a child process per model), scores it with the same
``evaluate``, prints a table of both tools per model with their seconds, the means per kind
and over all, and the machine, and writes docs/img/eval_peer_<name>.png (skelframe over the
artist above, the peer over the artist below, one camera). A model on which the peer fails
gets a row with the reason. ``--peer pygel3d-msls`` runs the multi-scale variant instead
(faster, not deterministic on a machine with several cores).
"""
from __future__ import annotations

import argparse
import os
import re
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import ROOT, SHARED, manifest_rows  # noqa: E402

from skelframe.config import apply_overrides  # noqa: E402


def heads() -> dict:
    """name -> head vertex of every rigged model in MANIFEST.md."""
    return {n: r["head"] for n, r in manifest().items()}


def manifest() -> dict:
    """name -> {"head", "kind"} of every rigged model in MANIFEST.md."""
    return {n: {"head": r["head"], "kind": r["kind"]} for n, r in manifest_rows(rigged_only=True).items()}


def expected_template(kind: str) -> str:
    """The template a character of this MANIFEST.md kind should get (its first word decides:
    biped, quadruped and bird are templates' names; a fish has none yet; spiders, octopuses,
    squids and starfish are radial)."""
    word = re.split(r"[^a-z]+", kind.lower().strip())[0]
    if word in ("biped", "quadruped", "bird"):
        return word
    if word in ("spider", "octopus", "squid", "starfish", "jellyfish"):
        return "radial"
    return "none"


def _peer_args(ap) -> None:
    ap.add_argument("--peer", choices=("pygel3d", "pygel3d-msls"), default=None,
                    help="also run this curve skeleton on every model and print it beside "
                         "skelframe (benchmarks/peer_pygel.py; needs the 'peers' extra)")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--img", default=str(ROOT / "docs" / "img"),
                    help="folder for the eval_<model>.png pictures (made if missing; default docs/img)")
    ap.add_argument("--template", default="auto")
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                    help="a setting of the runs, as skelframe run --set takes it (repeatable), "
                         "e.g. template.quadruped.back=0.4")
    _peer_args(ap)
    ap.add_argument("names", nargs="*", help="only these models (default: every rigged one)")
    a = ap.parse_args()
    Path(a.img).mkdir(parents=True, exist_ok=True)
    peer = None
    if a.peer:
        import peer_pygel as peer

        why = peer.unavailable()
        if why:
            ap.error(why)
    from skelframe.tools.evaluation import evaluate, read_skeleton
    from skelframe.meshio import load_mesh
    from skelframe.pipeline import Pipeline
    from skelframe.tools.render import render_skeletons_compare

    rows = manifest()
    names = [n for n in sorted(rows) if not a.names or n in a.names]
    print("| kind | model | template (expected) | joints (truth) | CD-J2J % | CD-J2B % | CD-B2B % | precision | recall | F1 | spine tilt (truth) | legs height (truth) |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")

    def fmt(x, p=2):
        return "n/a" if x is None else f"{x:.{p}f}"

    by_kind: dict = {}
    beside: list = []          # (kind, name, truth joints, ours, theirs): each None or a dict
    right = total = 0
    for name in sorted(names, key=lambda n: (rows[n]["kind"].lower(), n)):
        kind, head = re.split(r"[^a-z]+", rows[name]["kind"].lower())[0], rows[name]["head"]
        want = expected_template(rows[name]["kind"])
        mesh_path = SHARED / "meshes" / f"{name}.ply"
        mesh = load_mesh(mesh_path)
        truth = read_skeleton(SHARED / "skeletons" / f"{name}.json")
        pipe = Pipeline(apply_overrides({"template": {"name": a.template}, "export": {"formats": ["json"]}},
                                        a.overrides))
        ours = pred = None
        t0 = time.perf_counter()
        try:
            res = pipe.run(mesh, head)
        except Exception as exc:   # noqa: BLE001 - a failure is a result of the table
            ours = {"error": f"{type(exc).__name__}: {str(exc)[:80]}"}
            print(f"| {kind} | {name} | failed ({want}) | | | | | | | | {ours['error']} | |")
            by_kind.setdefault(kind, []).append(None)
            total += 1
        else:
            seconds = time.perf_counter() - t0
            with tempfile.TemporaryDirectory() as d:
                pipe.export(res, d)
                pred = read_skeleton(Path(d) / "skeleton.json")
            r = evaluate(pred, truth, mesh)
            render_skeletons_compare(mesh, pred, truth, Path(a.img) / f"eval_{name}.png", size=(1400, 700))

            def g(key):
                return r["metrics"].get(key)

            ana = r.get("anatomy", {})
            ap_, at_ = ana.get("pred", {}), ana.get("truth", {})
            cell = {k: f"{fmt(ap_.get(k))} ({fmt(at_.get(k))})" for k in ("spine_tilt", "legs_height")}
            chosen = res.skeleton.template
            total += 1
            right += chosen == want
            mark = "" if chosen == want else " ✗"
            print(f"| {kind} | {name} | {chosen} ({want}){mark} | {pred.n_joints} ({truth.n_joints}) | {fmt(g('cd_j2j'))} | "
                  f"{fmt(g('cd_j2b'))} | {fmt(g('cd_b2b'))} | {fmt(g('precision'), 3)} | {fmt(g('recall'), 3)} | "
                  f"{fmt(g('f1'), 3)} | {cell['spine_tilt']} | {cell['legs_height']} |")
            by_kind.setdefault(kind, []).append((g("cd_j2j"), g("cd_b2b"), g("f1")))
            ours = {**r["metrics"], "joints": pred.n_joints, "seconds": seconds, "note": ""}
        if peer is not None:
            theirs, peer_sk = _run_peer(peer, a.peer, mesh_path, mesh, head, truth, evaluate)
            _peer_picture(peer, a.peer, mesh, pred, peer_sk, truth, ours, theirs,
                          Path(a.img) / f"eval_peer_{name}.png")
            beside.append((kind, name, truth.n_joints, ours, theirs))
    print()
    print("| kind | models | mean CD-J2J % | mean CD-B2B % | mean F1 | failed |")
    print("|---|---|---|---|---|---|")
    every = []
    for kind, vals in sorted(by_kind.items()) + [("all", None)]:
        vals = every if vals is None else vals
        ok = [v for v in vals if v is not None]
        if vals is not every:
            every.extend(vals)
        m = [sum(v[i] for v in ok) / len(ok) if ok else None for i in range(3)]
        print(f"| {kind} | {len(vals)} | {fmt(m[0])} | {fmt(m[1])} | {fmt(m[2], 3)} | {len(vals) - len(ok)} |")
    print(f"\ntemplate as expected on {right} of {total}")
    if peer is not None:
        _print_beside(peer, a.peer, beside, fmt)


def _run_peer(peer, variant, mesh_path, mesh, head, truth, evaluate):
    """The peer's figures on one model (a dict, ``error`` set on failure) and its Skeleton."""
    t0 = time.perf_counter()
    try:
        pos, edges, info = peer.run_isolated(mesh_path, variant)
        t1 = time.perf_counter()
        sk, conv = peer.graph_to_skeleton(pos, edges, mesh.vertices[head])
        convert = time.perf_counter() - t1
        r = evaluate(sk, truth, mesh)
    except Exception as exc:   # noqa: BLE001 - a failure is a result of the table
        return {"error": f"{type(exc).__name__}: {str(exc)[:100]}",
                "seconds": time.perf_counter() - t0}, None
    notes = []
    if conv["components"] > 1:
        notes.append(f"{conv['components']} parts, {conv['bridges']} bridge{'s' if conv['bridges'] > 1 else ''}")
    if conv["cycles"]:
        notes.append(f"{conv['cycles']} cycle{'s' if conv['cycles'] > 1 else ''} cut")
    if not info["valid"]:
        notes.append("PyGEL3D: mesh not valid")
    return {**r["metrics"], "joints": sk.n_joints, "seconds": info["seconds"] + convert,
            "note": ", ".join(notes), "conversion": conv, "manifold": info}, sk


def _peer_picture(peer, variant, mesh, pred, peer_sk, truth, ours, theirs, path) -> None:
    def title(who, res):
        if res is None or "error" in res:
            return f"{who}: failed ({res['error'] if res else 'not run'})"
        return (f"{who}: {res['joints']} joints, CD-J2J {res['cd_j2j']:.2f} %, "
                f"CD-B2B {res['cd_b2b']:.2f} %, F1 {res['f1']:.3f}")

    who = peer.TITLES[variant]
    peer.render_peer_compare(mesh, pred, peer_sk, truth, path, size=(1400, 1400),
                             labels=("skelframe", who, "artist"),
                             titles=(title("skelframe", ours), title(who, theirs)))


def _print_beside(peer, variant, beside, fmt) -> None:
    """The table of docs/evaluation.md "Beside a curve skeleton", and the machine."""
    from _common import cpu_name, host_speed

    who = peer.TITLES[variant]
    fn, params = peer.VARIANTS[variant]
    print(f"\n## Beside a curve skeleton: {who} (PyGEL3D {peer.version()}, graph.{fn}"
          f"({', '.join(f'{k}={v}' for k, v in params.items())}) of graph.from_mesh)\n")
    print("| kind | model | tool | joints (truth) | CD-J2J % | CD-B2B % | precision | recall | F1 | seconds | notes |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for kind, name, nt, ours, theirs in beside:
        for tool, res in (("skelframe", ours), (who, theirs)):
            if "error" in res:
                print(f"| {kind} | {name} | {tool} | | | | | | | | failed: {res['error']} |")
                continue
            print(f"| {kind} | {name} | {tool} | {res['joints']} ({nt}) | {fmt(res['cd_j2j'])} | "
                  f"{fmt(res['cd_b2b'])} | {fmt(res['precision'], 3)} | {fmt(res['recall'], 3)} | "
                  f"{fmt(res['f1'], 3)} | {res['seconds']:.2f} | {res['note']} |")
    print("\nMeans over the models where both tools gave a skeleton (failed: models left out "
          "because this tool, or the other, failed):\n")
    print("| kind | models | tool | mean CD-J2J % | mean CD-B2B % | mean precision | mean recall | mean F1 | mean joints | total seconds | failed |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    kinds = sorted({b[0] for b in beside}) + ["all"]
    for kind in kinds:
        group = [b for b in beside if kind in ("all", b[0])]
        both = [b for b in group if "error" not in b[3] and "error" not in b[4]]
        for i, tool in ((3, "skelframe"), (4, who)):
            failed = sum("error" in b[i] for b in group)
            vals = [b[i] for b in both]

            def mean(key):
                return sum(v[key] for v in vals) / len(vals) if vals else None

            print(f"| {kind} | {len(both)} | {tool} | {fmt(mean('cd_j2j'))} | {fmt(mean('cd_b2b'))} | "
                  f"{fmt(mean('precision'), 3)} | {fmt(mean('recall'), 3)} | {fmt(mean('f1'), 3)} | "
                  f"{fmt(mean('joints'), 1)} | {sum(v['seconds'] for v in vals):.1f} | {failed} |")
    wins = [b for b in beside if "error" not in b[3] and "error" not in b[4]]
    better = sum(b[3]["f1"] > b[4]["f1"] for b in wins)
    print(f"\nskelframe's F1 higher on {better} of {len(wins)}, its CD-B2B lower on "
          f"{sum(b[3]['cd_b2b'] < b[4]['cd_b2b'] for b in wins)} of {len(wins)}")
    print(f"\nmachine: {cpu_name()}, {os.cpu_count()} cores; {host_speed()}")


if __name__ == "__main__":
    main()
