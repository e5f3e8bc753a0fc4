"""Every dev mesh with an artist's skeleton: run, evaluate, picture (docs/evaluation.md).

    .venv/bin/python benchmarks/eval_dev_meshes.py [--img docs/img] [--template auto]

Prints a markdown table of the figures and writes docs/img/eval_<name>.png (both skeletons
over the mesh). Meshes come from ../shared/data and are not copied.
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
    rows = {}
    for line in (SHARED / "MANIFEST.md").read_text().splitlines():
        c = [x.strip() for x in line.strip().strip("|").split("|")]
        if len(c) > 7 and re.fullmatch(r"\d+", c[6]) and c[5].startswith("yes"):
            rows[c[0]] = int(c[6])
    return rows


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--img", default=str(ROOT / "docs" / "img"))
    ap.add_argument("--template", default="auto")
    a = ap.parse_args()
    from skelframe.tools.evaluation import evaluate, read_skeleton
    from skelframe.meshio import load_mesh
    from skelframe.pipeline import Pipeline
    from skelframe.tools.render import render_skeletons_compare

    print("| model | template | joints (truth) | CD-J2J % | CD-J2B % | CD-B2B % | precision | recall | F1 | spine tilt (truth) | legs height (truth) |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    sums = []
    for name, head in sorted(heads().items()):
        mesh = load_mesh(SHARED / "meshes" / f"{name}.ply")
        pipe = Pipeline({"template": {"name": a.template}, "export": {"formats": ["json"]}})
        res = pipe.run(mesh, head)
        with tempfile.TemporaryDirectory() as d:
            pipe.export(res, d)
            pred = read_skeleton(Path(d) / "skeleton.json")
        truth = read_skeleton(SHARED / "skeletons" / f"{name}.json")
        r = evaluate(pred, truth, mesh)
        render_skeletons_compare(mesh, pred, truth, Path(a.img) / f"eval_{name}.png", size=(1400, 700))

        def g(key):
            return r["metrics"].get(key)

        def fmt(x, p=2):
            return "n/a" if x is None else f"{x:.{p}f}"

        ana = r.get("anatomy", {})
        ap_, at_ = ana.get("pred", {}), ana.get("truth", {})
        cell = {k: f"{fmt(ap_.get(k))} ({fmt(at_.get(k))})" for k in ("spine_tilt", "legs_height")}
        print(f"| {name} | {res.skeleton.template} | {pred.n_joints} ({truth.n_joints}) | {fmt(g('cd_j2j'))} | "
              f"{fmt(g('cd_j2b'))} | {fmt(g('cd_b2b'))} | {fmt(g('precision'), 3)} | {fmt(g('recall'), 3)} | "
              f"{fmt(g('f1'), 3)} | {cell['spine_tilt']} | {cell['legs_height']} |")
        sums.append((g("cd_j2j"), g("f1")))
    if sums:
        print(f"\nmean CD-J2J {sum(s[0] for s in sums) / len(sums):.2f} %, mean F1 {sum(s[1] for s in sums) / len(sums):.3f}")


if __name__ == "__main__":
    main()
