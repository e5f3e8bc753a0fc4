"""Every dev mesh with an artist's skeleton: run, evaluate, picture (docs/evaluation.md).

    .venv/bin/python benchmarks/eval_dev_meshes.py [--img docs/img] [--template auto] [NAME ...]

Prints a markdown table of the figures, grouped by the kind of character MANIFEST.md gives,
with the template expected for that kind beside the one chosen, a mean per kind and over
all, and writes docs/img/eval_<name>.png (both skeletons over the mesh). A model whose run
fails gets a row with the error. Meshes come from ../shared/data and are not copied.
"""
from __future__ import annotations

import argparse
import os
import re
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("SKELFRAME_SHARED_DATA", ROOT.parent / "shared" / "data"))


def heads() -> dict:
    """name -> head vertex of every rigged model in MANIFEST.md."""
    return {n: r["head"] for n, r in manifest().items()}


def manifest() -> dict:
    """name -> {"head", "kind"} of every rigged model in MANIFEST.md."""
    rows = {}
    for line in (SHARED / "MANIFEST.md").read_text().splitlines():
        c = [x.strip() for x in line.strip().strip("|").split("|")]
        if len(c) > 7 and re.fullmatch(r"\d+", c[6]) and c[5].startswith("yes"):
            rows[c[0]] = {"head": int(c[6]), "kind": c[1]}
    return rows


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


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--img", default=str(ROOT / "docs" / "img"))
    ap.add_argument("--template", default="auto")
    ap.add_argument("names", nargs="*", help="only these models (default: every rigged one)")
    a = ap.parse_args()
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
    right = total = 0
    for name in sorted(names, key=lambda n: (rows[n]["kind"].lower(), n)):
        kind, head = re.split(r"[^a-z]+", rows[name]["kind"].lower())[0], rows[name]["head"]
        want = expected_template(rows[name]["kind"])
        mesh = load_mesh(SHARED / "meshes" / f"{name}.ply")
        pipe = Pipeline({"template": {"name": a.template}, "export": {"formats": ["json"]}})
        try:
            res = pipe.run(mesh, head)
        except Exception as exc:   # noqa: BLE001 - a failure is a result of the table
            print(f"| {kind} | {name} | failed ({want}) | | | | | | | | {type(exc).__name__}: {str(exc)[:80]} | |")
            by_kind.setdefault(kind, []).append(None)
            total += 1
            continue
        with tempfile.TemporaryDirectory() as d:
            pipe.export(res, d)
            pred = read_skeleton(Path(d) / "skeleton.json")
        truth = read_skeleton(SHARED / "skeletons" / f"{name}.json")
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


if __name__ == "__main__":
    main()
