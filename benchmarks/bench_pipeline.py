"""Per-stage seconds and peak memory of the pipeline, from 10k to 1M faces.

Meshes: the real ones in ../shared/data (homer 12k, horse 97k faces) and larger ones made by
midpoint-subdividing the horse (388k, then decimated to 1M from the next subdivision). Each
size runs in a fresh process so that peak memory (ru_maxrss) is that run's alone, and the
figure includes the process's imports.

    .venv/bin/python benchmarks/bench_pipeline.py [--sizes homer,horse,horse4,horse1m] [--repeat 3] [--superlu]

``--superlu`` runs as a plain ``pip install skelframe`` would, without the optional CHOLMOD.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _common import HEADS, SHARED, cpu_name, host_speed

CACHE = Path(tempfile.gettempdir()) / "skelframe-bench"


def machine() -> str:
    import numpy
    import scipy
    return (f"{platform.node()} | {cpu_name()} | {os.cpu_count()} cores | Python {platform.python_version()} | "
            f"numpy {numpy.__version__} | scipy {scipy.__version__} | {host_speed()}")


def make_mesh(name: str) -> tuple[Path, int]:
    """Path of the benchmark mesh ``name`` and its head vertex."""
    if name in HEADS:
        return SHARED / "meshes" / f"{name}.ply", HEADS[name]
    import numpy as np
    import open3d as o3d

    CACHE.mkdir(exist_ok=True)
    out = CACHE / f"{name}.ply"
    src = o3d.io.read_triangle_mesh(str(SHARED / "meshes" / "horse.ply"))
    head_p = np.asarray(src.vertices)[HEADS["horse"]]
    if not out.exists():
        if name == "horse4":
            m = src.subdivide_midpoint(1)
        elif name == "horse1m":
            m = src.subdivide_midpoint(2).simplify_quadric_decimation(1_000_000)
        else:
            raise SystemExit(f"unknown size {name}")
        o3d.io.write_triangle_mesh(str(out), m, write_ascii=False)
    V = np.asarray(o3d.io.read_triangle_mesh(str(out)).vertices)
    return out, int(np.argmin(np.linalg.norm(V - head_p, axis=1)))


def child(path: str, head: int, template: str, superlu: bool = False) -> None:
    if superlu:
        # what a plain `pip install skelframe` gets: solver "auto" without the cholmod extra
        import skelframe_plugins.lib.laplacian as lap

        lap.cholmod_available = lambda: False
    t0 = time.perf_counter()
    from skelframe.meshio import load_mesh
    from skelframe.pipeline import Pipeline

    t_imp = time.perf_counter() - t0
    t1 = time.perf_counter()
    mesh = load_mesh(path)
    load = time.perf_counter() - t1
    res = Pipeline({"template": {"name": template}, "export": {"formats": ["json"]}}).run(
        mesh, head, load_seconds=load)
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    print(json.dumps({"faces": mesh.n_faces, "vertices": mesh.n_vertices, "imports": t_imp,
                      "timings": res.timings, "peak_mb": rss, "joints": res.skeleton.n_joints,
                      "solver": res.field.info.get("solver"),
                      "crit": res.graph.info["critical_points"]}))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", default="homer,horse,horse4,horse1m")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--template", default="auto")
    ap.add_argument("--superlu", action="store_true",
                    help="run as without the optional cholmod extra (solver auto = SuperLU)")
    ap.add_argument("--child", nargs=2)
    a = ap.parse_args()
    if a.child:
        return child(a.child[0], int(a.child[1]), a.template, a.superlu)
    print(machine())
    stages = ["load", "repair", "endpoints", "field", "graph", "embedder", "template", "total"]
    print(f"{'mesh':<9}{'faces':>9} " + "".join(f"{s:>10}" for s in stages) + f"{'imports':>9}{'peak MB':>9}")
    for name in a.sizes.split(","):
        path, head = make_mesh(name)
        best = None
        for _ in range(a.repeat):
            out = subprocess.run([sys.executable, __file__, "--child", str(path), str(head), "--template", a.template]
                                 + (["--superlu"] if a.superlu else []),
                                 capture_output=True, text=True, check=True)
            r = json.loads(out.stdout.strip().splitlines()[-1])
            if best is None or r["timings"]["total"] < best["timings"]["total"]:
                best = r
        t = best["timings"]
        print(f"{name:<9}{best['faces']:>9} " + "".join(f"{t.get(s, 0.0):>10.3f}" for s in stages)
              + f"{best['imports']:>9.2f}{best['peak_mb']:>9.0f}")
    print("seconds, best of", a.repeat, "runs; peak MB = max resident set of the whole process; solver:",
          best["solver"] if best else "-")


if __name__ == "__main__":
    main()
