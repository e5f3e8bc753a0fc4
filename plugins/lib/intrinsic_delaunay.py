"""Intrinsic Delaunay cotangent Laplacian in numpy (what ``robust-laplacian`` computes).

Not a stage: an array function for :mod:`skelframe_plugins.lib.laplacian`.

Why
---
The cotangent Laplacian of a mesh has negative edge weights across edges opposite obtuse
angles, and then the discrete maximum principle fails (spurious extrema of harmonic
fields). Sharp & Crane ("A Laplacian for Nonmanifold Triangle Meshes", SGP 2020) take
instead the cotangent Laplacian of the *intrinsic Delaunay triangulation*: the same
surface metric (edge lengths), re-triangulated by edge flips until no edge weight is
negative. ``robust_laplacian.mesh_laplacian`` does it in C++ with geometry-central's
general (non-manifold) mesh, one flip at a time from a queue, and was the biggest single
cost of the pipeline (0.32 s on the 97k-face horse, ~7 s at 1M faces). Only a few percent
of the edges are not Delaunay (3189 of 145k on the horse), so here everything is a
vectorised array operation, the flips included, done in rounds: about 0.03 s on the horse
and 0.5 s at 1M faces. (A lean Python loop over the same arrays, flipping in the
reference's queue order, took 0.1 s and 2.2 s for the flips alone, against 0.003 s and
0.14 s in rounds.)

Method (geometry-central's ``buildTuftedLaplacian``, step by step)
------------------------------------------------------------------
1. Edge lengths of the mesh, then *intrinsic mollification*: with
   ``eps = mollify_factor * mean edge length``, every edge length grows by the smallest
   ``delta >= 0`` for which every triangle inequality holds with margin ``eps``:
   ``delta = max(0, max over faces and corners of (l_c - l_a - l_b) + eps)``. Every
   triangle is then non-degenerate and every cotangent finite.
2. The *tufted cover*: every face is doubled, a front copy and a back copy of opposite
   orientation, glued along each edge. For an edge-manifold mesh this is the orientation
   double cover, in which a boundary edge becomes an interior edge between a face and its
   own back copy, and the reference returns half the Laplacian of the cover. A closed,
   consistently oriented mesh gives two disjoint identical sheets: we process one, at full
   weight. Otherwise (boundary, or faces of inconsistent orientation) we build the cover
   explicitly, because that is what makes the result agree with the reference there: a
   boundary edge opposite an obtuse angle has the weight ``cot(angle) < 0`` in the cover
   and *is flipped*, which joins the opposite vertex to itself across the boundary. (An
   open mesh thus costs about twice a closed one.)
3. Halfedge arrays: origin vertex, ``next`` and ``twin`` of every halfedge, length of its
   edge. A flip only relinks ``next`` pointers and moves the origins of the two halfedges
   of the flipped edge, so ``twin`` never changes and an edge is the same pair of
   halfedges from start to end. Edges are not keyed by their vertex pair after the initial
   pairing, since flips can join two vertices by several edges (and a vertex to itself).
4. Flip to Delaunay: an edge is flipped when its weight ``(cot a + cot b) / 2`` is below
   ``-1e-6`` (the reference's tolerance). The new diagonal's length comes from laying the
   two triangles out in the plane. A flip changes the weights of the four outer edges of
   its quad, which are checked again. Each round flips at once a set of bad edges no two
   of which share a face (each face goes to the lowest-numbered bad edge on it), which is
   deterministic, and few rounds are needed (5 on the horse, 13 at 1M faces).
5. Assembly: ``L[i, j] = -(sum of the weights of the edges joining i and j)``,
   ``L[i, i] = -sum_j L[i, j]``; a vertex of no face gets ``L[i, i] = 1`` like in the
   reference.

Agreement with the reference is to rounding (``max |L - L_ref| / max |L_ref|`` of 1e-15
to 5e-13 on the dev meshes): the same formulas, in the same operation order where it is
cheap to keep. Only the order of the flips differs, which can matter only for edges
within the tolerance of co-circular, where either choice gives (nearly) the same matrix.

Fallback
--------
:func:`intrinsic_delaunay_laplacian` returns ``None`` when it does not reproduce the
reference: an edge shared by more than two faces (the reference then glues the faces
around the edge in angular order, not implemented here), a face repeating a vertex, or no
face at all. The caller then uses ``robust_laplacian``.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp

__all__ = ["DELAUNAY_EPS", "FlipLimitError", "intrinsic_delaunay_laplacian"]

#: An edge is flipped when its cotangent weight is below ``-DELAUNAY_EPS``: the value of
#: geometry-central's ``flipToDelaunay``, so that nearly co-circular quads (weights within
#: rounding of zero) are left alone exactly as the reference leaves them.
DELAUNAY_EPS = 1e-6
#: bits of an int64 key that packed sorts may use; above that (meshes of ~0.75M vertices and
#: more) an argsort takes over. A module constant so tests can force the fallback.
_PACK_BITS = 62


class FlipLimitError(RuntimeError):
    """The flips did not terminate within their cap (a numerical pathology; never seen)."""


def intrinsic_delaunay_laplacian(vertices: np.ndarray, faces: np.ndarray,
                                 mollify_factor: float = 1e-5) -> sp.csr_matrix | None:
    """Cotangent stiffness matrix of the intrinsic Delaunay triangulation of a mesh.

    The same matrix, to rounding, as ``robust_laplacian.mesh_laplacian(vertices, faces,
    mollify_factor)[0]`` on any edge-manifold mesh, open or closed, whatever the
    orientation of its faces. Deterministic: the same input gives the same bits.

    Parameters
    ----------
    vertices : (n, 3) float64
    faces : (m, 3) int64
        Triangles, indices into ``vertices``.
    mollify_factor : float
        Intrinsic mollification, relative to the mean edge length. ``<= 0`` disables it;
        a degenerate triangle then gives non-finite weights, as in the reference.

    Returns
    -------
    L : (n, n) scipy.sparse.csr_matrix float64, or None
        Symmetric positive semi-definite, rows summing to zero (to rounding), sorted
        indices; no off-diagonal entry above ``DELAUNAY_EPS`` (the flip tolerance). A
        vertex of no face has 1 on the diagonal and nothing else, as in the reference.
        ``None`` when the mesh has an edge with more than two faces, a face repeating a
        vertex, or no face: compute it with ``robust_laplacian`` then.

    Raises
    ------
    ValueError
        Arrays of the wrong shape, face indices out of range.
    FlipLimitError
        The flips did not terminate within their cap (not expected to happen).
    """
    V = np.asarray(vertices, dtype=np.float64)
    F = np.asarray(faces)
    if V.ndim != 2 or V.shape[1] != 3:
        raise ValueError(f"vertices must have shape (n, 3), got {V.shape}")
    if F.ndim != 2 or F.shape[1] != 3:
        raise ValueError(f"faces must have shape (m, 3), got {F.shape}")
    if F.dtype.kind not in "iu":
        raise ValueError(f"faces must be integers, got {F.dtype}")
    F = F.astype(np.int64, copy=False)
    n, m = len(V), len(F)
    if m == 0:
        return None
    if F.min() < 0 or F.max() >= n:
        raise ValueError("face indices out of range")
    if np.any((F[:, 0] == F[:, 1]) | (F[:, 1] == F[:, 2]) | (F[:, 2] == F[:, 0])):
        return None

    # (3, m), corner-major (see _pair_halfedges); always a copy, as the flips rewrite it
    FT = np.array(F.T, dtype=np.int64, order="C")
    pairing = _pair_halfedges(FT, n)
    if pairing is None:
        return None
    p1, p2, pkey, same_dir, bnd, bkey = pairing

    length = _halfedge_lengths(V, FT)
    if mollify_factor > 0:
        # mean over the edges of the mesh: an interior edge has two halfedges
        mean = (length.sum() + length.ravel()[bnd].sum()) / (2 * (len(p1) + len(bnd)))
        length += _mollify_delta(length, mollify_factor * mean)

    single_sheet = len(bnd) == 0 and not same_dir.any()
    if not single_sheet:
        FT, length, p1, p2, pkey = _tufted_cover(FT, length, p1, p2, pkey, same_dir, bnd, bkey)
    org = FT.ravel()
    M = FT.shape[1]                          # faces (of the cover)
    H = 3 * M
    nxt = np.concatenate([np.arange(M, H, dtype=np.int64), np.arange(M, dtype=np.int64)])
    face = np.tile(np.arange(M, dtype=np.int64), 3)
    twin = np.empty(H, dtype=np.int64)
    twin[p1] = p2
    twin[p2] = p1
    hcot = np.empty(H)
    _half_cotans(length[0], length[1], length[2], out=hcot.reshape(3, M))
    length = length.ravel()
    state = np.zeros(H, dtype=np.int8)
    w = hcot[p1] + hcot[p2]                  # weight of every edge
    nflips, _rounds = _flip_to_delaunay(org, nxt, face, twin, length, hcot, state, w, p1)
    del nxt, face, twin, length
    key, w = _final_edges(n, org, hcot, state if nflips else None, w, p1, p2, pkey,
                          1.0 if single_sheet else 0.5)
    del FT, org, hcot, state, p1, p2, pkey   # lower the peak memory of the assembly
    return _assemble(n, key, w)


# ------------------------------------------------------------------------------------
# connectivity
#
# Halfedge ``k * m + f`` runs from corner ``k`` to corner ``k + 1`` (mod 3) of face ``f``
# (m faces). This corner-major order keeps every per-face computation on contiguous
# arrays; the flips then follow explicit ``next`` pointers, not this numbering.


def _pair_halfedges(FT: np.ndarray, n: int):
    """The two halfedges of every edge.

    Parameters
    ----------
    FT : (3, m) int64
        The faces, transposed: ``FT[k]`` is corner ``k`` of every face.
    n : int
        Number of vertices.

    Returns
    -------
    None if an edge has more than two faces, else a tuple
    p1, p2 : (n_pairs,) int64
        The halfedges of every interior edge, in sorted vertex-pair order.
    pkey : (n_pairs,) int64
        ``min(i, j) * n + max(i, j)`` for the vertices ``i, j`` of each interior edge.
    same_dir : (n_pairs,) bool
        The two faces run the edge in the same direction (inconsistent orientation).
    bnd : (n_boundary,) int64
        The halfedge of every boundary edge.
    bkey : (n_boundary,) int64
        Vertex-pair key of every boundary edge.
    """
    H = FT.size
    org = FT.ravel()
    dst = np.concatenate([FT[1], FT[2], FT[0]])
    backward = org > dst                      # the halfedge runs from max to min
    key = np.minimum(org, dst)
    key *= n
    np.maximum(org, dst, out=dst)
    key += dst
    del dst
    # one sort of (key, direction, halfedge) packed in an int64 when it fits: several
    # times faster than an argsort, and it orders each edge's pair forward-first
    shift = int(H).bit_length()
    if shift < _PACK_BITS and n * n < (1 << (_PACK_BITS - shift)):
        key <<= 1
        key |= backward
        key <<= shift
        key |= np.arange(H, dtype=np.int64)
        key.sort()
        hs = key & ((1 << shift) - 1)
        key >>= shift
        sdir = (key & 1).astype(bool)
        key >>= 1
        skey = key
    else:
        hs = np.lexsort((backward, key))       # stable: ties stay in halfedge order
        skey, sdir = key[hs], backward[hs]
    del backward

    # fast path, a closed consistently oriented mesh: the sorted halfedges come in pairs
    # (forward, backward) of one edge
    if H % 2 == 0:
        a, b = skey[0::2], skey[1::2]
        if (np.array_equal(a, b) and not np.any(a[1:] == b[:-1])
                and not sdir[0::2].any() and sdir[1::2].all()):
            empty = np.empty(0, dtype=np.int64)
            return hs[0::2], hs[1::2], a, np.zeros(len(a), dtype=bool), empty, empty

    new = np.empty(H, dtype=bool)
    new[0] = True
    np.not_equal(skey[1:], skey[:-1], out=new[1:])
    starts = np.flatnonzero(new)
    counts = np.diff(np.append(starts, H))
    if counts.max() > 2:
        return None
    two = starts[counts == 2]
    one = starts[counts == 1]
    return (hs[two], hs[two + 1], skey[two], sdir[two] == sdir[two + 1], hs[one], skey[one])


def _tufted_cover(FT, length, p1, p2, pkey, same_dir, bnd, bkey):
    """Faces and edges of the tufted cover (orientation double cover) of the mesh.

    Face ``f`` is the front copy of input face ``f``; face ``f + m``, with corners
    ``(a, c, b)`` for a front ``(a, b, c)``, its back copy, whose halfedge from corner
    ``2 - k`` runs along front halfedge ``k`` the other way. An interior edge glues front
    to front and back to back (front to back when its two faces disagree on its
    direction, which orients the cover consistently); a boundary edge glues a face to its
    own back copy.

    Parameters
    ----------
    FT : (3, m) int64
    length : (3, m) float64
        Length of the edge of every halfedge.
    p1, p2, pkey, same_dir, bnd, bkey
        As returned by :func:`_pair_halfedges` (halfedges numbered ``k * m + f``).

    Returns
    -------
    FT : (3, 2 m) int64
        Corners of the cover's faces.
    length : (3, 2 m) float64
    p1, p2 : (n_cover_edges,) int64
        The two halfedges of every edge of the cover (numbered ``k * 2 m + f``).
    pkey : (n_cover_edges,) int64
        Vertex-pair key of every cover edge.
    """
    m = FT.shape[1]

    def front(h):                            # input halfedge -> its front copy
        return h + (h // m) * m

    def back(h):                             # input halfedge -> its back copy
        k = h // m
        return (2 - k) * 2 * m + (h - k * m) + m

    cover = np.concatenate([FT, FT[[0, 2, 1]]], axis=1)
    clength = np.concatenate([length, length[::-1]], axis=1)
    q2 = np.where(same_dir, back(p2), front(p2))
    r2 = np.where(same_dir, front(p2), back(p2))
    c1 = np.concatenate([front(p1), back(p1), front(bnd)])
    c2 = np.concatenate([q2, r2, back(bnd)])
    ckey = np.concatenate([pkey, pkey, bkey])
    return cover, clength, c1, c2, ckey


# ------------------------------------------------------------------------------------
# geometry


def _halfedge_lengths(V: np.ndarray, FT: np.ndarray) -> np.ndarray:
    """Length of every halfedge.

    Parameters
    ----------
    V : (n, 3) float64
    FT : (3, m) int64

    Returns
    -------
    (3, m) float64
        Row ``k``: length of the side from corner ``k`` to ``k + 1`` of every face,
        ``sqrt(dx*dx + dy*dy + dz*dz)`` as geometry-central computes it (the two
        halfedges of an edge get the same bits: their differences are opposite).
    """
    VT = np.ascontiguousarray(V.T)
    out = np.empty(FT.shape)
    for c in range(3):
        x = VT[c].take(FT)                   # (3, m): coordinate c at the corners
        d = x[[1, 2, 0]]
        d -= x
        d *= d
        if c == 0:
            out[:] = d
        else:
            out += d
    return np.sqrt(out, out=out)


def _mollify_delta(length: np.ndarray, eps: float) -> float:
    """geometry-central ``mollifyIntrinsicAbsolute``: the offset added to every length.

    Parameters
    ----------
    length : (3, m) float64
        Lengths of the three sides of every face.
    eps : float
        Margin wanted in every triangle inequality.

    Returns
    -------
    delta : float
        ``max(0, max over faces and corners of (l_c - l_a - l_b) + eps)``.
    """
    l0, l1, l2 = length
    # the reference's operation order, (l_c - l_a - l_b) + eps
    worst = max(float((l2 - l0 - l1).max()), float((l0 - l1 - l2).max()),
                float((l1 - l2 - l0).max()))
    return max(0.0, worst + eps)


def _half_cotans(l0: np.ndarray, l1: np.ndarray, l2: np.ndarray,
                 out: np.ndarray | None = None) -> np.ndarray:
    """Half the cotangent of the angle opposite each side of each triangle.

    Parameters
    ----------
    l0, l1, l2 : (k,) float64
        Side lengths; side ``j`` runs from corner ``j`` to corner ``j + 1``.
    out : (3, k) float64, optional
        Where to write the result.

    Returns
    -------
    (3, k) float64
        Row ``j``: ``cot(angle opposite side j) / 2``, by the law of cosines over
        Heron's area: the reference's formula, operation for operation.
    """
    s = (l0 + l1 + l2) / 2.0
    area4 = s * (s - l0)
    area4 *= s - l1
    area4 *= s - l2
    np.maximum(area4, 0.0, out=area4)
    np.sqrt(area4, out=area4)
    area4 *= 4.0
    q0, q1, q2 = l0 * l0, l1 * l1, l2 * l2
    if out is None:
        out = np.empty((3, len(l0)))
    for j, (qa, qb, qc) in enumerate(((q0, q1, q2), (q1, q2, q0), (q2, q0, q1))):
        col = out[j]
        np.subtract(qb, qa, out=col)         # = -qa + qb, exactly
        col += qc
        col /= area4
        col /= 2.0
    return out


def _flipped_length(l_uv, l_vw, l_wu, l_ux, l_xv):
    """Length of the diagonal ``w x`` of the quad made of triangles ``u v w``, ``v u x``.

    The triangles are laid out in the plane on either side of ``u v``, with ``u`` at the
    origin and ``v`` on the positive x axis.

    Parameters
    ----------
    l_uv, l_vw, l_wu, l_ux, l_xv : (k,) float64
        Side lengths of the two triangles.

    Returns
    -------
    (k,) float64
    """
    def twice_area(a, b, c):                  # Heron, as the reference
        s = (a + b + c) / 2.0
        return 2.0 * np.sqrt(np.maximum(s * (s - a) * (s - b) * (s - c), 0.0))

    # x coordinates of w and x by the law of cosines; their l_uv^2 terms cancel
    dx = ((l_wu * l_wu - l_vw * l_vw) - (l_ux * l_ux - l_xv * l_xv)) / (2.0 * l_uv)
    dy = (twice_area(l_uv, l_vw, l_wu) + twice_area(l_uv, l_xv, l_ux)) / l_uv
    return np.hypot(dx, dy)


# ------------------------------------------------------------------------------------
# flips


def _flip_to_delaunay(org, nxt, face, twin, length, hcot, state, w, p1) -> tuple[int, int]:
    """Flip edges until no cotangent weight is below ``-DELAUNAY_EPS``; in place.

    Parameters
    ----------
    org, nxt, face, twin : (H,) int64
        Origin vertex, next halfedge in the face, face and twin of every halfedge.
    length, hcot : (H,) float64
        Length of the edge of every halfedge, half cotangent of the angle opposite it.
    state : (H,) int8
        Bit 1 set where ``hcot`` changed, bit 2 on both halfedges of a flipped edge.
    w : (E,) float64
        Weight of every edge before the flips.
    p1 : (E,) int64
        One halfedge of every edge.

    Returns
    -------
    flips, rounds : int
        Number of flips done, and of rounds of simultaneous flips.

    Raises
    ------
    FlipLimitError
        More than ``10 E + 1000`` flips (the loop is not terminating).
    """
    n_faces = len(org) // 3
    bad = p1[w < -DELAUNAY_EPS]
    bad = np.sort(np.minimum(bad, twin[bad]))    # an edge is its lower halfedge below
    # scratch per face: (number of candidates - rank) of the best candidate edge on it,
    # zeros (lazily allocated pages) meaning none
    claim = np.zeros(n_faces, dtype=np.int64)
    flips = rounds = 0
    cap = 10 * len(p1) + 1000
    while len(bad):
        rounds += 1
        t = twin[bad]
        fa, fb = face[bad], face[t]
        # both sides in one face: the edge ends at a degree-1 vertex; the reference's
        # flip refuses it too, and does not try it again unless a neighbour flips
        ok = fa != fb
        if not ok.all():
            bad, t, fa, fb = bad[ok], t[ok], fa[ok], fb[ok]
            if not len(bad):
                break
        # a set of bad edges no two of which share a face: every face goes to the first
        # (lowest-numbered) bad edge on it, an edge is flipped when it holds both faces
        rank = len(bad) - np.arange(len(bad), dtype=np.int64)
        np.maximum.at(claim, fa, rank)
        np.maximum.at(claim, fb, rank)
        sel = (claim[fa] == rank) & (claim[fb] == rank)
        claim[fa] = 0
        claim[fb] = 0
        rest = bad[~sel]
        h, t, fa, fb = bad[sel], t[sel], fa[sel], fb[sel]

        # the quad: h = u->v in face (h, a1, a2) = (u, v, w), t = v->u in face
        # (t, b1, b2) = (v, u, x)
        a1 = nxt[h]
        a2 = nxt[a1]
        b1 = nxt[t]
        b2 = nxt[b1]
        l_vw, l_wu, l_ux, l_xv = length[a1], length[a2], length[b1], length[b2]
        lnew = _flipped_length(length[h], l_vw, l_wu, l_ux, l_xv)
        fin = np.isfinite(lnew)
        if not fin.all():
            # a numerically hopeless quad: the reference leaves such an edge alone
            h, t, fa, fb, a1, a2, b1, b2, lnew, l_vw, l_wu, l_ux, l_xv = (
                x[fin] for x in (h, t, fa, fb, a1, a2, b1, b2, lnew, l_vw, l_wu, l_ux, l_xv))
        # new faces (h, b2, a1) = (w->x, x->v, v->w) and (t, a2, b1) = (x->w, w->u, u->x)
        org[h] = org[a2]
        org[t] = org[b2]
        nxt[h], nxt[b2], nxt[a1] = b2, a1, h
        nxt[t], nxt[a2], nxt[b1] = a2, b1, t
        face[b2] = fa
        face[a2] = fb
        length[h] = lnew
        length[t] = lnew
        state[h] = 3
        state[t] = 3
        for x in (a1, a2, b1, b2):
            state[x] |= 1
        c0, c1, c2 = _half_cotans(np.concatenate([lnew, lnew]), np.concatenate([l_xv, l_wu]),
                                  np.concatenate([l_vw, l_ux]))
        hcot[np.concatenate([h, t])] = c0
        hcot[np.concatenate([b2, a2])] = c1
        hcot[np.concatenate([a1, b1])] = c2
        flips += len(h)
        if flips > cap:
            raise FlipLimitError(f"intrinsic Delaunay flips did not terminate ({flips} flips "
                                 f"on {len(p1)} edges)")

        # check again: the outer edges of the flipped quads, and the bad edges left over
        # (one halfedge per edge: the lower-numbered one)
        cand = np.concatenate([a1, a2, b1, b2])
        cand = np.concatenate([rest, np.minimum(cand, twin[cand])])
        if not len(cand):
            break
        cand.sort()
        keep = np.empty(len(cand), dtype=bool)
        keep[0] = True
        np.not_equal(cand[1:], cand[:-1], out=keep[1:])
        cand = cand[keep]
        bad = cand[hcot[cand] + hcot[twin[cand]] < -DELAUNAY_EPS]
    return flips, rounds


# ------------------------------------------------------------------------------------
# assembly


def _final_edges(n, org, hcot, state, w, p1, p2, pkey, scale):
    """Vertex pairs and weights of the edges of the intrinsic triangulation.

    Parameters
    ----------
    n : int
        Number of vertices.
    org : (H,) int64
    hcot : (H,) float64
    state : (H,) int8 or None
        As left by :func:`_flip_to_delaunay` (None: no flip at all).
    w : (E,) float64
        Weight of every edge before the flips (overwritten).
    p1, p2 : (E,) int64
        The two halfedges of every edge.
    pkey : (E,) int64
        Vertex-pair key of every edge before the flips, sorted when the mesh was a single
        sheet.
    scale : float
        1 for a single sheet, 1/2 for the tufted cover (two sheets).

    Returns
    -------
    key : (k,) int64
        ``i * n + j`` (``i < j``) for every pair of vertices joined by an edge, sorted.
    w : (k,) float64
        Sum of the weights of the edges joining them.
    """
    key = pkey
    presorted = state is None and scale == 1.0
    if state is not None:
        st = state[p1] | state[p2]
        i = np.flatnonzero(st)               # edges in a flipped quad: new weights
        w[i] = hcot[p1[i]] + hcot[p2[i]]
        i = i[st[i] >= 2]                    # flipped edges: new vertices
        del st
        u, v = org[p1[i]], org[p2[i]]
        key = pkey.copy()
        key[i] = np.minimum(u, v) * n + np.maximum(u, v)
        # a loop (a vertex joined to itself across a flipped boundary edge of the cover)
        # puts w and -w in one diagonal entry: nothing
        loop = i[u == v]
        if len(loop):
            keep = np.ones(len(key), dtype=bool)
            keep[loop] = False
            key, w = key[keep], w[keep]
    if scale != 1.0:
        w *= scale
    if presorted:
        return key, w
    E = len(key)
    shift = int(E).bit_length()
    if shift < _PACK_BITS and n * n < (1 << (_PACK_BITS - shift)):
        # few edges changed: nearly sorted, so gathering through the order is cheap
        key = key << shift
        key |= np.arange(E, dtype=np.int64)
        key.sort()
        w = w[key & ((1 << shift) - 1)]
        key >>= shift
    else:
        order = np.argsort(key, kind="stable")
        key, w = key[order], w[order]
    new = np.empty(E, dtype=bool)
    new[0] = True
    np.not_equal(key[1:], key[:-1], out=new[1:])
    if not new.all():
        # several intrinsic edges join the same two vertices: their weights add up
        starts = np.flatnonzero(new)
        w = np.add.reduceat(w, starts)
        key = key[starts]
    return key, w


def _assemble(n: int, key: np.ndarray, w: np.ndarray) -> sp.csr_matrix:
    """The stiffness matrix from its edges.

    Parameters
    ----------
    n : int
        Number of vertices.
    key : (k,) int64
        ``i * n + j`` (``i < j``) for every pair of joined vertices, sorted, unique.
    w : (k,) float64
        Weight between them.

    Returns
    -------
    L : (n, n) scipy.sparse.csr_matrix float64, canonical (sorted, no duplicates)
    """
    E = len(key)
    lo = key // n
    hi = key - lo * n
    diag = np.bincount(lo, w, n)
    diag += np.bincount(hi, w, n)
    n_up = np.bincount(lo, minlength=n)
    # a vertex of no face gets 1 on the diagonal, as in the reference (which keeps the
    # matrix of a mesh with stray vertices invertible once the boundary rows are fixed)
    diag[(n_up + np.bincount(hi, minlength=n)) == 0] = 1.0
    diag *= 0.5
    # the upper triangle, half the diagonal first in each row; then L = U + U^T (scipy
    # would downcast int64 indices to int32 anyway, so build them so)
    idx = np.int32 if E + n < 2 ** 31 - 1 and n < 2 ** 31 - 1 else np.int64
    indptr = np.zeros(n + 1, dtype=idx)
    np.cumsum(n_up + 1, out=indptr[1:])
    del n_up
    indices = np.empty(E + n, dtype=idx)
    data = np.empty(E + n)
    first = indptr[:-1]
    indices[first] = np.arange(n, dtype=idx)
    data[first] = diag
    del diag
    lo += np.arange(1, E + 1, dtype=np.int64)    # position in the arrays
    indices[lo] = hi
    data[lo] = -w
    del lo, hi
    U = sp.csr_matrix((data, indices, indptr), shape=(n, n))
    U.has_sorted_indices = True
    return (U + U.T).tocsr()
