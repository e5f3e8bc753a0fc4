"""Joint names: made unique, as file formats and DCC importers need them."""
from __future__ import annotations

__all__ = ["make_unique"]


def make_unique(names) -> list[str]:
    """Make names unique by suffixing ``_2``, ``_3`` ... to the later duplicates.

    Parameters
    ----------
    names : sequence of str, length j

    Returns
    -------
    list of str, length j
        First occurrences unchanged; a suffix never collides with another name.
    """
    taken = set(names)
    seen: set = set()
    out = []
    for n in names:
        if n in seen:
            k = 2
            while f"{n}_{k}" in taken:
                k += 1
            n = f"{n}_{k}"
            taken.add(n)
        seen.add(n)
        out.append(n)
    return out
