"""What the benchmark scripts share: where the dev meshes are, their head vertices, the machine."""
from __future__ import annotations

import os
import platform
import re
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("SKELFRAME_SHARED_DATA", ROOT.parent / "shared" / "data"))
#: head vertices from ../shared/data/MANIFEST.md
HEADS = {"fox": 148, "flamingo": 118, "rignet_2982": 483, "spot": 1487, "homer": 3026,
         "horse": 11141, "tosca_gorilla": 12771, "brainstem": 16783}


def manifest_rows(rigged_only: bool = False) -> dict:
    """name -> {"kind", "head", "rigged"} of every mesh of ``MANIFEST.md`` (every table), or of
    the rigged ones (an artist's skeleton) with ``rigged_only``."""
    rows = {}
    for line in (SHARED / "MANIFEST.md").read_text(encoding="utf-8").splitlines():
        c = [x.strip() for x in line.strip().strip("|").split("|")]
        if line.startswith("|") and len(c) > 7 and re.fullmatch(r"\d+", c[6]):
            rigged = c[5].startswith("yes")
            if rigged or not rigged_only:
                rows[c[0]] = {"head": int(c[6]), "kind": c[1], "rigged": rigged}
    return rows


def cpu_name() -> str:
    """The processor's model name (from /proc/cpuinfo where there is one)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def mesh_arg(arg: str) -> tuple[Path, int | None, str]:
    """``(path, head, name)`` for a dev mesh name or a ``PATH:HEAD`` argument."""
    if ":" in arg:
        path, head = arg.rsplit(":", 1)
        return Path(path), int(head), Path(path).stem
    path = SHARED / "meshes" / f"{arg}.ply"
    if arg == "fox" and not path.exists():
        path = ROOT / "examples" / "fox" / "fox.ply"
    return path, HEADS.get(arg), arg


def host_speed() -> str:
    """Seconds of two fixed workloads, to compare figures measured on different days.

    The project's machine is a shared virtual machine whose speed drifts (the same commit
    ran the 1M-face benchmark in 3.7 s one day and 4.5-6 s on another): a figure means little
    without how fast the host was at the time. ``sort`` is numpy sorting 2M doubles three
    times (memory and SIMD bound, like most of the pipeline), ``loop`` a 2M-step Python loop
    (the interpreter). Best of three each; lower is a faster host.
    """
    import numpy as np

    a = np.random.default_rng(0).random(2_000_000)
    sort = loop = float("inf")
    for _ in range(3):
        t = time.perf_counter()
        for _ in range(3):
            np.sort(a)
        sort = min(sort, time.perf_counter() - t)
        t = time.perf_counter()
        s = 0
        for i in range(2_000_000):
            s += i
        loop = min(loop, time.perf_counter() - t)
    return f"host speed: sort {sort:.3f} s, loop {loop:.3f} s (lower is faster)"
