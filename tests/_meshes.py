"""Synthetic closed meshes with known topology, for tests."""
from __future__ import annotations

import numpy as np

# the synthetic creatures of the contract checks (skelframe.testing) live in the package
from skelframe._examples import capsule as _capsule, implicit_surface, octopus  # noqa: F401


def voxel_surface(solid: np.ndarray, seed: int = 0, jitter: float = 0.05):
    """Boundary of a union of unit voxels, triangulated, vertices jittered.

    Parameters
    ----------
    solid : (X, Y, Z) bool
        Occupied voxels. Avoid voxels that touch only along an edge or a corner, whose
        boundary would not be a manifold.
    seed : int
        Seed of the jitter (keeps the function generic: no two vertices at one height).
    jitter : float
        Amplitude of the random displacement, in voxel units.

    Returns
    -------
    vertices : (n, 3) float64
    faces : (m, 3) int64
        Outward-facing triangles.
    """
    solid = np.pad(np.asarray(solid, dtype=bool), 1)
    quads = []
    # for each axis, faces between an occupied and an empty voxel
    for axis in range(3):
        a = solid
        b = np.roll(solid, -1, axis=axis)
        for sign, mask in ((+1, a & ~b), (-1, ~a & b)):
            for idx in np.argwhere(mask):
                p = idx.astype(float) + 0.5
                p[axis] += 0.5
                u, v = [(axis + 1) % 3, (axis + 2) % 3]
                corners = []
                for du, dv in ((-0.5, -0.5), (0.5, -0.5), (0.5, 0.5), (-0.5, 0.5)):
                    q = p.copy()
                    q[u] += du
                    q[v] += dv
                    corners.append(q)
                if sign < 0:
                    corners = corners[::-1]
                quads.append(corners)
    pts = np.array(quads).reshape(-1, 3)
    keys, inv = np.unique(np.round(pts * 2).astype(np.int64), axis=0, return_inverse=True)
    inv = inv.reshape(-1, 4)
    faces = np.concatenate([inv[:, [0, 1, 2]], inv[:, [0, 2, 3]]])
    verts = keys / 2.0
    rng = np.random.default_rng(seed)
    verts = verts + rng.uniform(-jitter, jitter, verts.shape)
    return verts, faces.astype(np.int64)


def plate_with_holes(holes: int, seed: int = 0):
    """A closed plate of genus ``holes`` (a row of square holes through a slab)."""
    X = 4 * holes + 1
    solid = np.ones((X, 5, 2), dtype=bool)
    for h in range(holes):
        solid[4 * h + 2: 4 * h + 4, 2:3, :] = False
    return voxel_surface(solid, seed=seed)


def torus(R: float = 2.0, r: float = 0.7, nu: int = 40, nv: int = 20):
    """A parametric torus around the z axis: vertices (nu*nv, 3), faces (2*nu*nv, 3)."""
    u = np.linspace(0, 2 * np.pi, nu, endpoint=False)
    v = np.linspace(0, 2 * np.pi, nv, endpoint=False)
    U, V = np.meshgrid(u, v, indexing="ij")
    X = np.stack([(R + r * np.cos(V)) * np.cos(U), (R + r * np.cos(V)) * np.sin(U), r * np.sin(V)], -1)
    i, j = np.meshgrid(np.arange(nu), np.arange(nv), indexing="ij")
    a = (i * nv + j).ravel()
    b = (((i + 1) % nu) * nv + j).ravel()
    c = (((i + 1) % nu) * nv + (j + 1) % nv).ravel()
    d = (i * nv + (j + 1) % nv).ravel()
    faces = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    return X.reshape(-1, 3), faces.astype(np.int64)


def level_set_components(faces: np.ndarray, values: np.ndarray, t: float) -> int:
    """Brute force: number of connected components of the level set ``values == t``.

    ``t`` must differ from every vertex value. Elements are the crossed edges; two are
    joined when one triangle crosses both.
    """
    import scipy.sparse as sp
    from scipy.sparse.csgraph import connected_components

    above = values > t
    ids = {}
    pairs = []
    for tri in faces:
        crossed = []
        for p, q in ((tri[0], tri[1]), (tri[1], tri[2]), (tri[2], tri[0])):
            if above[p] != above[q]:
                key = (min(p, q), max(p, q))
                crossed.append(ids.setdefault(key, len(ids)))
        if len(crossed) == 2:
            pairs.append(crossed)
    if not ids:
        return 0
    pairs = np.array(pairs).reshape(-1, 2)
    g = sp.coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(len(ids),) * 2)
    return int(connected_components(g, directed=False)[0])


def knock_kneed(res: int = 72):
    """A trunk on two legs whose knees touch: a closed surface of genus 1 (the gap between
    the thighs is a hole). Returns vertices, faces and the top vertex (the head)."""
    def sdf(p):
        d = _capsule(p, np.array([0, 0, 0.2]), np.array([0, 0, 1.3]), 0.35)      # trunk + head
        for s in (-1, 1):
            hip, knee, foot = np.array([0.3 * s, 0, 0.1]), np.array([0.06 * s, 0, -0.9]), np.array([0.45 * s, 0, -1.9])
            d = np.minimum(d, _capsule(p, hip, knee, 0.13))
            d = np.minimum(d, _capsule(p, knee, foot, 0.12))
        return d

    v, f = implicit_surface(sdf, (-1.0, -0.6, -2.2), (1.0, 0.6, 1.8), res)
    return v, f, int(np.argmax(v[:, 2]))
