"""Repair ``wrap``: a closed, connected 2-manifold proxy that follows the outer shape.

For meshes ``clean`` cannot fix (many overlapping parts, open armour plates, holes): the
surface is voxelised, closed (dilated, flood-filled from the border, eroded back), and its
boundary extracted by marching cubes, then smoothed and decimated. The skeleton computed on
the proxy is in the input's coordinates, so exporters bind it to the original mesh.
See docs/repair.md for the resolution rule and measurements.
"""
from __future__ import annotations

import math

import numpy as np

from skelframe import hookimpl
from skelframe.artifacts import Mesh
from skelframe.errors import StageError
from skelframe.stages import RepairStage
from skelframe.topology import mesh_report

from skelframe_plugins.lib import voxel as vx

__all__ = ["WrapRepair", "wrap_mesh", "auto_resolution", "decimate", "surface_distance"]

#: grids are capped at this many voxels along the longest side (512^3 bools = 128 MB)
MAX_RESOLUTION = 512
MIN_RESOLUTION = 16


def auto_resolution(thinnest: float) -> int:
    """Voxels along the longest bounding-box side for ``resolution="auto"``.

    Parts whose thickness is ``thinnest`` (a fraction of the longest side) get three voxels
    across: two are the least that survives the closing and marching cubes without breaking
    into pieces, the third keeps their cross-section round rather than square.

    Parameters
    ----------
    thinnest : float
        Thickness of the thinnest part to keep, as a fraction of the longest side.

    Returns
    -------
    int
        ``ceil(3 / thinnest)`` clipped to [16, 512]; 150 for the default 0.02.
    """
    return int(min(MAX_RESOLUTION, max(MIN_RESOLUTION, math.ceil(3.0 / thinnest - 1e-9))))


def _o3d():
    import open3d as o3d

    o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)
    return o3d


def _to_o3d(vertices, faces):
    o3d = _o3d()
    return o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(np.array(vertices, dtype=np.float64)),
                                     o3d.utility.Vector3iVector(np.array(faces, dtype=np.int32)))


def _from_o3d(m) -> tuple[np.ndarray, np.ndarray]:
    return np.asarray(m.vertices, dtype=np.float64).copy(), np.asarray(m.triangles, dtype=np.int64).copy()


def _usable(vertices: np.ndarray, faces: np.ndarray) -> tuple[bool, dict]:
    """Closed, connected, oriented, edge- and vertex-manifold: what the method needs.

    ``mesh_report`` checks edges only (and is slower); a pinched vertex, where two fans of
    triangles touch at a point, has every edge in two faces, so the stricter
    :func:`skelframe_plugins.lib.voxel.closed_manifold_check` is used between steps.
    """
    rep = vx.closed_manifold_check(faces, len(vertices))
    return rep["ok"], rep


def _tidy(vertices, faces):
    """Drop degenerate, duplicated faces and unreferenced vertices (after decimation)."""
    f = np.asarray(faces, dtype=np.int64)
    f = f[(f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 0] != f[:, 2])]
    _, first = np.unique(np.sort(f, axis=1), axis=0, return_index=True)
    f = f[np.sort(first)]
    used = np.unique(f)
    remap = np.full(len(vertices), -1, dtype=np.int64)
    remap[used] = np.arange(len(used))
    return np.asarray(vertices, dtype=np.float64)[used], remap[f]


def decimate(vertices: np.ndarray, faces: np.ndarray, target: int) -> tuple[np.ndarray, np.ndarray, str]:
    """Quadric decimation to about ``target`` faces that keeps a closed manifold.

    Neither decimator promises to keep the topology: measured on the dev meshes'
    proxies, Fast-Quadric-Mesh-Simplification (``fast-simplification``, 0.02-0.3 s) left a
    few non-manifold edges on horse at ``agg=7`` and on spot at ``agg=5``, open3d's
    ``simplify_quadric_decimation`` (5-15x slower: 1.9 s on 200k faces, 3.7 s on a flat
    slab) did not, on these. So each result is checked, from fastest to slowest.

    Parameters
    ----------
    vertices : (n, 3) float
    faces : (m, 3) int
        A closed, oriented 2-manifold.
    target : int

    Returns
    -------
    vertices : (n', 3) float64
    faces : (m', 3) int64
        The first result that is still closed, connected, manifold and outward (FQMS: within
        1.5 x ``target``; open3d: within 5%), else the input.
    method : str
        ``fqms-agg7``, ``fqms-agg3``, ``open3d`` or ``no`` (none passed the check).
    """
    import fast_simplification

    def ok(dv, df, limit):
        return 0 < len(df) <= limit and _usable(dv, df)[0] and vx.signed_volume(dv, df) > 0

    for agg in (7, 3):
        # FQMS can stop short of the target when its threshold schedule runs out (3.3k
        # faces for 2k asked on a flat slab): a second pass on its own output gets closer
        dv, df = np.ascontiguousarray(vertices, dtype=np.float64), np.asarray(faces)
        good = None
        for _ in range(3):
            dv, df = _tidy(*fast_simplification.simplify(
                dv, np.ascontiguousarray(df, dtype=np.int32),
                target_reduction=max(0.0, 1.0 - target / len(df)), agg=agg))
            if not ok(dv, df, np.inf):
                break
            good = (dv, df)
            if len(df) <= 1.05 * target:
                break
        if good is not None and len(good[1]) <= 1.5 * target:
            return good[0], good[1], f"fqms-agg{agg}"
    dv, df = _tidy(*_from_o3d(_to_o3d(vertices, faces).simplify_quadric_decimation(int(target))))
    if ok(dv, df, 1.05 * target):
        return dv, df, "open3d"
    return np.asarray(vertices, dtype=np.float64), np.asarray(faces, dtype=np.int64), "no"


def surface_distance(points: np.ndarray, mesh: Mesh) -> np.ndarray:
    """Unsigned distance from each point to the nearest point of ``mesh``'s triangles.

    Parameters
    ----------
    points : (p, 3) float
    mesh : Mesh

    Returns
    -------
    (p,) float64
    """
    o3d = _o3d()
    scene = o3d.t.geometry.RaycastingScene()
    # float32 is what the BVH takes; its relative error (1e-7) is far below a voxel
    scene.add_triangles(o3d.core.Tensor(mesh.vertices.astype(np.float32)),
                        o3d.core.Tensor(mesh.faces.astype(np.uint32)))
    d = scene.compute_distance(o3d.core.Tensor(np.asarray(points, dtype=np.float32)))
    return d.numpy().astype(np.float64)


def wrap_mesh(vertices: np.ndarray, faces: np.ndarray, resolution: int, close: float = 2.0,
              cap_holes: float = 0.2) -> tuple[np.ndarray, np.ndarray, dict]:
    """The closed boundary surface of the voxelised, closed solid (no smoothing, no decimation).

    Parameters
    ----------
    vertices : (n, 3) float
    faces : (m, 3) int
    resolution : int
        Voxels along the longest bounding-box side.
    close : float
        Closing radius in voxels: gaps between parts narrower than about twice this are bridged.
    cap_holes : float
        Boundary components up to this size (fraction of the longest side) are capped first.

    Returns
    -------
    vertices : (n', 3) float64
    faces : (m', 3) int64
        One closed component, outward oriented.
    info : dict
        ``voxel``, ``grid``, ``holes_capped``, ``surface_components`` (before keeping the largest).
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    used = v[np.unique(f)]
    lo, hi = used.min(axis=0), used.max(axis=0)
    side = float(np.max(hi - lo))
    if not side > 0:
        raise StageError("wrap: all vertices are at one point; nothing to wrap")
    h = side / resolution
    vc, fc, capped = vx.cap_boundary_loops(v, f, cap_holes * side)
    pad = int(math.ceil(close)) + 2
    origin, shape = vx.grid_for(np.stack([lo, hi]), h, pad)
    shell = vx.rasterize_surface(vc, fc, origin, h, shape)
    solid = vx.closed_solid(shell, close)
    field, level = vx.eroded_field(solid, close)
    if not (field > level).any():
        raise StageError(f"wrap: nothing is left after closing at {resolution} voxels; "
                         f"the mesh has no volume at this resolution (raise repair.resolution)")
    pv, pf = vx.boundary_surface(field, level, origin, h)
    pv, pf, ncomp = vx.largest_component(pv, pf)
    info = {"voxel": h, "grid": list(shape), "holes_capped": capped, "surface_components": ncomp}
    return pv, pf, info


class WrapRepair(RepairStage):
    """Closed manifold proxy of the outer shape: voxelise, close, marching cubes, decimate.

    Parameters
    ----------
    resolution : "auto" or int
        Voxels along the longest bounding-box side; ``"auto"`` gives the thinnest part
        three voxels (:func:`auto_resolution`: 150 for ``thinnest=0.02``).
    thinnest : float
        Thickness of the thinnest part to keep, as a fraction of the longest side (``auto`` only).
    close : float
        Closing radius in voxels (gaps up to about twice this between parts are bridged).
    cap_holes : float
        Boundary loops up to this size (fraction of the longest side) are capped before
        voxelising, so the fill does not leak through them; 0 disables.
    smooth : int
        Taubin iterations (lambda 0.5, mu -0.53) to take out the voxel staircase; 0 for none.
    faces : int
        Target face count of the proxy (quadric decimation); 0 keeps all marching-cubes faces.
    """

    name = "wrap"

    def __init__(self, resolution="auto", thinnest: float = 0.02, close: float = 2.0,
                 cap_holes: float = 0.2, smooth: int = 10, faces: int = 20000):
        self.resolution = resolution
        self.thinnest = thinnest
        self.close = close
        self.cap_holes = cap_holes
        self.smooth = smooth
        self.faces = faces

    def validate(self):
        r = self.resolution
        self._check(r == "auto" or (isinstance(r, int) and not isinstance(r, bool)
                                    and MIN_RESOLUTION <= r <= MAX_RESOLUTION),
                    "resolution", f'"auto" or an integer {MIN_RESOLUTION}-{MAX_RESOLUTION}')
        self._check(_is_number(self.thinnest) and 0.005 <= self.thinnest <= 0.5,
                    "thinnest", "a number in [0.005, 0.5]")
        self._check(_is_number(self.close) and 1.0 <= self.close <= 16,
                    "close", "a number of voxels in [1, 16]")
        self._check(_is_number(self.cap_holes) and 0 <= self.cap_holes <= 1,
                    "cap_holes", "a number in [0, 1]")
        self._check(isinstance(self.smooth, int) and not isinstance(self.smooth, bool)
                    and 0 <= self.smooth <= 200, "smooth", "an integer 0-200")
        self._check(isinstance(self.faces, int) and not isinstance(self.faces, bool)
                    and (self.faces == 0 or self.faces >= 500), "faces", "0 or an integer >= 500")

    def suits(self, report):
        """Meshes of several parts, open or non-manifold ones: a wrap gives one closed
        manifold (1). A closed connected surface needs no wrap (0)."""
        return 0.0 if report["closed_manifold"] and report["components"] == 1 else 1.0

    def run(self, mesh: Mesh):
        """Wrap ``mesh``.

        Returns
        -------
        Mesh
            The proxy: one closed, outward-oriented, edge- and vertex-manifold component.
        dict
            ``stage``, ``input``, ``output`` (mesh reports), ``resolution``, ``voxel``,
            ``grid``, ``holes_capped``, ``surface_components``, ``decimated`` (the
            decimator whose result passed the manifold check, or ``no``),
            ``distance`` (proxy vertex to original surface: ``mean_pct``, ``p95_pct``,
            ``max_pct`` of the longest bbox side) and a one-line ``summary``.
        """
        self.validate()
        if mesh.n_faces == 0:
            raise StageError("wrap: the mesh has no faces")
        before = mesh_report(mesh)
        n = auto_resolution(self.thinnest) if self.resolution == "auto" else int(self.resolution)
        v, f, info = wrap_mesh(mesh.vertices, mesh.faces, n, self.close, self.cap_holes)
        ok, rep = _usable(v, f)
        if not ok:  # not expected (see voxel.eroded_field); say so rather than hand on a bad mesh
            raise StageError(f"wrap: marching cubes at {n} voxels gave no closed manifold "
                             f"({rep['open_or_nonmanifold_edges']} bad edges, "
                             f"{rep['pinched_vertices']} pinched vertices); try another repair.resolution")
        if self.smooth:
            m = _to_o3d(v, f).filter_smooth_taubin(number_of_iterations=int(self.smooth))
            v = np.asarray(m.vertices, dtype=np.float64).copy()  # connectivity unchanged
        decimated = "no"
        if self.faces and len(f) > self.faces:
            dv, df, decimated = decimate(v, f, int(self.faces))
            if decimated != "no":
                v, f = dv, df
        # else: keep the full marching-cubes surface, slower downstream but valid
        work = Mesh(v, f)
        after = mesh_report(work)
        d = surface_distance(work.vertices, mesh) / mesh.scale * 100.0
        dist = {"mean_pct": round(float(d.mean()), 3), "p95_pct": round(float(np.percentile(d, 95)), 3),
                "max_pct": round(float(d.max()), 3)}
        h = info["voxel"]
        parts = f"{before['components']} part" + ("s" if before["components"] != 1 else "")
        flaws = []
        if before["boundary_edges"]:
            flaws.append(f"{before['boundary_edges']} open edges")
        if before["nonmanifold_edges"]:
            flaws.append(f"{before['nonmanifold_edges']} non-manifold edges")
        genus = after.get("genus")
        summary = (f"{', '.join([parts] + flaws)}: wrapped at voxel {h:.3g} ({n} along the longest side) "
                   f"into a closed {work.n_faces / 1000:.1f}k-face proxy, genus {genus}, "
                   f"mean distance {dist['mean_pct']:.2g}% (max {dist['max_pct']:.2g}%) of the size")
        report = {
            "stage": self.name,
            "input": before,
            "output": after,
            "resolution": n,
            **info,
            "decimated": decimated,
            "distance": dist,
            "summary": summary,
        }
        return work, report


def _is_number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


@hookimpl
def register_repair_stages(register):
    register(WrapRepair)


def _main(argv=None) -> None:
    """``python -m skelframe_plugins.repair.wrap MESH... [--repeat N]``: time and describe wraps.

    The timing is the best of ``N`` runs of :meth:`WrapRepair.run` with default parameters,
    after one untimed run (so importing open3d, scikit-image and the first-call set-up
    costs are not counted; loading the file is not counted either).
    """
    import argparse
    import time

    from skelframe.meshio import load_mesh

    ap = argparse.ArgumentParser(prog="python -m skelframe_plugins.repair.wrap")
    ap.add_argument("meshes", nargs="+")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
    stage = WrapRepair()
    for path in args.meshes:
        mesh = load_mesh(path)
        stage.run(mesh)
        best = math.inf
        for _ in range(max(1, args.repeat)):
            t0 = time.perf_counter()
            proxy, rep = stage.run(mesh)
            best = min(best, time.perf_counter() - t0)
        print(f"{path}: {best:.2f} s, {mesh.n_faces} -> {proxy.n_faces} faces, "
              f"grid {'x'.join(map(str, rep['grid']))}, decimated by {rep['decimated']}, "
              f"distance mean {rep['distance']['mean_pct']}% p95 {rep['distance']['p95_pct']}% "
              f"max {rep['distance']['max_pct']}%")
        print(f"  {rep['summary']}")


if __name__ == "__main__":
    _main()
