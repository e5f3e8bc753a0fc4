"""Regenerate the pictures in docs/img from the dev meshes (../shared/data) and the fox.

    .venv/bin/python scripts/doc_pictures.py               # every mesh
    .venv/bin/python scripts/doc_pictures.py flamingo      # only the meshes named

For every closed dev mesh: the raw embedding (``--endpoints auto --template none``) as
docs/img/raw_<name>.png, and the anatomy template's skeleton as docs/img/rig_<name>.png;
for the open and many-part meshes the template's skeleton only. Prints a markdown table of
the endpoints and critical-point counts. Pictures are renders, the meshes are not copied.
"""
from __future__ import annotations

import argparse
import os
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("SKELFRAME_SHARED_DATA", ROOT.parent / "shared" / "data"))
IMG = ROOT / "docs" / "img"


def manifest():
    rows = []
    for line in (SHARED / "MANIFEST.md").read_text().splitlines():
        c = [x.strip() for x in line.strip().strip("|").split("|")]
        if len(c) > 7 and re.fullmatch(r"\d+", c[6]):
            rows.append((c[0], c[1], c[4] == "yes", int(c[6])))
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description="Regenerate docs/img from the dev meshes.")
    ap.add_argument("names", nargs="*", help="draw only these meshes (MANIFEST names or 'octopus'); default: all")
    args = ap.parse_args()
    sys.path.insert(0, str(ROOT / "tests"))
    from _meshes import octopus
    from skelframe.artifacts import Mesh
    from skelframe.meshio import load_mesh
    from skelframe.pipeline import Pipeline
    from skelframe.tools.render import render_skeleton

    IMG.mkdir(parents=True, exist_ok=True)
    size = (1200, 640)
    cases = [(n, k, c, h, None) for n, k, c, h in manifest()]
    v, f, head = octopus()
    cases.append(("octopus", "synthetic, radial", True, head, Mesh(v, f)))
    if args.names:
        unknown = set(args.names) - {c[0] for c in cases}
        if unknown:
            ap.error(f"unknown mesh: {', '.join(sorted(unknown))}")
        cases = [c for c in cases if c[0] in args.names]
    print("| mesh | kind | endpoints | critical points before → after filtering (min/max/saddle, loops) | joints (raw) | template | joints |")
    print("|---|---|---|---|---|---|---|")
    for name, kind, closed, head, mesh in cases:
        mesh = mesh or load_mesh(SHARED / "meshes" / f"{name}.ply")
        raw = Pipeline({"template": {"name": "none"}, "export": {"formats": ["json"]}}).run(mesh, head)
        rig = Pipeline({"export": {"formats": ["json"]}}).run(mesh, head)
        if closed:
            render_skeleton(raw.work_mesh, raw.skeleton, IMG / f"raw_{name}.png", size=size,
                            title=f"{name}: raw embedding, {raw.skeleton.n_joints} joints",
                            up=rig.skeleton.info.get("frame", {}).get("up"))
        render_skeleton(rig.mesh, rig.skeleton, IMG / f"rig_{name}.png", size=size,
                        title=f"{name}: template {rig.skeleton.template}, {rig.skeleton.n_joints} joints")
        cp = raw.graph.info["critical_points"]
        fmt = lambda c: f"{c['min']}/{c['max']}/{c['saddle']}, {c['loops']}"
        print(f"| {name} | {kind} | {len(raw.endpoints.vertices)} + head | {fmt(cp['before'])} → {fmt(cp['after'])} | "
              f"{raw.skeleton.n_joints} | {rig.skeleton.template} | {rig.skeleton.n_joints} |")


if __name__ == "__main__":
    main()
