"""Example meshes for the contract checks of :mod:`skelframe.testing` (private).

The shipped fox (``examples/fox/fox.ply``) exists only in a source checkout; an installed
wheel has no ``examples/``, so the checks fall back on synthetic creatures drawn here as
implicit surfaces (a union of capsules and ellipsoids, meshed by marching cubes). The
shapes are deterministic: no random jitter, so two processes check on the same mesh.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["FOX_PATH", "FOX_HEAD", "fox_path", "implicit_surface", "capsule", "ellipsoid",
           "octopus", "quadruped"]

#: where the fox sits in a source checkout, relative to this package
FOX_PATH = Path(__file__).resolve().parents[1] / "examples" / "fox" / "fox.ply"
#: the fox's head vertex (its muzzle), as in the README's examples
FOX_HEAD = 148


def fox_path() -> Path | None:
    """The shipped fox mesh, or ``None`` when skelframe runs from an installed wheel."""
    return FOX_PATH if FOX_PATH.is_file() else None


def implicit_surface(sdf, lo, hi, res: int = 64) -> tuple[np.ndarray, np.ndarray]:
    """Closed surface of ``sdf < 0`` by marching cubes on a ``res``-cube grid over [lo, hi].

    Parameters
    ----------
    sdf : callable
        ``(..., 3) float -> (...) float``, negative inside.
    lo, hi : (3,) float
        Corners of the sampled box; the surface must lie strictly inside it.
    res : int
        Samples per axis.

    Returns
    -------
    vertices : (n, 3) float64
    faces : (m, 3) int64
        Outward-facing triangles.
    """
    from skimage.measure import marching_cubes

    axes = [np.linspace(lo[i], hi[i], res) for i in range(3)]
    X, Y, Z = np.meshgrid(*axes, indexing="ij")
    vol = sdf(np.stack([X, Y, Z], axis=-1))
    # a level no sample equals keeps marching cubes' output manifold
    spacing = tuple((hi[i] - lo[i]) / (res - 1) for i in range(3))
    verts, faces, _, _ = marching_cubes(vol, level=1e-7, spacing=spacing)
    return verts + np.asarray(lo, float), faces[:, ::-1].astype(np.int64)


def capsule(p: np.ndarray, a: np.ndarray, b: np.ndarray, r: float) -> np.ndarray:
    """Signed distance of points ``p (..., 3)`` to the capsule of radius ``r`` around segment ab."""
    ab = b - a
    t = np.clip(((p - a) @ ab) / (ab @ ab), 0, 1)
    return np.linalg.norm(p - (a + t[..., None] * ab), axis=-1) - r


def ellipsoid(p: np.ndarray, centre: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """Approximate signed distance of ``p (..., 3)`` to an axis-aligned ellipsoid (exact sign)."""
    q = (p - centre) / radii
    return (np.linalg.norm(q, axis=-1) - 1) * float(np.min(radii))


def octopus(arms: int = 8, res: int = 72) -> tuple[np.ndarray, np.ndarray, int]:
    """A body with a head on top and ``arms`` tentacles spread evenly around it.

    Returns
    -------
    vertices : (n, 3) float64
    faces : (m, 3) int64
    head : int
        The top vertex.
    """
    def sdf(p):
        d = np.linalg.norm(p - np.array([0, 0, 0.35]), axis=-1) - 0.45      # head/mantle
        d = np.minimum(d, np.linalg.norm(p, axis=-1) - 0.5)                 # body
        for k in range(arms):
            a = 2 * np.pi * k / arms + 0.1
            tip = np.array([1.6 * np.cos(a), 1.6 * np.sin(a), -0.7])
            root = np.array([0.3 * np.cos(a), 0.3 * np.sin(a), -0.25])
            d = np.minimum(d, capsule(p, root, tip, 0.13))
        return d

    v, f = implicit_surface(sdf, (-1.9, -1.9, -1.0), (1.9, 1.9, 1.0), res)
    return v, f, int(np.argmax(v[:, 2]))


def quadruped(res: int = 56) -> tuple[np.ndarray, np.ndarray, int]:
    """A four-legged animal standing on the xy plane, facing +x: the fox's stand-in.

    An ellipsoid body, a neck rising to a round head, four legs, and a tail that leaves
    the rump well behind the hind legs (a tail branching where the legs do would read as
    a third like limb, a radial symmetry). Up is +z.

    Returns
    -------
    vertices : (n, 3) float64
    faces : (m, 3) int64
    head : int
        The tip of the muzzle (largest x).
    """
    half = 1.2                                   # half length of the body

    def sdf(p):
        d = ellipsoid(p, np.zeros(3), np.array([half, 0.32, 0.32]))
        d = np.minimum(d, capsule(p, np.array([half - 0.3, 0, 0.1]), np.array([half + 0.2, 0, 0.6]), 0.13))
        d = np.minimum(d, np.linalg.norm(p - np.array([half + 0.3, 0, 0.7]), axis=-1) - 0.2)
        d = np.minimum(d, capsule(p, np.array([-half + 0.2, 0, 0]), np.array([-half - 0.6, 0, 0.35]), 0.07))
        for x in (-0.5, 0.7):                    # hind legs, front legs
            for side in (-1, 1):
                hip = np.array([x, 0.15 * side, -0.1])
                foot = np.array([x, 0.22 * side, -1.0])
                d = np.minimum(d, capsule(p, hip, foot, 0.09))
        return d

    v, f = implicit_surface(sdf, (-half - 0.8, -0.5, -1.2), (half + 0.6, 0.5, 1.0), res)
    return v, f, int(np.argmax(v[:, 0]))


def biped(res: int = 64) -> tuple[np.ndarray, np.ndarray, int]:
    """A figure standing on the xy plane in a T-pose, up +z, facing -y: a biped stand-in.

    A trunk, a neck and a round head on top, two arms spread level with the shoulders and
    two legs down to the floor, each leg about twice the trunk's length (as a human's).

    Returns
    -------
    vertices : (n, 3) float64
    faces : (m, 3) int64
    head : int
        The top of the head (largest z).
    """
    def sdf(p):
        d = capsule(p, np.array([0.0, 0, 1.0]), np.array([0.0, 0, 1.5]), 0.2)              # trunk
        d = np.minimum(d, capsule(p, np.array([0.0, 0, 1.5]), np.array([0.0, 0, 1.75]), 0.07))  # neck
        d = np.minimum(d, np.linalg.norm(p - np.array([0.0, 0, 1.85]), axis=-1) - 0.13)   # head
        for side in (-1, 1):
            d = np.minimum(d, capsule(p, np.array([0.15 * side, 0, 1.55]),
                                      np.array([0.85 * side, 0, 1.55]), 0.06))             # arm
            d = np.minimum(d, capsule(p, np.array([0.1 * side, 0, 1.0]),
                                      np.array([0.14 * side, 0, 0.06]), 0.08))             # leg
        return d

    v, f = implicit_surface(sdf, (-1.0, -0.3, -0.05), (1.0, 0.3, 2.05), res)
    return v, f, int(np.argmax(v[:, 2]))

