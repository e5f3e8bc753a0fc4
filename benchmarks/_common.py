"""What the benchmark scripts share: where the dev meshes are, their head vertices, the machine."""
from __future__ import annotations

import os
import platform
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("SKELFRAME_SHARED_DATA", ROOT.parent / "shared" / "data"))
#: head vertices from ../shared/data/MANIFEST.md
HEADS = {"fox": 148, "flamingo": 191, "rignet_2982": 483, "spot": 1487, "homer": 3026,
         "horse": 11141, "tosca_gorilla": 12771, "brainstem": 16783}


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
