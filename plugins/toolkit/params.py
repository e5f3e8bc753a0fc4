"""Small checks that the stages' ``validate()`` methods share."""
from __future__ import annotations

__all__ = ["is_number", "is_int", "check_fractions"]


def is_number(v, lo: float, hi: float, open_lo: bool = False, open_hi: bool = False) -> bool:
    """A real number (not a bool) in [lo, hi], with open ends on request."""
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return False
    return (lo < v if open_lo else lo <= v) and (v < hi if open_hi else v <= hi)


def is_int(v, lo: int, hi: int) -> bool:
    """An integer (not a bool) in [lo, hi]."""
    return isinstance(v, int) and not isinstance(v, bool) and lo <= v <= hi


def check_fractions(stage, name: str) -> None:
    """``stage.<name>`` must be an increasing list of 1-8 numbers in (0, 1)."""
    v = getattr(stage, name)
    ok = (isinstance(v, (list, tuple)) and 1 <= len(v) <= 8 and list(v) == sorted(v)
          and all(is_number(x, 0, 1, True, True) for x in v))
    stage._check(ok, name, "an increasing list of 1-8 numbers in (0, 1)")
