"""Up axes: the rotations between Y-up and Z-up coordinates, and what an exporter records.

Pure numpy, shared by every exporter that converts coordinates (USD, BVH).
"""
from __future__ import annotations

import numpy as np

__all__ = ["AXES", "SOURCE_AXES", "axis_conversion", "convert_points", "coordinate_record", "source_up_axis"]

AXES = ("Y", "Z")
#: what an exporter's ``source_up_axis`` takes: an axis, or ``"auto"`` (found by the run's
#: ``head`` stage from where the body stands, :func:`source_up_axis`)
SOURCE_AXES = (*AXES, "auto")

#: rows map a source vector to the target frame: ``new = old @ _ROT[(src, dst)].T``
_ROT = {
    ("Y", "Y"): np.eye(3),
    ("Z", "Z"): np.eye(3),
    ("Y", "Z"): np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]]),   # (x, y, z) -> (x, -z, y)
    ("Z", "Y"): np.array([[1.0, 0, 0], [0, 0, 1], [0, -1, 0]]),   # (x, y, z) -> (x, z, -y)
}
_MAPPING = {("Y", "Y"): "(x, y, z) -> (x, y, z)", ("Z", "Z"): "(x, y, z) -> (x, y, z)",
            ("Y", "Z"): "(x, y, z) -> (x, -z, y)", ("Z", "Y"): "(x, y, z) -> (x, z, -y)"}


def axis_conversion(source_up: str, up: str) -> np.ndarray:
    """The proper rotation taking ``source_up``-up coordinates to ``up``-up coordinates.

    Parameters
    ----------
    source_up, up : {"Y", "Z"}

    Returns
    -------
    (3, 3) float64
        ``R`` with ``new = R @ old`` (det 1; Y-up to Z-up keeps x and sends +y to +z, so a
        glTF-style front ``+z`` becomes Blender's front ``-y``).
    """
    try:
        return _ROT[(source_up, up)].copy()
    except KeyError:
        raise ValueError(f"up axes must be 'Y' or 'Z', got {source_up!r} and {up!r}") from None


def convert_points(points: np.ndarray, scale: float = 1.0, source_up: str = "Y",
                   up: str = "Y") -> np.ndarray:
    """Rotate ``source_up``-up coordinates to ``up``-up, then multiply by ``scale``.

    Parameters
    ----------
    points : (n, 3) float
    scale : float
    source_up, up : {"Y", "Z"}

    Returns
    -------
    (n, 3) float64
        A new array; bit-identical to ``points`` when ``scale == 1`` and the axes agree.
    """
    p = np.array(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"points must have shape (n, 3), got {p.shape}")
    if source_up != up:
        p = p @ axis_conversion(source_up, up).T
    if scale != 1.0:
        p = p * scale
    return p + 0.0   # no negative zeros in the files


def coordinate_record(scale: float, source_up: str, up: str, meters_per_unit: float) -> dict:
    """What the exporter did to the coordinates, for ``customLayerData`` and the docs."""
    return {
        "coordinates": "mesh" if (scale == 1.0 and source_up == up) else "converted",
        "scale": float(scale),
        "source_up_axis": source_up,
        "up_axis": up,
        "axis_mapping": _MAPPING[(source_up, up)],
        "meters_per_unit": float(meters_per_unit),
    }


def source_up_axis(result, value: str, who: str) -> str:
    """The source up axis an exporter converts from: ``value``, or for ``"auto"`` the one the
    run's ``head`` stage found (``result.info["head"]["up_axis"]``).

    Parameters
    ----------
    result : skelframe.pipeline.RunResult
    value : {"Y", "Z", "auto"}
    who : str
        The exporter, for the error message (``"export.usd"``).

    Returns
    -------
    {"Y", "Z"}

    Raises
    ------
    SkelframeError
        ``"auto"`` on a result whose run did not find the up axis (one built by hand).
    """
    if value != "auto":
        return value
    axis = (result.info.get("head") or {}).get("up_axis")
    if axis not in AXES:
        from skelframe.errors import SkelframeError

        raise SkelframeError(f"{who}.source_up_axis = \"auto\" needs the up axis the run's head stage "
                             f"finds (result.info[\"head\"]), and this result has none; give 'Y' or 'Z'")
    return axis
