"""``skelframe batch`` on the dev library: assets per minute, speed-up, memory, overhead.

    .venv/bin/python benchmarks/bench_batch.py [--workers 1,2] [--repeat 2] [--limit N]

Every mesh of ../shared/data/meshes that has a head in ../shared/data/MANIFEST.md, plus the
example fox, is written to a JSONL manifest and rigged with ``skelframe batch`` once per
``--workers`` value, each batch a fresh command timed from outside (wall clock); the worker
counts are run in turn ``--repeat`` times and the fastest batch of each is kept. Then each
asset is run once more with a plain ``skelframe run`` (a fresh process each, serially). The
overhead per asset is a batch worker's wall time minus that asset's ``skelframe run``, plus
the batch's own time (its start, the config checks, the hashes, the tables and the page).
Peak memory per worker is the ``peak_rss_mb`` the batch records for each asset (the worker
process's maximum resident set). Prints a Markdown table and the machine.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _common import ROOT, SHARED, cpu_name, host_speed

SKELFRAME = Path(sys.executable).with_name("skelframe")


def library() -> list[tuple[str, Path, int]]:
    """``(name, path, head)`` of every dev mesh with a head in MANIFEST.md (parsed as
    tests/conftest.py does), then the example fox."""
    rows = []
    manifest = SHARED / "MANIFEST.md"
    if manifest.exists():
        for line in manifest.read_text(encoding="utf-8").splitlines():
            cells = [c.strip() for c in line.strip().strip("|").split("|")]
            if len(cells) < 8 or not re.fullmatch(r"\d+", cells[6] or "x"):
                continue
            path = SHARED / "meshes" / f"{cells[0]}.ply"
            if path.exists():
                rows.append((cells[0], path, int(cells[6])))
    rows.append(("example_fox", ROOT / "examples" / "fox" / "fox.ply", 148))
    return rows


def run_batch(manifest: Path, out: Path, workers: int) -> tuple[float, list[dict]]:
    """Wall seconds of one ``skelframe batch`` and its result rows."""
    cmd = [str(SKELFRAME), "batch", str(manifest), "-o", str(out), "--workers", str(workers), "--quiet"]
    t = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True)
    wall = time.perf_counter() - t
    if proc.returncode not in (0, 1):
        raise SystemExit(f"{' '.join(cmd)} failed: {proc.stderr.strip()}")
    rows = [json.loads(x) for x in (out / "results.jsonl").read_text().splitlines()]
    return wall, rows


def run_single(path: Path, head: int, out: Path) -> float:
    """Wall seconds of one ``skelframe run`` (its status is not checked: a failing asset fails
    the same way in the batch)."""
    t = time.perf_counter()
    subprocess.run([str(SKELFRAME), "run", str(path), "--head", str(head), "-o", str(out)],
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - t


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", default="1,2", help="comma-separated worker counts (default 1,2)")
    ap.add_argument("--limit", type=int, default=None, help="only the first N assets")
    ap.add_argument("--repeat", type=int, default=2,
                    help="batches per worker count, interleaved (1, 2, 1, 2 ...); the fastest is kept")
    args = ap.parse_args(argv)
    assets = library()[:args.limit]
    counts = [int(w) for w in args.workers.split(",")]
    print(f"# {platform.node()}; {cpu_name()}; {os.cpu_count()} cores; Python {platform.python_version()}")
    print(f"# {host_speed()}")
    print(f"# {len(assets)} assets: every mesh of ../shared/data with a MANIFEST head, and the example fox")
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        manifest = tmp / "library.jsonl"
        manifest.write_text("".join(json.dumps({"path": str(p), "head": h}) + "\n" for _, p, h in assets))
        results = {}
        for k in range(args.repeat):             # interleaved, so a drift of the host's speed
            for w in counts:                     # does not favour one worker count
                shutil.rmtree(tmp / f"batch-{w}", ignore_errors=True)
                res = run_batch(manifest, tmp / f"batch-{w}", w)
                if w not in results or res[0] < results[w][0]:
                    results[w] = res
        singles = [run_single(p, h, tmp / "single" / name) for name, p, h in assets]
    n = len(assets)
    single = dict(zip((str(p) for _, p, _ in assets), singles))
    base_wall = results[counts[0]][0]
    print()
    print("| workers | wall (s) | assets/min | speed-up | ok / failed | peak MB per worker (median, max) |")
    print("|---|---|---|---|---|---|")
    for w in counts:
        wall, rows = results[w]
        ok = sum(r["status"] == "ok" for r in rows)
        peaks = [r["peak_rss_mb"] for r in rows if r.get("peak_rss_mb")]
        print(f"| {w} | {wall:.1f} | {n / wall * 60:.1f} | {base_wall / wall:.2f} | {ok} / {n - ok} "
              f"| {statistics.median(peaks):.0f}, {max(peaks):.0f} |")
    print()
    serial_wall, serial = results[counts[0]]
    extra = [r["wall_seconds"] - single[r["path"]] for r in serial if r.get("wall_seconds")]
    own = serial_wall - sum(r.get("wall_seconds") or 0 for r in serial)
    print(f"# plain skelframe run, a fresh process per asset, serially: {sum(singles):.1f} s in all, "
          f"{statistics.mean(singles):.2f} s per asset")
    print(f"# overhead per asset, {counts[0]} worker(s): a worker's wall time minus the same asset's "
          f"skelframe run: {statistics.mean(extra):+.2f} s mean ({min(extra):+.2f} to {max(extra):+.2f}); "
          f"the batch's own time (its start, config checks, hashes, tables, index.html): "
          f"{own:.1f} s, {own / n:.2f} s per asset")
    walls = [r["wall_seconds"] for r in serial if r.get("wall_seconds")]
    runs = [r["timings"]["total"] for r in serial if r.get("timings", {}).get("total")]
    print(f"# a worker, {counts[0]} worker(s): {statistics.mean(walls):.2f} s per asset from its start to its exit, "
          f"of which {statistics.mean(runs):.2f} s reading the mesh and running the pipeline (timings.total)")
    slow = sorted(serial, key=lambda r: -(r.get("wall_seconds") or 0))[:3]
    print("# slowest assets: " + ", ".join(
        f"{Path(r['path']).stem} {r['wall_seconds']:.1f} s ({r['status']})" for r in slow))
    for r in serial:
        if r["status"] != "ok":
            print(f"# {r['asset']}: {r['status']}: {r['error']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
