"""Where the head is clicked: the same skeleton from other clicks on the head? (docs/evaluation.md)

    .venv/bin/python benchmarks/bench_head_click.py [--meshes fox,horse] [--radius 0.03,0.06] [--clicks] [--img docs/img] [--keep-click | --plane-only]

For every mesh of ``../shared/data/meshes`` (every row of ``MANIFEST.md``, rigged or not) the
manifest's head vertex is the *reference click*. Other plausible clicks come from geometry
alone, the same way on every mesh (:func:`head_clicks`):

* the *head region* is every vertex whose geodesic distance from the reference click, along
  the mesh's edges (Dijkstra on :attr:`~skelframe.artifacts.Mesh.edge_graph`), is at most
  ``radius`` times the model's size (``mesh.scale``, the largest side of its bounding box);
  it stays on the reference's own part of a many-part mesh. The reference's one-ring (the
  vertices it shares an edge with) is always in the region: a click anywhere on the faces
  around the reference picks one of those vertices, so on a low-poly head whose edges are
  longer than the radius they are the nearest other clicks there are (such clicks are farther
  than the radius: the table's ``farthest click`` column shows it);
* the clicks are the region's extreme vertices along both directions of its three principal
  axes (``pc1+``, ``pc1-``, ``pc2+`` ...): on a head these are the top, front, back and side
  clicks of the region, whatever the model's axes. The reference itself and repeats are left
  out, so a mesh gets up to 6 clicks per radius
  (``--radius``, default 3 % and 6 %: two rings; a vertex already clicked is not run again).

The pipeline runs with its default stages (``--endpoints auto --template auto``), no skinning
and the json exporter only, once per click, the mesh loaded once per mesh, each run in the
fresh run context the pipeline makes. Each click's skeleton is compared with the reference
click's (:func:`compare_skeletons`): same template? same number of joints? the per-joint
distance in % of ``mesh.scale``, max and mean, by joint name when both skeletons come from
the same anatomy template with the same names (``by name``), and after the optimal one-to-one
matching of the joints whenever the counts agree (``matched``: it shows a skeleton that stayed
put but whose labels moved, such as radial arms numbered from another arm, or left and right
swapped); and always the symmetric chamfer distance between the joint sets (CD-J2J, %). A click
is *within 2 %* when it has the reference's template and joint count and its largest per-joint
distance is at most 2 %: by name for a named template, matched for ``template = none`` (whose
``node_*`` / ``arc_*`` names carry no anatomy). The joint at the tip of the head sits at the
click and moves with it, so the summary also counts the clicks within 2 % on every other joint
(``within 2 % but the head tip``: the joint nearest each skeleton's own head point left out). A run that raises counts as a failure, with its
message; no mesh is dropped.

Prints per mesh: the clicks, how far they are from the reference (largest, % of the size),
the share with the same template, the same joint count and within 2 %, the worst and mean
joint deviations, the mean CD-J2J and the failures; then each click's row, the overall figures
(also for the low-poly meshes, under 1,000 vertices, and the many-part ones), the machine and
the seconds. ``--img DIR`` also draws DIR/head_click_NAME.png for the mesh where one click
moves a joint most (after matching the joints, so that a mere relabelling does not count;
``--img-mesh NAME`` to choose the mesh): that click's skeleton over the reference's.
``--keep-click`` runs every click where it is (``endpoints.head_on_plane = false``), not moved
to the tip of the head and onto the body's mirror plane as the ``auto`` endpoint detector does
by default; ``--plane-only`` moves it onto the plane only (``endpoints.head_to_tip = false``).
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import SHARED, cpu_name, host_speed, manifest_rows  # noqa: E402

#: the share of the model's size within which every joint must stay
TARGET = 2.0
#: meshes with fewer vertices than this count as low-poly in the summary
LOW_POLY = 1000


# ---------------------------------------------------------------------------------------
# the clicks
# ---------------------------------------------------------------------------------------
def head_region(mesh, head: int, radius: float) -> np.ndarray:
    """Vertex ids of the head region around ``head``, increasing, ``head`` included.

    Every vertex within geodesic distance ``radius * mesh.scale`` of ``head`` along the mesh's
    edges (so on ``head``'s own part), and ``head``'s one-ring (its neighbours along an edge,
    however long), where a click on the faces around ``head`` lands.

    Parameters
    ----------
    mesh : Mesh
    head : int
    radius : float
        Fraction of the model's size (largest bounding-box side).
    """
    from scipy.sparse.csgraph import dijkstra

    if not radius > 0:
        raise ValueError(f"radius must be positive, got {radius!r}")
    d = dijkstra(mesh.edge_graph, directed=False, indices=int(head))
    ball = np.nonzero(d <= radius * mesh.scale)[0]
    ring = mesh.adjacency[int(head)].indices
    return np.union1d(np.union1d(ball, ring), [int(head)]).astype(np.int64)


def head_clicks(mesh, head: int, radius: float) -> list[tuple[str, int]]:
    """Other clicks on the head: ``[(label, vertex id), ...]``, up to six, distinct.

    The extreme vertices of :func:`head_region` along both directions of its principal axes
    (largest variance first), in the order ``pc1+, pc1-, pc2+, pc2-, pc3+, pc3-``; each axis
    is signed so that its largest component is positive, and ties go to the lowest vertex id,
    so the same mesh always gives the same clicks. ``head`` itself and a vertex already chosen
    are skipped.
    """
    region = head_region(mesh, head, radius)
    p = mesh.vertices[region]
    c = p - p.mean(axis=0)
    _, vecs = np.linalg.eigh(c.T @ c)
    out: list[tuple[str, int]] = []
    seen = {int(head)}
    for k, axis in enumerate(vecs.T[::-1], start=1):
        axis = axis if axis[np.argmax(np.abs(axis))] > 0 else -axis
        proj = c @ axis
        for sign, s in (("+", 1.0), ("-", -1.0)):
            v = int(region[np.argmax(s * proj)])   # argmax: the first, i.e. lowest id, on a tie
            if v not in seen:
                seen.add(v)
                out.append((f"pc{k}{sign}", v))
    return out


# ---------------------------------------------------------------------------------------
# the comparison
# ---------------------------------------------------------------------------------------
def compare_skeletons(sk, ref, scale: float, tips=None) -> dict:
    """How far skeleton ``sk`` is from ``ref``, distances in % of ``scale``.

    ``tips``, optional: ``(click point, reference point)``, the two head points; then
    ``deviation_but_tip`` and ``within_but_tip`` are also given: the same judgement with the
    joint nearest each skeleton's own head point left out (the head's tip joint, which sits at
    the click and so moves with it however stable the rest is).

    Returns
    -------
    dict
        ``same_template``, ``same_count`` (bools); ``by_name``: ``(max, mean)`` of the
        distances between the joints of one name, when both have the same template, not
        ``none``, and the same set of names, else ``None``; ``matched``: ``(max, mean)``
        after the one-to-one matching of the joints that minimises the summed distance, when
        the joint counts agree, else ``None``; ``cd_j2j``: the symmetric chamfer distance of
        the joint sets; ``deviation``: the figure the 2 % target is judged on (``by_name``'s
        max for a named template, ``matched``'s for ``template = none``, ``None`` when the
        skeletons cannot be paired joint by joint); ``within``: same template, same count
        and ``deviation <= TARGET``.
    """
    from scipy.optimize import linear_sum_assignment
    from scipy.spatial.distance import cdist
    from skelframe.tools.evaluation import chamfer_j2j

    unit = 100.0 / float(scale)
    same_template = sk.template == ref.template
    same_count = sk.n_joints == ref.n_joints
    by_name = matched = worst_name = None
    if same_template and sk.template != "none" and set(sk.names) == set(ref.names):
        order = [sk.names.index(n) for n in ref.names]
        d = np.linalg.norm(sk.joints[order] - ref.joints, axis=1) * unit
        by_name = (float(d.max()), float(d.mean()))
        worst_name = ref.names[int(np.argmax(d))]
    if same_count:
        D = cdist(sk.joints, ref.joints)
        r, c = linear_sum_assignment(D)
        d = D[r, c] * unit
        matched = (float(d.max()), float(d.mean()))
    cd = chamfer_j2j(sk.joints, ref.joints) * unit
    judged = by_name if ref.template != "none" else matched
    deviation = None if judged is None else judged[0]
    within = bool(same_template and same_count and deviation is not None and deviation <= TARGET)
    within_matched = bool(same_template and same_count and matched is not None and matched[0] <= TARGET)
    extra = {}
    if tips is not None:
        ks = int(np.argmin(np.linalg.norm(sk.joints - np.asarray(tips[0]), axis=1)))
        kr = int(np.argmin(np.linalg.norm(ref.joints - np.asarray(tips[1]), axis=1)))
        dev = None
        if ref.template != "none":
            if by_name is not None and sk.names[ks] == ref.names[kr]:
                order = [sk.names.index(n) for n in ref.names]
                d = np.linalg.norm(sk.joints[order] - ref.joints, axis=1) * unit
                dev = float(np.delete(d, kr).max()) if len(d) > 1 else 0.0
        elif same_count:
            D = cdist(np.delete(sk.joints, ks, axis=0), np.delete(ref.joints, kr, axis=0))
            r, c = linear_sum_assignment(D)
            dev = float(D[r, c].max() * unit) if len(r) else 0.0
        extra = {"deviation_but_tip": dev, "within_but_tip": bool(
            same_template and same_count and dev is not None and dev <= TARGET)}
    return {**extra, "same_template": same_template, "same_count": same_count, "by_name": by_name,
            "worst_name": worst_name, "matched": matched, "cd_j2j": float(cd),
            "deviation": deviation, "within": within, "within_matched": within_matched}


# ---------------------------------------------------------------------------------------
# running
# ---------------------------------------------------------------------------------------
def _run(pipe, mesh, head):
    """``(skeleton, (n_endpoints, template's reason for none), None)`` or ``(None, None, message)``."""
    from skelframe.errors import SkelframeError

    try:
        res = pipe.run(mesh, head)
    except SkelframeError as exc:
        return None, None, f"{type(exc).__name__}: {' '.join(str(exc).split())[:100]}"
    except Exception as exc:   # noqa: BLE001 - a crash is a result of the table too
        return None, None, f"crash, {type(exc).__name__}: {' '.join(str(exc).split())[:100]}"
    t = res.info.get("template") or {}
    why = t.get("reason", "")
    return res.skeleton, (len(res.endpoints.vertices), why), None


def measure(name: str, kind: str, head: int, radii, pipe) -> dict:
    """Every click on one mesh, compared with the reference click."""
    from skelframe.meshio import load_mesh

    mesh = load_mesh(SHARED / "meshes" / f"{name}.ply")
    t0 = time.perf_counter()
    ref, ref_ep, ref_err = _run(pipe, mesh, head)
    ref_ep = None if ref_ep is None else ref_ep[0]
    again = None
    if ref is not None:   # the control: the reference click twice gives the same skeleton
        twice, _, _ = _run(pipe, mesh, head)
        again = None if twice is None else compare_skeletons(twice, ref, mesh.scale)
    clicks = []
    for radius in radii:
        for label, v in head_clicks(mesh, head, radius):
            if any(c["vertex"] == v for c in clicks):
                continue
            reach = 100.0 * np.linalg.norm(mesh.vertices[v] - mesh.vertices[head]) / mesh.scale
            sk, ep, err = _run(pipe, mesh, v)
            row = {"label": f"{100 * radius:g}% {label}", "radius": radius, "vertex": v, "reach": float(reach),
                   "error": err, "skeleton": sk, "endpoints": None if ep is None else ep[0],
                   "why": "" if ep is None else ep[1]}
            if sk is not None:
                row["template"], row["joints"] = sk.template, sk.n_joints
                if ref is not None:
                    row.update(compare_skeletons(sk, ref, mesh.scale,
                                                 tips=(mesh.vertices[v], mesh.vertices[head])))
            clicks.append(row)
    return {"name": name, "kind": kind, "head": head, "mesh": mesh, "vertices": mesh.n_vertices,
            "parts": mesh.components[0], "ref": ref, "ref_endpoints": ref_ep, "ref_error": ref_err,
            "repeat": again, "clicks": clicks, "seconds": time.perf_counter() - t0}


def _fmt(x, p=2):
    return "n/a" if x is None else f"{x:.{p}f}"


def _share(k, n):
    return f"{k}/{n}" if n else "0/0"


def summary_row(m: dict) -> str:
    cl = m["clicks"]
    ok = [c for c in cl if c["error"] is None and "within" in c]
    dev = [c["deviation"] for c in ok if c["deviation"] is not None]
    by_name = [c["by_name"][0] for c in ok if c["by_name"] is not None]
    matched = [c["matched"][0] for c in ok if c["matched"] is not None]
    failed = [c for c in cl if c["error"] is not None]
    ref = "failed: " + m["ref_error"] if m["ref"] is None else f"{m['ref'].template} ({m['ref'].n_joints})"
    note = "; ".join(sorted({c["error"] for c in failed}))
    return (f"| {m['name']} | {m['kind'].split(',')[0]} | {m['vertices']} | {m['parts']} | {ref} | "
            f"{len(cl)} | {_fmt(max((c['reach'] for c in cl), default=None), 1)} | "
            f"{_share(sum(c.get('same_template', False) for c in ok), len(cl))} | "
            f"{_share(sum(c.get('same_count', False) for c in ok), len(cl))} | "
            f"{_share(sum(c['within'] for c in ok), len(cl))} | "
            f"{_share(sum(c['within_matched'] for c in ok), len(cl))} | "
            f"{_fmt(max(dev, default=None))} | {_fmt(float(np.mean(dev)) if dev else None)} | "
            f"{_fmt(max(by_name, default=None))} | {_fmt(max(matched, default=None))} | "
            f"{_fmt(float(np.mean([c['cd_j2j'] for c in ok])) if ok else None)} | "
            f"{len(failed)}{': ' + note if note else ''} |")


def _note(c: dict) -> str:
    """What a click's row says beside its figures: the joint that moved most, or why no template."""
    if c["template"] == "none" and c["why"]:
        w = c["why"].split(": ", 1)[-1]
        return "no template: " + (w if len(w) <= 90 else w[:87] + "...")
    if c["by_name"] is not None and c["by_name"][0] > TARGET:
        return f"most moved: {c['worst_name']}"
    return ""


def click_rows(m: dict) -> list[str]:
    out = []
    for c in m["clicks"]:
        if c["error"] is not None:
            out.append(f"| {m['name']} | {c['label']} | {c['vertex']} | {c['reach']:.1f} | failed: {c['error']} | | | | | | |")
            continue
        if "within" not in c:
            out.append(f"| {m['name']} | {c['label']} | {c['vertex']} | {c['reach']:.1f} | "
                       f"{c['template']} ({c['joints']}) | {c['endpoints']} | | | | | no reference |")
            continue
        bn = c["by_name"] or (None, None)
        mt = c["matched"] or (None, None)
        out.append(f"| {m['name']} | {c['label']} | {c['vertex']} | {c['reach']:.1f} | "
                   f"{c['template']} ({c['joints']}) | {c['endpoints']} ({m['ref_endpoints']}) | "
                   f"{_fmt(bn[0])} / {_fmt(bn[1])} | {_fmt(mt[0])} / {_fmt(mt[1])} | {_fmt(c['cd_j2j'])} | "
                   f"{'yes' if c['within'] else 'no'} | {_note(c)} |")
    return out


def overall(ms: list, label: str, radius: float | None = None) -> str:
    cl = [c for m in ms for c in m["clicks"] if radius is None or c["radius"] == radius]
    ok = [c for c in cl if c["error"] is None and "within" in c]
    dev = [c["deviation"] for c in ok if c["deviation"] is not None]
    n = len(cl)

    def pct(k):
        return f"{k} ({100 * k / n:.0f} %)" if n else "0"

    return (f"| {label} | {len(ms)} | {n} | {pct(sum(c['same_template'] for c in ok))} | "
            f"{pct(sum(c['same_count'] for c in ok))} | {pct(sum(c['within'] for c in ok))} | "
            f"{pct(sum(c['within_matched'] for c in ok))} | "
            f"{pct(sum(c['within_but_tip'] for c in ok))} | "
            f"{_fmt(float(np.mean(dev)) if dev else None)} | {_fmt(float(np.median(dev)) if dev else None)} | "
            f"{_fmt(max(dev, default=None))} | "
            f"{_fmt(float(np.mean([c['cd_j2j'] for c in ok])) if ok else None)} | "
            f"{sum(m['ref'] is None for m in ms)} + {sum(c['error'] is not None for c in cl)} |")


def _geometric(c: dict) -> float:
    """How far a click's skeleton moved, whatever its labels: matched max, else CD-J2J."""
    if c.get("matched") is not None:
        return c["matched"][0]
    return c.get("cd_j2j") or -1.0


def picture(m: dict, path: Path) -> Path | None:
    """The worst click's skeleton over the reference's, palette-quantised, at ``path``."""
    from PIL import Image
    from skelframe.atomic import atomic_path
    from skelframe.tools.render import render_skeletons_compare

    ok = [c for c in m["clicks"] if c.get("deviation") is not None or c.get("cd_j2j") is not None]
    if m["ref"] is None or not ok:
        return None
    worst = max(ok, key=_geometric)
    dev = worst["deviation"]
    title = (f"{m['name']}: click {worst['label']} (vertex {worst['vertex']}, {worst['reach']:.1f} % "
             f"from the reference {m['head']}): {worst['template']}, {worst['joints']} joints, "
             + (f"worst joint {dev:.1f} %" if dev is not None else f"CD-J2J {worst['cd_j2j']:.1f} %"))
    with tempfile.TemporaryDirectory() as d:
        tmp = render_skeletons_compare(m["mesh"], worst["skeleton"], m["ref"], Path(d) / "p.png",
                                       size=(1400, 700), title=title,
                                       labels=(f"click {worst['label']}", f"reference click {m['head']}"))
        im = Image.open(tmp)
        im.load()
    im = im.convert("RGB").quantize(colors=256, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE)
    with atomic_path(path, suffix=".png") as t:
        im.save(t, format="PNG", optimize=True)
    return path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--meshes", default="", help="comma-separated names (default: every mesh of MANIFEST.md)")
    ap.add_argument("--radius", default="0.03,0.06",
                    help="head region radii, fractions of the model's size, comma-separated: up to "
                         "six clicks per radius (default 0.03,0.06)")
    ap.add_argument("--img", default=None, help="draw DIR/head_click_NAME.png of the worst mesh")
    ap.add_argument("--img-mesh", default=None, help="draw that mesh's worst click instead")
    ap.add_argument("--clicks", action="store_true", help="also print one row per click")
    how = ap.add_mutually_exclusive_group()
    how.add_argument("--keep-click", action="store_true",
                     help="run each click where it is, not moved to the tip of the head and onto the "
                          "mirror plane (endpoints.head_on_plane = false)")
    how.add_argument("--plane-only", action="store_true",
                     help="move each click onto the mirror plane only, not to the tip of the head "
                          "(endpoints.head_to_tip = false)")
    a = ap.parse_args()
    radii = [float(r) for r in a.radius.split(",") if r.strip()]
    if not radii or any(not r > 0 for r in radii):
        ap.error(f"--radius needs positive fractions, got {a.radius!r}")
    rows = manifest_rows()
    names = sorted(rows) if not a.meshes else [n.strip() for n in a.meshes.split(",") if n.strip()]
    unknown = [n for n in names if n not in rows]
    if unknown:
        ap.error(f"not in MANIFEST.md: {', '.join(unknown)}")
    from skelframe.pipeline import Pipeline

    config = {"skinning": {"name": "none"}, "export": {"formats": ["json"]}}
    if a.keep_click:
        config["endpoints"] = {"name": "auto", "head_on_plane": False}
    elif a.plane_only:
        config["endpoints"] = {"name": "auto", "head_to_tip": False}
    pipe = Pipeline(config)
    t0 = time.perf_counter()
    ms = []
    for name in names:
        m = measure(name, rows[name]["kind"], rows[name]["head"], radii, pipe)
        ms.append(m)
        print(f"  {name}: {len(m['clicks'])} clicks, {m['seconds']:.1f} s", file=sys.stderr, flush=True)
    total = time.perf_counter() - t0

    print(f"radius {', '.join(f'{100 * r:g} %' for r in radii)} of the model's size; target: every "
          f"joint within {TARGET:g} %" + ("; clicks kept where they are (endpoints.head_on_plane = false)"
                                          if a.keep_click else "; clicks moved onto the mirror plane only "
                                          "(endpoints.head_to_tip = false)" if a.plane_only else "") + "\n")
    print("| mesh | kind | vertices | parts | reference: template (joints) | clicks | farthest click % | "
          "same template | same joints | within 2 % | within 2 % matched | worst joint % | mean of worst % | "
          "worst by name % | worst matched % | mean CD-J2J % | failed |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for m in ms:
        print(summary_row(m))
    if a.clicks:
        print("\n| mesh | click | vertex | from reference % | template (joints) | endpoints (ref) | "
              "by name max / mean % | matched max / mean % | CD-J2J % | within 2 % | note |")
        print("|---|---|---|---|---|---|---|---|---|---|---|")
        for m in ms:
            for line in click_rows(m):
                print(line)
    print("\n| meshes | count | clicks | same template | same joints | within 2 % | within 2 % matched | "
          "within 2 % but the head tip | "
          "mean worst joint % | median worst joint % | max worst joint % | mean CD-J2J % | "
          "failed (reference + clicks) |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    print(overall(ms, "all"))
    low = [m for m in ms if m["vertices"] < LOW_POLY]
    many = [m for m in ms if m["parts"] > 1]
    one = [m for m in ms if m["parts"] == 1 and m["vertices"] >= LOW_POLY]
    print(overall(low, f"low-poly (< {LOW_POLY:,} vertices)"))
    print(overall(many, "many parts (> 1)"))
    print(overall(one, "one part, >= 1,000 vertices"))
    if len(radii) > 1:
        for r in radii:
            print(overall(ms, f"clicks of the {100 * r:g} % ring", r))
    rep = [m["repeat"] for m in ms if m["repeat"] is not None]
    rep_dev = [r["deviation"] or 0.0 for r in rep]
    print(f"\ncontrol, the reference click run twice: largest joint deviation "
          f"{_fmt(max(rep_dev, default=None), 4)} % over {len(rep)} meshes")
    print(f"\nmachine: {cpu_name()}, {os.cpu_count()} cores; {host_speed()}")
    print(f"seconds: {total:.1f} for {sum(len(m['clicks']) + 2 for m in ms)} runs on {len(ms)} meshes")
    if a.img:
        def worst(m):
            return max((_geometric(c) for c in m["clicks"]), default=-1.0)

        cand = [m for m in ms if m["ref"] is not None and (not a.img_mesh or m["name"] == a.img_mesh)]
        if cand:
            m = max(cand, key=worst)
            out = picture(m, Path(a.img) / f"head_click_{m['name']}.png")
            if out:
                print(f"picture: {out}")


if __name__ == "__main__":
    main()
