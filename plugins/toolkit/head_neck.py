"""Head and neck: where the neck and the head joints go along the line from the body to the head tip."""
from __future__ import annotations

from skelframe_plugins.toolkit.anatomy import narrowest_fraction

__all__ = ["head_and_neck"]


def head_and_neck(line, head_fraction, neck_fraction) -> tuple[float, float]:
    """Where the head and neck joints go on the line shoulders → head tip.

    ``"auto"``: the head joint at the throat, the narrowest contour between 30% and 75% of the
    line (where the skull starts: measured at 0.54 on the fox, 0.61 on the horse), and the
    neck halfway from the shoulders to it.

    Parameters
    ----------
    line : skelframe_plugins.toolkit.anatomy.Line
        The centre line from the shoulders to the head's tip (``Trunk.neck``), with contour
        widths.
    head_fraction : float or "auto"
        Where the head joint goes, as a fraction of the line's length; ``"auto"``: at the
        throat (0.5 when no contour can be measured there).
    neck_fraction : float or "auto"
        Where the neck joint goes; ``"auto"``: halfway to the head joint.

    Returns
    -------
    head : float
        The head joint's fraction of the line's length, for ``line.at``.
    neck : float
        The neck joint's fraction, kept at 95% of ``head`` or below.

    Raises
    ------
    ValueError
        A fraction is a string that is neither ``"auto"`` nor a number (``validate()``
        refuses it first).
    TypeError
        A fraction is neither a string nor a number.
    """
    hf = (narrowest_fraction(line, 0.3, 0.75, 0.5) if head_fraction == "auto" else float(head_fraction))
    nf = 0.5 * hf if neck_fraction == "auto" else float(neck_fraction)
    return hf, min(nf, 0.95 * hf)
