"""Seconds per sparse solver for the harmonic field's Dirichlet solve, per dev mesh.

    .venv/bin/python benchmarks/bench_solvers.py [--repeat 3] [mesh ...]

Times each solver of ``skelframe_plugins.lib.laplacian.solve_dirichlet`` (SuperLU with COLAMD,
SuperLU with MMD on A+A^T in symmetric mode without pivoting, ``spsolve``, CHOLMOD through
cvxopt and cholespy when installed; the factoring ones also in skelframe's nested-dissection
order, columns ``+nd``, with the order's own time in ``order (s)``) on the intrinsic Laplacian of each mesh in
../shared/data/meshes, with the head and the ``auto`` endpoints as constraints. A mesh can
also be given as ``PATH:HEAD`` (e.g. the subdivided horses that bench_pipeline.py caches in
/tmp/skelframe-bench). Prints the machine, then one row per mesh: the
best of ``--repeat`` runs in seconds (factorisation + solve; the Laplacian is built once
and timed separately), and the largest difference from the SuperLU-MMD solution.
"""
from __future__ import annotations

import argparse
import os
import platform
import sys
import time

import numpy as np
import scipy

from _common import SHARED, cpu_name, host_speed, mesh_arg


def best_of(fn, repeat: int) -> tuple[float, np.ndarray]:
    best, out = np.inf, None
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t)
    return best, out


def main(argv=None) -> int:
    from skelframe.meshio import load_mesh
    from skelframe_plugins.endpoints.auto import AutoEndpoints
    from skelframe_plugins.lib.laplacian import (FACTORING, cholespy_available, cholmod_available, intrinsic_laplacian,
                                             solve_dirichlet)
    from skelframe_plugins.lib.ordering import laplacian_edges, nested_dissection

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("meshes", nargs="*", default=["fox", "flamingo", "rignet_2982", "spot", "homer", "horse"])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)

    solvers = ["superlu-colamd", "superlu-mmd", "spsolve"]
    if cholmod_available():
        solvers.append("cholmod")
    if cholespy_available():
        import cholespy  # noqa: F401
        from importlib.metadata import version
        solvers.append("cholespy")
        chol = f"cholespy {version('cholespy')}"
    else:
        chol = "cholespy not installed"
    print(f"# {platform.platform()}; {cpu_name()}; {os.cpu_count()} cores; Python "
          f"{platform.python_version()}; numpy {np.__version__}; scipy {scipy.__version__}; {chol}")
    print(f"# {host_speed()}")
    print(f"# best of {args.repeat}; seconds for factorisation + solve")
    runs = [(s, False) for s in solvers] + [(s, True) for s in solvers if s in FACTORING]
    heads = [s + ("+nd" if nd else "") for s, nd in runs]
    print("| mesh | vertices | constraints | laplacian (s) | order (s) | " + " | ".join(heads) + " | max diff |")
    print("|---|---|---|---|---|" + "---|" * len(runs) + "---|")
    for name in args.meshes:
        path, head, name = mesh_arg(name)
        if not path.exists() or head is None:
            print(f"# {name}: not found in {SHARED}, skipped", file=sys.stderr)
            continue
        mesh = load_mesh(path)
        ep = AutoEndpoints(verify=False).run(mesh, head)
        fixed, vals = ep.all_vertices, ep.all_values
        t_lap, L = best_of(lambda: intrinsic_laplacian(mesh.vertices, mesh.faces), args.repeat)
        t_ord, order = best_of(lambda: nested_dissection(mesh.vertices, *laplacian_edges(L)), args.repeat)
        cells, ref, diff = [], None, 0.0
        for s, nd in runs:
            t, u = best_of(lambda: solve_dirichlet(L, fixed, vals, solver=s, order=order if nd else None),
                           args.repeat)
            cells.append(f"{t:.4f}")
            if s == "superlu-mmd" and not nd:
                ref = u
            elif ref is not None:
                diff = max(diff, float(np.abs(u - ref).max() / (vals.max() or 1.0)))
        # colamd ran before the reference: compare it too
        u0 = solve_dirichlet(L, fixed, vals, solver="superlu-colamd")
        diff = max(diff, float(np.abs(u0 - ref).max() / (vals.max() or 1.0)))
        print(f"| {name} | {mesh.n_vertices} | {len(fixed)} | {t_lap:.4f} | {t_ord:.4f} | " + " | ".join(cells)
              + f" | {diff:.1e} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
