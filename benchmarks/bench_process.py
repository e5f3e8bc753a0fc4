"""Seconds and peak memory of the whole ``skelframe run`` process, imports and outputs included.

    .venv/bin/python benchmarks/bench_process.py [--repeat 3] [--export default|json|...] [mesh ...]

What a user waits for at the shell: the interpreter starting, the imports, reading the mesh,
the pipeline, and writing every output (by default ``skeleton.json``, ``skeleton.usda`` with
the bound mesh, ``skeleton.bvh`` and ``preview.png``). Each run is a fresh process, timed from
outside (wall clock) with its peak resident memory from ``wait4``; the best of ``--repeat``
runs is printed, with the in-process ``timings.total`` that ``skeleton.json`` reports beside
it. Meshes are names from ../shared/data/meshes (with their MANIFEST head vertex) or
``PATH:HEAD``.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _common import cpu_name, host_speed, mesh_arg

SKELFRAME = Path(sys.executable).with_name("skelframe")


def one_run(path: Path, head: int, export: str | None) -> tuple[float, float, float]:
    """(wall seconds, peak MB, timings.total) of one ``skelframe run``."""
    with tempfile.TemporaryDirectory() as out:
        cmd = [str(SKELFRAME), "run", str(path), "--head", str(head), "-o", out]
        if export:
            cmd += ["--export", export]
        t = time.perf_counter()
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        _, status, usage = os.wait4(proc.pid, 0)
        wall = time.perf_counter() - t
        proc.returncode = os.waitstatus_to_exitcode(status)
        err = proc.stderr.read().decode()
        proc.stderr.close()
        if proc.returncode:
            raise SystemExit(f"{' '.join(cmd)} failed: {err.strip()}")
        total = json.loads((Path(out) / "skeleton.json").read_text())["timings"]["total"]
        return wall, usage.ru_maxrss / 1024.0, total


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("meshes", nargs="*", default=["fox", "homer", "horse"])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--export", default=None, help="formats for --export (default: the tool's default)")
    args = ap.parse_args(argv)
    from skelframe_plugins.lib.laplacian import resolve_solver

    print(f"# {platform.node()}; {cpu_name()}; {os.cpu_count()} cores; Python {platform.python_version()}; "
          f"solver auto = {resolve_solver('auto')}; exports: {args.export or 'default'}")
    print(f"# {host_speed()}")
    print(f"# best of {args.repeat} fresh processes")
    print("| mesh | faces | process (s) | timings.total (s) | peak MB |")
    print("|---|---|---|---|---|")
    for name in args.meshes:
        path, head, name = mesh_arg(name)
        if not path.exists() or head is None:
            print(f"# {name}: not found, skipped", file=sys.stderr)
            continue
        runs = [one_run(path, head, args.export) for _ in range(args.repeat)]
        wall, peak, total = min(runs)
        from skelframe.meshio import load_mesh

        faces = load_mesh(path).n_faces
        print(f"| {name} | {faces:,} | {wall:.2f} | {total:.3f} | {peak:.0f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
