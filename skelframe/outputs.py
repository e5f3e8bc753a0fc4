"""The output folder's contract: a run replaces skelframe's own files there, never anyone else's.

A run writes its files into a staging folder inside the output folder and moves them into
place only when every exporter has succeeded (:func:`publish`). Then:

* the files of an earlier run that this run did not write again (another format, a
  different ``--export``) are removed, so the folder never mixes two runs;
* the names written are recorded in ``.skelframe-outputs.json``, so the next run knows
  which files are skelframe's.

skelframe's files are those that record names, plus any file named like one of the
registered exporters' outputs (``skeleton.json``, ``skeleton.usda`` ...). A folder holding
other files is refused before any work (:func:`check_outdir`) unless ``force`` is given;
then skelframe's files are still replaced and the others are left alone. Hidden files
(``.name``) are never looked at.
"""
from __future__ import annotations

import json
import os
from pathlib import Path

from .atomic import publish_dir, write_text_atomic
from .errors import SkelframeError

__all__ = ["RECORD", "owned_files", "check_outdir", "publish"]

#: the file that lists what the last run wrote into the folder
RECORD = ".skelframe-outputs.json"


def owned_files(outdir: Path, known_names=()) -> set[str]:
    """Names of the files in ``outdir`` that are skelframe's: recorded by the last run, or
    named like an exporter's output (``known_names``)."""
    outdir = Path(outdir)
    names = set(known_names)
    try:
        names |= set(json.loads((outdir / RECORD).read_text(encoding="utf-8")).get("files", []))
    except (OSError, ValueError, AttributeError):
        pass
    return {n for n in names if isinstance(n, str) and "/" not in n and n not in ("", ".", "..")}


def _foreign(outdir: Path, known_names) -> list[str]:
    if not outdir.is_dir():
        return []
    owned = owned_files(outdir, known_names)
    return sorted(p.name for p in outdir.iterdir() if not p.name.startswith(".") and p.name not in owned)


def check_outdir(outdir: str | Path, known_names=(), force: bool = False) -> None:
    """Refuse, with one line, an output folder that holds files skelframe did not write.

    Parameters
    ----------
    outdir : path
        The output folder (it need not exist; nothing is created).
    known_names : iterable of str
        File names of the registered exporters' outputs.
    force : bool
        Write into such a folder anyway (only skelframe's files are replaced).
    """
    if force:
        return
    foreign = _foreign(Path(outdir), known_names)
    if foreign:
        shown = ", ".join(foreign[:3]) + (f" and {len(foreign) - 3} more" if len(foreign) > 3 else "")
        raise SkelframeError(f"output folder {outdir} holds files skelframe did not write ({shown}); "
                             f"choose another folder, or pass --force to write there anyway "
                             f"(only skelframe's own files are replaced)")


def publish(staging: Path, outdir: Path, known_names=()) -> list[Path]:
    """Move the staged files into ``outdir``, remove the earlier run's files this run did not
    write again, and record what is there now. Returns the paths written."""
    outdir = Path(outdir)
    before = owned_files(outdir, known_names)
    moved = publish_dir(staging, outdir)
    now = {p.name for p in moved}
    for name in sorted(before - now):
        p = outdir / name
        if p.is_file() and not p.is_symlink():
            os.unlink(p)
    write_text_atomic(outdir / RECORD, json.dumps({"files": sorted(now)}, indent=1) + "\n")
    return moved
