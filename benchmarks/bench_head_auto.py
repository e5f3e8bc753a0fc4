"""``--head auto`` on the dev meshes: the head, the up axis and the seconds, in many orientations.

    .venv/bin/python benchmarks/bench_head_auto.py [--rotations 34] [--meshes fox,horse] [--json out.json]
        [--sheet docs/img/head_auto.png]

Every mesh of ``../shared/data/meshes`` is turned by the 24 axis-aligned rotations (the proper
signed permutation matrices) and by 10 random rotations (uniform, seed 0), and
:func:`skelframe_plugins.lib.head_finder.find_head` runs on each copy. ``--rotations R`` keeps
the first R of those 34 (the identity first) for quick runs.

A run is *right* when the head vertex found lies within 5 % of the model's largest
bounding-box side of the head point given in ``MANIFEST.md`` or of the artist's head joint
(``skeletons/NAME.json``, a joint named ``head``) where there is one; *strict* counts the
manifest's point only. It *abstains* when its confidence is below the threshold
(:data:`~skelframe_plugins.lib.head_finder.MIN_CONFIDENCE`), and is *wrong* otherwise. The up
vector is right when it is within 45 degrees of the model's true up (rotated with it), which
for an axis-aligned model is exactly "snapping it to the nearest axis gives the true axis".

*File up* is what the exporters' ``source_up_axis = "auto"`` uses: the ``head`` stage's
choice between +Y and +Z (:func:`skelframe_plugins.lib.ground.up_axis_from_ground`, with
the manifest's head given), scored on the rotations that bring the model's true up onto +Y
or +Z (8 of the 24 axis-aligned ones; a file with another up axis cannot be described by
that setting).

Thresholds: the script also chooses the plausibility threshold on thickness and the
confidence threshold on the meshes with even index in sorted order and reports them on the
odd ones, and vice versa (``split-half``), by maximising the share right under the
constraint wrong <= 3 % on the choosing half. It does the same for the two numbers of the
head rules (``--rules``: :data:`~skelframe_plugins.lib.head_finder.BUMP_PERSISTENCE`, the
shortest protrusion without a neck that can be a head, and
:data:`~skelframe_plugins.lib.head_finder.LEG_LENGTH`, how long a pair of legs is for the
arthropod test), re-deciding every run from its recorded extremities with
``head_finder._choose`` (thickness and confidence at their defaults); on a tie it keeps the
weaker rule (the lower bump threshold, the longer legs).
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import re
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import SHARED, cpu_name, host_speed, manifest_rows  # noqa: E402

from skelframe.meshio import load_mesh  # noqa: E402
from skelframe_plugins.lib import head_finder as hf  # noqa: E402
from skelframe_plugins.lib.ground import up_axis_from_ground  # noqa: E402

#: The true up of each dev model, in its file's axes. How each was established:
#: - every glTF-sourced model (the q_* Quaternius ones, godot_mannequiny, kaykit_manny,
#:   q_woman_witch, phoenix_bird, fox, flamingo, the octopuses, jw_squid, roman_starfish) is +Y
#:   by the glTF convention, and their artists' skeletons stand along +Y where they have one;
#:   the flying flamingo and phoenix_bird have their backs towards +Y, the octopuses their
#:   mantle, the starfish its spiny back (the head point in MANIFEST.md is on that side);
#: - brainstem is +Z although it came from a glTF: its bounding box is tallest in z and its
#:   head point sits at the top of z (0.95 of the z extent) with the feet at the bottom;
#: - horse is +Z: its four hooves are at the minimum of z and its head near the top;
#: - tosca_gorilla is +Z: feet at the minimum of z, the head point at 0.92 of the z extent;
#: - homer is +Y: the head point is the top of y (1.00 of the y extent), the feet at its minimum;
#: - spot is +Y: the four feet at the minimum of y, the head in front (-z) at mid height;
#: - rignet_2982 is +Y (RigNet's OBJ convention): the feet at the minimum of y, facing +z.
UP = {name: np.array([0.0, 1.0, 0.0]) for name in (
    "fox", "flamingo", "godot_mannequiny", "homer", "jw_squid", "kaykit_manny", "nbogie_octopus",
    "chill_octopus", "phoenix_bird", "q_bull", "q_dolphin", "q_frog", "q_husky", "q_knight",
    "q_mech_george", "q_spider", "q_stegosaurus", "q_trex", "q_woman_witch", "rignet_2982",
    "roman_starfish", "spot")}
UP.update({name: np.array([0.0, 0.0, 1.0]) for name in ("brainstem", "horse", "tosca_gorilla")})

TOLERANCE = 0.05
MAX_WRONG = 0.03


def manifest_heads() -> dict:
    """name -> (kind, head vertex) from every table of MANIFEST.md."""
    return {name: (r["kind"], r["head"]) for name, r in manifest_rows().items()}


def artist_head(name: str):
    p = SHARED / "skeletons" / f"{name}.json"
    if not p.exists():
        return None
    joints = json.loads(p.read_text(encoding="utf-8"))["joints"]
    for j in joints:
        if j["name"].lower() in ("head", "b_head_05", "b_head_06") or re.fullmatch(r"(b_)?head(_\d+)?", j["name"].lower()):
            return np.array(j["position"], dtype=float)
    return None


def rotations(n: int) -> list[np.ndarray]:
    """The 24 proper signed permutation matrices (identity first), then uniform random ones."""
    import itertools

    out = [np.eye(3)]
    for perm in itertools.permutations(range(3)):
        for signs in itertools.product((1, -1), repeat=3):
            R = np.zeros((3, 3))
            R[range(3), perm] = signs
            if np.linalg.det(R) > 0 and not np.allclose(R, np.eye(3)):
                out.append(R)
    rng = np.random.default_rng(0)
    for _ in range(10):
        q, r = np.linalg.qr(rng.normal(size=(3, 3)))
        q = q * np.sign(np.diag(r))
        if np.linalg.det(q) < 0:
            q[:, 0] = -q[:, 0]
        out.append(q)
    return out[:n]


def decide(run: dict, min_thickness: float, min_confidence: float) -> str:
    ok = (not run["hard_doubts"] and run["thickness"] >= min_thickness and run["margin"] >= min_confidence)
    if not ok:
        return "abstain"
    return "right" if run["right"] else "wrong"


def _shares(outcomes) -> dict:
    """The share of each outcome ("right", "abstain", "wrong") among ``outcomes``."""
    d = list(outcomes)
    n = max(len(d), 1)
    return {k: d.count(k) / n for k in ("right", "abstain", "wrong")}


def _best(runs, grid, shares_fn, tiebreak):
    """The pair of ``grid`` whose shares maximise right with wrong <= 3 % (or, when none
    keeps wrong that low, minimise wrong); ties by ``tiebreak(pair)``, then grid order."""
    best = None
    for a, b in grid:
        s = shares_fn(runs, a, b)
        ok = s["wrong"] <= MAX_WRONG
        key = (ok, s["right"] if ok else -s["wrong"], *tiebreak(a, b))
        if best is None or key > best[0]:
            best = (key, float(a), float(b))
    return best[1], best[2]


THRESHOLD_GRID = [(t, c) for t in np.round(np.arange(0.0, 0.161, 0.01), 3)
                  for c in np.round(np.arange(0.0, 0.951, 0.05), 3)]


def shares(runs, t, c):
    return _shares(decide(r, t, c) for r in runs)


def choose(runs):
    """The (thickness, confidence) thresholds that maximise right with wrong <= 3 %."""
    return _best(runs, THRESHOLD_GRID, shares, lambda t, c: (-t, -c))


def redecide(run: dict, bump: float, legs: float) -> str:
    """The outcome of a run with other rule numbers, from its recorded extremities."""
    c = run["cands"]
    order, _, margin, doubts = hf._choose(c["thickness"], c["persistence"], c["plane_distance"], c["paired"],
                                          c["leg"], c["neck"], run["residual"], hf.PLANE_TOLERANCE,
                                          bump_persistence=bump, leg_length=legs)
    b = int(order[0])
    ok = (not doubts and c["thickness"][b] >= hf.MIN_THICKNESS and margin >= hf.MIN_CONFIDENCE)
    if not ok:
        return "abstain"
    return "right" if c["right"][b] else "wrong"


RULE_GRID = [(b, l) for b in np.round(np.arange(0.0, 0.51, 0.05), 2) for l in (0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0, 9.0)]


def rule_shares(runs, b, l):
    return _shares(redecide(r, b, l) for r in runs)


def choose_rules(runs):
    """The (bump persistence, leg length) that maximise right with wrong <= 3 %."""
    return _best(runs, RULE_GRID, rule_shares, lambda b, l: (-b, l))


def split_half(runs, choose_fn, shares_fn, describe) -> None:
    """Print what ``choose_fn`` picks on each half of the meshes (even and odd index in sorted
    order) and the right / abstain / wrong shares ``shares_fn`` gives on both halves."""
    for half, other in ((0, 1), (1, 0)):
        pick = [r for r in runs if r["index"] % 2 == half]
        rep = [r for r in runs if r["index"] % 2 == other]
        if not pick or not rep:
            continue
        values = choose_fn(pick)
        sp, sr = shares_fn(pick, *values), shares_fn(rep, *values)
        print(f"  chosen on {'even' if half == 0 else 'odd'}: {describe(*values)} -> "
              f"choosing half right {sp['right']:.0%} abstain {sp['abstain']:.0%} wrong {sp['wrong']:.0%}; "
              f"other half right {sr['right']:.0%} abstain {sr['abstain']:.0%} wrong {sr['wrong']:.0%}")


def _file_up(runs) -> str:
    """The share of runs whose file up axis is right, among those where it can be scored."""
    scored = [r["file_up_right"] for r in runs if "file_up_right" in r]
    return f"{sum(scored) / len(scored):.0%}" if scored else "-"


def tile(mesh, name: str, found: int, given: int, outcome: str, confidence: float):
    """One mesh drawn from the front in its own up, the found head vertex (red) over the
    manifest's (blue), captioned with the outcome; a PIL image."""
    import tempfile

    from PIL import Image
    from skelframe.artifacts import Skeleton
    from skelframe.tools.render import render_skeletons_compare

    one = lambda v, n: Skeleton(mesh.vertices[[v]], [-1], names=[n])  # noqa: E731
    word = {"right": "right", "abstain": "abstains", "wrong": "WRONG"}[outcome]
    with tempfile.TemporaryDirectory() as d:
        path = render_skeletons_compare(mesh, one(found, "found"), one(given, "given"), Path(d) / "t.png",
                                        views=("front", "side"), size=(640, 360), up=UP[name],
                                        labels=(f"found {found}", f"manifest {given}"),
                                        title=f"{name}: {word} (confidence {confidence:.2f})")
        im = Image.open(path)
        im.load()
    return im.convert("RGB")


def contact_sheet(tiles, path: Path, columns: int = 3) -> Path:
    """The tiles in rows of ``columns``, palette-quantised, written atomically to ``path``."""
    from PIL import Image
    from skelframe.atomic import atomic_path

    w, h = tiles[0].size
    rows = -(-len(tiles) // columns)
    sheet = Image.new("RGB", (columns * w, rows * h), "white")
    for i, t in enumerate(tiles):
        sheet.paste(t, ((i % columns) * w, (i // columns) * h))
    sheet = sheet.quantize(colors=256, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE)
    with atomic_path(path, suffix=".png") as tmp:
        sheet.save(tmp, format="PNG", optimize=True)
    return path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rotations", type=int, default=34, help="how many of the 34 rotations (identity first)")
    ap.add_argument("--meshes", default=None, help="comma-separated names (default: all)")
    ap.add_argument("--json", default=None, help="write every run here")
    ap.add_argument("--sheet", default=None, metavar="PNG",
                    help="draw every mesh in its own orientation with the head found (red) and the "
                         "manifest's (blue) into one picture")
    args = ap.parse_args()
    heads = manifest_heads()
    names = sorted(p.stem for p in (SHARED / "meshes").glob("*.ply"))
    if args.meshes:
        names = [n for n in names if n in args.meshes.split(",")]
    Rs = rotations(args.rotations)
    print(f"{platform.node()} | {cpu_name()} | {os.cpu_count()} cores | Python {platform.python_version()} | {host_speed()}")
    print(f"{len(names)} meshes x {len(Rs)} rotations; right = within {TOLERANCE:.0%} of the largest side; "
          f"thresholds: thickness {hf.MIN_THICKNESS}, confidence {hf.MIN_CONFIDENCE}")
    runs = []
    tiles = []
    hdr = f"{'mesh':18s} {'kind':11s} {'n':>6s} {'right':>6s} {'strict':>6s} {'abst':>6s} {'wrong':>6s} {'up ok':>6s} {'file up':>7s} {'s/call':>7s}"
    print(hdr)
    all_names = sorted(p.stem for p in (SHARED / "meshes").glob("*.ply"))
    for name in names:
        mesh = load_mesh(SHARED / "meshes" / f"{name}.ply")
        V, F = mesh.vertices, mesh.faces
        kind, hv = heads[name]
        targets = [V[hv]]
        aj = artist_head(name)
        if aj is not None:
            targets.append(aj)
        mine = []
        for ri, R in enumerate(Rs):
            t0 = time.perf_counter()
            g = hf.find_head(V @ R.T, F)
            sec = time.perf_counter() - t0
            p = V[g.vertex]       # vertex ids survive the rotation: compare in the file's frame
            d = [float(np.linalg.norm(p - q)) / mesh.scale for q in targets]
            up_true = R @ UP[name]
            ang = float(np.degrees(np.arccos(np.clip(g.up @ up_true, -1, 1))))
            run = {"mesh": name, "index": all_names.index(name), "rotation": ri, "vertex": g.vertex,
                   "dist": d[0], "right": min(d) <= TOLERANCE, "strict": d[0] <= TOLERANCE,
                   "margin": g.margin, "confidence": g.confidence, "thickness": g.candidates[0]["thickness"],
                   # every failed check but the thickness one, whose threshold is swept below
                   "hard_doubts": [x for x in g.doubts if "is thin" not in x],
                   "residual": g.plane_residual, "up_angle": ang, "up_right": ang < 45.0,
                   "up_method": g.up_method, "seconds": sec,
                   # every extremity, to re-decide the run with other rule numbers (redecide)
                   "cands": {k: [cd[k] for cd in g.candidates] for k in
                             ("thickness", "persistence", "plane_distance", "paired", "leg", "neck")}}
            run["cands"]["right"] = [min(float(np.linalg.norm(V[cd["vertex"]] - q)) / mesh.scale for q in targets)
                                     <= TOLERANCE for cd in g.candidates]
            run["outcome"] = decide(run, hf.MIN_THICKNESS, hf.MIN_CONFIDENCE)
            if ri == 0 and args.sheet:
                tiles.append(tile(mesh, name, g.vertex, hv, run["outcome"], g.confidence))
            file_up = [a for a, e in (("Y", 1), ("Z", 2)) if np.allclose(up_true, np.eye(3)[e])]
            if file_up:
                Vr = V @ R.T
                t0 = time.perf_counter()
                run["file_up_right"] = up_axis_from_ground(Vr, F, Vr[hv]).axis == file_up[0]
                run["file_up_seconds"] = time.perf_counter() - t0
            mine.append(run)
        runs += mine
        k = len(mine)
        c = lambda key, val=None: sum((r[key] == val) if val is not None else bool(r[key]) for r in mine) / k
        print(f"{name:18s} {kind[:11]:11s} {len(V):6d} {c('outcome', 'right'):6.0%} "
              f"{sum(r['strict'] and r['outcome'] == 'right' for r in mine) / k:6.0%} "
              f"{c('outcome', 'abstain'):6.0%} {c('outcome', 'wrong'):6.0%} {c('up_right'):6.0%} "
              f"{_file_up(mine):>7s} {np.median([r['seconds'] for r in mine]):7.3f}", flush=True)
    n = len(runs)
    tot = {k: sum(r["outcome"] == k for r in runs) / n for k in ("right", "abstain", "wrong")}
    strict = sum(r["strict"] and r["outcome"] == "right" for r in runs) / n
    print(f"{'overall':18s} {'':11s} {'':6s} {tot['right']:6.0%} {strict:6.0%} {tot['abstain']:6.0%} "
          f"{tot['wrong']:6.0%} {sum(r['up_right'] for r in runs) / n:6.0%} "
          f"{_file_up(runs):>7s} {np.median([r['seconds'] for r in runs]):7.3f}")
    fu = [r["file_up_seconds"] for r in runs if "file_up_seconds" in r]
    if fu:
        print(f"file up: {sum(r['file_up_right'] for r in runs if 'file_up_right' in r)} right of {len(fu)} "
              f"runs; {max(fu):.3f} s per call at most")
    conf = [r for r in runs if r["outcome"] == "right"]
    if conf:
        print(f"up right where the head is right: {sum(r['up_right'] for r in conf) / len(conf):.0%}")
    big = [r for r in runs if r["mesh"] in ("horse", "brainstem", "tosca_gorilla")]
    if big:
        print(f"seconds per call on the three largest meshes: max {max(r['seconds'] for r in big):.3f}")
    print("split-half thresholds (chosen on one half of the meshes in sorted order, reported on the other):")
    split_half(runs, choose, shares, lambda t, c: f"thickness >= {t:.2f}, confidence >= {c:.2f}")
    print(f"split-half rule numbers (bump persistence, default {hf.BUMP_PERSISTENCE}; leg length, default "
          f"{hf.LEG_LENGTH}; 9 = no arthropod test):")
    split_half(runs, choose_rules, rule_shares, lambda b, l: f"bump persistence >= {b:.2f}, legs >= {l:.1f}")
    if args.json:
        Path(args.json).write_text(json.dumps(runs, indent=1), encoding="utf-8")
    if tiles:
        print(f"sheet: {contact_sheet(tiles, Path(args.sheet))}")


if __name__ == "__main__":
    main()
