"""The artifacts that flow between stages: small frozen dataclasses of numpy arrays.

Every stage takes artifacts and returns one, so any stage can be run, tested and compared
on its own. Array shapes are written in the type slot of each docstring (trimesh style).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np

from .errors import MeshError
from .uniq import edge_keys, unique_counts

__all__ = ["Mesh", "Head", "Endpoints", "ScalarField", "ContourGraph", "Skeleton", "Rig"]


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.ascontiguousarray(a)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class Mesh:
    """A triangle mesh in its own coordinates and units.

    Parameters
    ----------
    vertices : (n, 3) float64
        Vertex positions, untouched from the file.
    faces : (m, 3) int64
        Triangles as vertex indices, counter-clockwise seen from outside when the file is.
    path : str, optional
        Where the mesh was read from, for reports.

    Notes
    -----
    Derived connectivity (edges, adjacency, areas) is computed once on first use and cached,
    so several stages share it (``cached_property`` writes to ``__dict__`` even though the
    dataclass is frozen).
    """

    vertices: np.ndarray
    faces: np.ndarray
    path: str | None = None

    def __post_init__(self) -> None:
        v = np.asarray(self.vertices, dtype=np.float64)
        f = np.asarray(self.faces)
        if v.ndim != 2 or v.shape[1] != 3:
            raise MeshError(f"vertices must have shape (n, 3), got {v.shape}")
        if f.size == 0:
            f = f.reshape(0, 3)
        if f.ndim != 2 or f.shape[1] != 3:
            raise MeshError(f"faces must have shape (m, 3), got {f.shape}")
        if not np.issubdtype(f.dtype, np.integer):
            raise MeshError(f"faces must be integers, got {f.dtype}")
        object.__setattr__(self, "vertices", _readonly(v))
        object.__setattr__(self, "faces", _readonly(f.astype(np.int64, copy=False)))

    @property
    def n_vertices(self) -> int:
        return int(self.vertices.shape[0])

    @property
    def n_faces(self) -> int:
        return int(self.faces.shape[0])

    @cached_property
    def edge_counts(self) -> tuple[np.ndarray, np.ndarray]:
        """Every distinct side of the faces and how many faces use it.

        Returns
        -------
        keys : (e,) int64
            ``lo * n + hi`` for the side's vertex ids ``lo <= hi``, increasing (``lo == hi``
            for a face with a repeated vertex).
        counts : (e,) int64
            1 on a boundary, 2 inside a manifold, 3 or more at a non-manifold edge.
        """
        keys, counts = unique_counts(edge_keys(self.faces, max(self.n_vertices, 1)))
        return _readonly(keys), _readonly(counts)

    @cached_property
    def edges(self) -> np.ndarray:
        """(e, 2) int64 unique undirected edges, each sorted (low index first), in order.

        A face with a repeated vertex adds no edge from a vertex to itself.
        """
        keys, _ = self.edge_counts
        n = np.int64(max(self.n_vertices, 1))
        lo = keys // n
        hi = keys - lo * n
        keep = lo != hi
        return _readonly(np.stack([lo[keep], hi[keep]], axis=1))

    @cached_property
    def _symmetric_slots(self):
        """The CSR structure of the edge graph, and which edge fills each of its slots.

        Returns ``(indptr, indices, edge)``: slot ``s`` of the (n, n) symmetric CSR matrix
        holds edge ``edge[s]`` of :attr:`edges`, columns increasing in every row. Row ``r``
        holds first the edges ``(c, r)`` with ``c < r``, then the edges ``(r, c)``: the
        second kind are already in order in :attr:`edges` (sorted by ``(lo, hi)``), the
        first kind need one argsort by ``(hi, lo)``. Any symmetric per-edge matrix is then
        one gather (:meth:`_symmetric`), with no COO->CSR conversion.
        """
        e = self.edges
        n, k = self.n_vertices, len(e)
        lo, hi = e[:, 0], e[:, 1]
        n_up = np.bincount(lo, minlength=n)          # row lo, column hi > lo
        n_low = np.bincount(hi, minlength=n)         # row hi, column lo < hi
        indptr = np.zeros(n + 1, dtype=np.int64)
        np.cumsum(n_up + n_low, out=indptr[1:])
        ar = np.arange(k, dtype=np.int64)
        slot_up = indptr[lo] + n_low[lo] + (ar - (np.cumsum(n_up) - n_up)[lo])
        o = np.argsort(hi * np.int64(max(n, 1)) + lo)  # keys are distinct: any sort is stable
        r = hi[o]
        slot_low = indptr[r] + (ar - (np.cumsum(n_low) - n_low)[r])
        small = np.int32 if 2 * k < 2**31 else np.int64
        indices = np.empty(2 * k, dtype=small)
        indices[slot_up] = hi
        indices[slot_low] = lo[o]
        edge = np.empty(2 * k, dtype=np.int64)
        edge[slot_up] = ar
        edge[slot_low] = o
        return indptr.astype(small), indices, edge

    def _symmetric(self, data: np.ndarray):
        """(n, n) canonical CSR with ``data[k]`` at both ``(i, j)`` and ``(j, i)`` of ``edges[k]``."""
        import scipy.sparse as sp

        indptr, indices, edge = self._symmetric_slots
        A = sp.csr_matrix((np.take(data, edge), indices, indptr), shape=(self.n_vertices,) * 2)
        A.has_sorted_indices = True          # see _symmetric_slots; saves a check of every row
        return A

    @cached_property
    def adjacency(self):
        """(n, n) scipy.sparse.csr_matrix, 1 where two vertices share an edge (no diagonal)."""
        return self._symmetric(np.ones(len(self.edges)))

    @cached_property
    def components(self) -> tuple[int, np.ndarray]:
        """Connected components of the edge graph: ``(count, labels (n,) int64)``.

        Unreferenced vertices are components of their own.
        """
        from scipy.sparse.csgraph import connected_components

        count, labels = connected_components(self.adjacency, directed=False)
        return int(count), _readonly(labels.astype(np.int64))

    @cached_property
    def edge_graph(self):
        """(n, n) scipy.sparse.csr_matrix of Euclidean edge lengths (for Dijkstra), symmetric."""
        e = self.edges
        # np.take(axis=0) gathers rows 2-4x faster than fancy indexing here
        d = np.take(self.vertices, e[:, 0], axis=0)
        d -= np.take(self.vertices, e[:, 1], axis=0)
        w = np.sqrt(np.einsum("ij,ij->i", d, d))
        # a zero-length edge would read as "no edge" in a sparse matrix
        return self._symmetric(np.maximum(w, np.finfo(float).tiny))

    @cached_property
    def face_areas(self) -> np.ndarray:
        """(m,) float64 triangle areas."""
        v = self.vertices
        f = self.faces
        cr = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
        return _readonly(0.5 * np.linalg.norm(cr, axis=1))

    @cached_property
    def bbox(self) -> np.ndarray:
        """(2, 3) float64 lower and upper corners of the bounding box."""
        return _readonly(np.stack([self.vertices.min(axis=0), self.vertices.max(axis=0)]))

    @property
    def scale(self) -> float:
        """Largest side of the bounding box (the unit of the evaluation metrics)."""
        return float(np.max(self.bbox[1] - self.bbox[0]))


@dataclass(frozen=True, eq=False)
class Head:
    """Where a character's head is and which axis of its file is up, as a head finder saw it.

    Parameters
    ----------
    vertex : int
        Vertex id on the head: the one found, or the one given.
    found : bool
        True when the finder chose ``vertex`` (``--head auto``); False when it was given.
    confidence : float
        How sure the finder is of ``vertex``, in [0, 1] (1 for a given head).
    confident : bool
        Whether ``confidence`` reaches the finder's threshold; a pipeline asked to find the
        head stops, with ``reason``, when it does not.
    up_axis : str
        ``"Y"`` or ``"Z"``: the file's up axis, for the exporters' ``source_up_axis = "auto"``.
    method : str
        Name of the finder.
    reason : str
        One sentence: how the head and the up axis were found, or why the finder is unsure.
    info : dict
        Finder-specific evidence (runner-up candidates, up and facing vectors ...),
        JSON-serialisable.
    """

    vertex: int
    found: bool
    confidence: float
    confident: bool
    up_axis: str
    method: str = ""
    reason: str = ""
    info: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.up_axis not in ("Y", "Z"):
            raise ValueError(f"up_axis must be 'Y' or 'Z', got {self.up_axis!r}")
        c = float(self.confidence)
        if not 0.0 <= c <= 1.0:
            raise ValueError(f"confidence must be in [0, 1], got {self.confidence!r}")
        object.__setattr__(self, "vertex", int(self.vertex))
        object.__setattr__(self, "found", bool(self.found))
        object.__setattr__(self, "confidence", c)
        object.__setattr__(self, "confident", bool(self.confident))

    def record(self) -> dict:
        """JSON-ready: what ``skeleton.json`` keeps under ``head``."""
        return {"method": self.method, "vertex": self.vertex, "found": self.found,
                "confidence": round(self.confidence, 6), "confident": self.confident,
                "up_axis": self.up_axis, "reason": self.reason, **self.info}


@dataclass(frozen=True, eq=False)
class Endpoints:
    """The Dirichlet constraints: the head and the extremities of the skeleton.

    Parameters
    ----------
    head : int
        Vertex id on the head (the "sommet de départ"); its value is 0.
    vertices : (k,) int64
        Extremity vertex ids (the head excluded), in a stable order.
    values : (k,) float64
        Dirichlet value at each extremity (surface distance from the head by default).
    method : str
        Name of the detector that produced them.
    info : dict
        Detector-specific evidence (persistence, clusters merged, ...), JSON-serialisable.
    """

    head: int
    vertices: np.ndarray
    values: np.ndarray
    method: str = ""
    info: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        v = np.asarray(self.vertices, dtype=np.int64).reshape(-1)
        x = np.asarray(self.values, dtype=np.float64).reshape(-1)
        if v.shape != x.shape:
            raise ValueError(f"vertices {v.shape} and values {x.shape} must have the same shape")
        object.__setattr__(self, "head", int(self.head))
        object.__setattr__(self, "vertices", _readonly(v))
        object.__setattr__(self, "values", _readonly(x))

    @property
    def all_vertices(self) -> np.ndarray:
        """(k + 1,) int64: the head first, then the extremities."""
        return np.concatenate([[self.head], self.vertices]).astype(np.int64)

    @property
    def all_values(self) -> np.ndarray:
        """(k + 1,) float64: 0 for the head, then the extremity values."""
        return np.concatenate([[0.0], self.values])


@dataclass(frozen=True, eq=False)
class ScalarField:
    """A scalar function on the vertices, and what made it.

    Parameters
    ----------
    values : (n,) float64
        One value per vertex.
    name : str
        Stage that computed it (``harmonic``, ``geodesic`` ...).
    params : dict
        That stage's parameters, as ``get_params()`` returns them.
    info : dict
        Evidence worth reporting (solver used, extrema repaired, residual ...).
    rank : (n,) int64, optional
        The order of the vertices, a permutation of ``0 .. n-1`` along which ``values`` do
        not decrease: a stage that orders vertices symbolically (where two values are too
        close for floating point to tell apart) gives it. Default: ``(value, vertex id)``.

    Every topological decision (extrema, the contour graph) compares :attr:`rank`, never
    raw values, so the function is injective (simulation of simplicity).
    """

    values: np.ndarray
    name: str = ""
    params: dict = field(default_factory=dict)
    info: dict = field(default_factory=dict)
    rank: np.ndarray | None = None

    def __post_init__(self) -> None:
        v = np.asarray(self.values, dtype=np.float64).reshape(-1)
        object.__setattr__(self, "values", _readonly(v))
        n = len(v)
        if self.rank is None:
            order = np.lexsort((np.arange(n), v))
            r = np.empty(n, dtype=np.int64)
            r[order] = np.arange(n)
        else:
            r = np.asarray(self.rank, dtype=np.int64).reshape(-1)
            if r.shape != (n,):
                raise ValueError(f"rank has shape {r.shape}, expected ({n},)")
            order = np.full(n, -1, dtype=np.int64)
            if n and (r.min() < 0 or r.max() >= n):
                raise ValueError("rank must be a permutation of 0 .. n-1")
            order[r] = np.arange(n)
            if np.any(order < 0):
                raise ValueError("rank must be a permutation of 0 .. n-1")
            if np.any(np.diff(v[order]) < 0):
                raise ValueError("values must not decrease along rank")
        object.__setattr__(self, "rank", _readonly(r))
        object.__setattr__(self, "order", _readonly(order))

    #: (n,) int64 vertex ids sorted by :attr:`rank` (set in ``__post_init__``)
    order: np.ndarray = field(init=False, repr=False, default=None)


@dataclass(frozen=True, eq=False)
class ContourGraph:
    """A contour (Reeb) graph of a scalar field, before or after filtering.

    Parameters
    ----------
    graph : networkx.MultiGraph
        Nodes carry ``f`` (value), ``vertex`` (mesh vertex id), ``kind`` (``min``, ``max``,
        ``saddle``, ``virtual``) and ``members`` (vertex ids of the critical points merged
        into the node by filtering). Arcs carry ``f_lo``, ``f_hi``, ``weight`` (the paper's
        normalised δ) and ``pieces``: ``(p,)`` triangle ids with their ``(p, 2)`` value
        intervals, the part of the surface the arc stands for (used to extract contours).
    head_node : hashable
        The node of the head vertex (root of the symmetry search).
    info : dict
        Counts before and after filtering, the σ and β used, loops found ...
    history : list of dict
        The multiresolution sequence: every filtering operation in the order applied
        (``op``, ``arc``, ``weight``), so callers can replay any resolution.
    """

    graph: Any
    head_node: Any = None
    info: dict = field(default_factory=dict)
    history: list = field(default_factory=list)

    def critical_counts(self) -> dict:
        """Number of nodes of each kind, e.g. ``{"min": 1, "max": 5, "saddle": 4}``."""
        counts: dict = {}
        for _, kind in self.graph.nodes(data="kind"):
            counts[kind] = counts.get(kind, 0) + 1
        return dict(sorted(counts.items()))


@dataclass(frozen=True, eq=False)
class Skeleton:
    """A joint hierarchy, libigl vocabulary.

    Parameters
    ----------
    joints : (j, 3) float64
        Joint positions ``C`` in the mesh's coordinates.
    parents : (j,) int64
        Parent index of each joint ``P``, -1 for the root; parents come before children.
    names : tuple of str, length j
        Unique joint names.
    labels : tuple of str, length j
        Anatomical or structural label (``head``, ``spine``, ``shoulder_l``, ``extremity`` ...).
    template : str
        Template that named it (``none`` for the raw embedding).
    info : dict
        Evidence (template decision, symmetry classes ...), JSON-serialisable.
    """

    joints: np.ndarray
    parents: np.ndarray
    names: tuple = ()
    labels: tuple = ()
    template: str = "none"
    info: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        c = np.asarray(self.joints, dtype=np.float64)
        if c.ndim != 2 or c.shape[1] != 3:
            raise ValueError(f"joints must have shape (j, 3), got {c.shape}")
        p = np.asarray(self.parents, dtype=np.int64).reshape(-1)
        j = c.shape[0]
        if p.shape != (j,):
            raise ValueError(f"parents must have shape ({j},), got {p.shape}")
        if np.any((p < -1) | (p >= j)):
            raise ValueError("parents must be -1 or a joint index")
        if np.any((p >= 0) & (p >= np.arange(j))):
            raise ValueError("parents must come before their children (P[i] < i)")
        names = tuple(self.names) if self.names else tuple(f"joint_{i:03d}" for i in range(j))
        labels = tuple(self.labels) if self.labels else tuple("" for _ in range(j))
        if len(names) != j or len(labels) != j:
            raise ValueError(f"names and labels must have {j} entries")
        if len(set(names)) != j:
            raise ValueError("joint names must be unique")
        object.__setattr__(self, "joints", _readonly(c))
        object.__setattr__(self, "parents", _readonly(p))
        object.__setattr__(self, "names", names)
        object.__setattr__(self, "labels", labels)

    @property
    def n_joints(self) -> int:
        return int(self.joints.shape[0])

    @property
    def bones(self) -> np.ndarray:
        """(j - 1, 2) int64 bone edges ``BE`` as (parent, child) index pairs."""
        child = np.nonzero(self.parents >= 0)[0]
        return np.stack([self.parents[child], child], axis=1)

    @property
    def children(self) -> list:
        """List of child index lists, one per joint."""
        out: list = [[] for _ in range(self.n_joints)]
        for i, p in enumerate(self.parents):
            if p >= 0:
                out[p].append(i)
        return out

    @property
    def leaves(self) -> np.ndarray:
        """(l,) int64 joints without children."""
        has_child = np.zeros(self.n_joints, dtype=bool)
        has_child[self.parents[self.parents >= 0]] = True
        return np.nonzero(~has_child)[0]


@dataclass(frozen=True, eq=False)
class Rig:
    """A skeleton bound to a mesh.

    Parameters
    ----------
    skeleton : Skeleton
    mesh : Mesh
        The mesh the weights refer to (the original input, even if a repaired proxy was
        used to build the skeleton).
    weights : (n, j) scipy.sparse.csr_matrix float64, optional
        Skin weights made by a skinning stage: row ``i`` holds the joints that move vertex
        ``i`` (column = joint index of ``skeleton``) and how much, summing to 1; stored as a
        canonical CSR matrix (column indices sorted in every row). ``None`` when no skinning
        ran: exporters then bind each vertex rigidly to its nearest bone
        (:mod:`skelframe_plugins.lib.binding`).
    method : str
        The skinning stage that made the weights (``""`` without weights).
    params : dict
        That stage's parameters, as ``get_params()`` returns them.
    info : dict
        Evidence (vertices bound rigidly, influences used ...), JSON-serialisable.
    """

    skeleton: Skeleton
    mesh: Mesh
    weights: Any = None
    method: str = ""
    params: dict = field(default_factory=dict)
    info: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.weights is None:
            return
        import scipy.sparse as sp

        if not sp.issparse(self.weights):
            raise ValueError(f"weights must be a scipy.sparse matrix, got {type(self.weights).__name__}")
        w = sp.csr_matrix(self.weights, dtype=np.float64)
        shape = (self.mesh.n_vertices, self.skeleton.n_joints)
        if w.shape != shape:
            raise ValueError(f"weights must have shape {shape} (vertices, joints), got {w.shape}")
        if not w.has_canonical_format:
            w = w.copy()
            w.sum_duplicates()
        object.__setattr__(self, "weights", w)
