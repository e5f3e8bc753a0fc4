"""Mesh input through open3d, into :class:`skelframe.artifacts.Mesh`, coordinates untouched."""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from .artifacts import Mesh
from .errors import MeshError

__all__ = ["load_mesh", "SUPPORTED_EXTENSIONS", "check_mesh"]

SUPPORTED_EXTENSIONS = (".obj", ".ply", ".stl", ".off", ".glb", ".gltf")


def _open3d():
    try:
        import open3d as o3d
    except ImportError as exc:  # e.g. libusb missing on a bare machine
        raise MeshError(f"open3d cannot be imported ({exc}); run 'make install' or see README") from None
    o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)
    return o3d


def load_mesh(path: str | Path) -> Mesh:
    """Read a triangle mesh.

    Parameters
    ----------
    path : str or Path
        ``.obj .ply .stl .off .glb .gltf``.

    Returns
    -------
    Mesh
        ``vertices (n, 3) float64`` and ``faces (m, 3) int64`` as stored in the file
        (glTF node transforms are applied by the reader, as a viewer would).

    Raises
    ------
    MeshError
        Missing or unreadable file, unknown extension, no triangles, non-finite
        coordinates or face indices out of range.
    """
    p = Path(path)
    ext = p.suffix.lower()
    if ext not in SUPPORTED_EXTENSIONS:
        raise MeshError(f"{p}: unknown mesh extension {ext or '(none)'!r}; "
                        f"supported: {' '.join(SUPPORTED_EXTENSIONS)}")
    if not p.exists():
        raise MeshError(f"{p}: no such file")
    if not p.is_file():
        raise MeshError(f"{p}: not a file")
    try:
        with open(p, "rb") as fh:
            head = fh.read(1)
    except OSError as exc:
        raise MeshError(f"{p}: cannot read ({exc.strerror or exc})") from None
    if not head:
        raise MeshError(f"{p}: empty file")
    if ext == ".obj":
        v, f = _read_obj(p)
    elif ext == ".off":
        v, f = _read_off(p)
    else:
        v, f = _read_open3d(p, ext)
    mesh = Mesh(v, f, path=str(p))
    check_mesh(mesh, str(p))
    if ext == ".stl":
        mesh = _weld_exact(mesh)
    return mesh


def check_mesh(mesh: Mesh, where: str = "mesh") -> None:
    """Raise :class:`MeshError` if ``mesh`` cannot be worked on at all."""
    if mesh.n_vertices == 0:
        raise MeshError(f"{where}: no vertices (not a mesh, or a format open3d cannot read)")
    if mesh.n_faces == 0:
        raise MeshError(f"{where}: no triangles ({mesh.n_vertices} vertices only; a point cloud?)")
    if not np.all(np.isfinite(mesh.vertices)):
        bad = int(np.count_nonzero(~np.isfinite(mesh.vertices).all(axis=1)))
        raise MeshError(f"{where}: {bad} vertices have NaN or infinite coordinates")
    if mesh.faces.min() < 0 or mesh.faces.max() >= mesh.n_vertices:
        raise MeshError(f"{where}: face indices out of range [0, {mesh.n_vertices - 1}]")
    if not mesh.scale > 0:
        raise MeshError(f"{where}: every vertex is at the same point; the surface has no extent")


# -- readers ------------------------------------------------------------------------------
# OBJ and OFF are read here rather than through open3d: open3d 0.20 reads OBJ with assimp,
# which renumbers vertices in order of first use, drops unreferenced ones, splits a vertex
# wherever its texture coordinates differ (a closed mesh with UV seams comes back open) and
# skips every face that is not a triangle (a quad mesh comes back empty); its OFF reader
# rounds coordinates to float32. Vertex ids must be the file's (``--head 148`` is line 148's
# vertex), so both text formats are parsed directly, coordinates as exact doubles.

def _read_open3d(p: Path, ext: str) -> tuple[np.ndarray, np.ndarray]:
    if ext == ".ply":
        declared = _check_ply_header(p)
        # a triangle PLY (the commonest input) is read with numpy: ``import open3d`` alone
        # costs ~1 s per process, more than computing a 100k-face skeleton
        from .plyfast import read_ply_triangles

        fast = read_ply_triangles(p)
        if fast is not None:
            return fast
    o3d = _open3d()
    try:
        with _captured_output() as said:
            m = o3d.io.read_triangle_mesh(str(p), enable_post_processing=False, print_progress=False)
    except Exception as exc:  # open3d raises RuntimeError on some malformed files
        raise MeshError(f"{p}: not a readable {ext[1:].upper()} mesh ({exc})") from None
    complaint = [ln.strip() for ln in said[0].splitlines() if "RPly" in ln or "rror" in ln]
    if complaint:  # RPly reports a truncated or malformed body on stderr and returns what it read
        raise MeshError(f"{p}: not a readable {ext[1:].upper()} mesh ({complaint[0]})")
    v = np.asarray(m.vertices, dtype=np.float64).copy()
    f = np.asarray(m.triangles, dtype=np.int64).copy()
    if ext == ".ply" and declared is not None:
        nv, nf = declared
        if len(v) and (len(v) != nv or len(f) < nf):
            raise MeshError(f"{p}: truncated or malformed PLY (header declares {nv} vertices and "
                            f"{nf} faces, read {len(v)} and {len(f)})")
    return v, f


_PLY_SIZES = {"char": 1, "int8": 1, "uchar": 1, "uint8": 1, "short": 2, "int16": 2, "ushort": 2,
              "uint16": 2, "int": 4, "int32": 4, "uint": 4, "uint32": 4, "float": 4, "float32": 4,
              "double": 8, "float64": 8}


def _check_ply_header(p: Path) -> tuple[int, int] | None:
    """Refuse a PLY whose header promises more data than the file holds (open3d would try to
    allocate it, or hang); return the declared (vertices, faces) counts, or None if unsure."""
    size = p.stat().st_size
    with open(p, "rb") as fh:
        data = fh.read(1 << 16)
    if not data.startswith(b"ply"):
        raise MeshError(f"{p}: not a PLY file (it does not start with 'ply')")
    end = data.find(b"end_header")
    if end < 0:
        raise MeshError(f"{p}: PLY header without end_header (truncated, or not a PLY file)")
    body_start = data.find(b"\n", end)
    body_start = len(data) if body_start < 0 else body_start + 1
    fmt, elements = None, []
    for raw in data[:end].split(b"\n"):
        parts = raw.decode("latin-1").split()
        if not parts:
            continue
        try:
            if parts[0] == "format":
                fmt = parts[1]
            elif parts[0] == "element":
                elements.append([parts[1], int(parts[2]), 0, 0])  # name, count, min bytes, props
            elif parts[0] == "property" and elements:
                el = elements[-1]
                el[3] += 1
                el[2] += _PLY_SIZES.get(parts[2] if parts[1] == "list" else parts[1], 1)
        except (IndexError, ValueError):
            raise MeshError(f"{p}: malformed PLY header line {raw.decode('latin-1').strip()!r}") from None
    if fmt not in ("ascii", "binary_little_endian", "binary_big_endian"):
        raise MeshError(f"{p}: unknown PLY format {fmt!r}")
    if any(el[1] < 0 for el in elements):
        raise MeshError(f"{p}: negative element count in the PLY header")
    # a lower bound of the body size: every value takes its bytes (binary) or two characters
    # (a digit and a separator, ascii); a list at least its count
    need = sum(el[1] * (el[2] if fmt != "ascii" else 2 * el[3]) for el in elements)
    if size - body_start < need:
        raise MeshError(f"{p}: truncated PLY (the header promises at least {need} bytes of data, "
                        f"the file has {max(size - body_start, 0)})")
    counts = {el[0]: el[1] for el in elements}
    if "vertex" not in counts:
        return None
    _check_ply_polygons(p, data[:end].decode("latin-1"), fmt, body_start, counts["vertex"])
    return counts["vertex"], counts.get("face", 0)


_PLY_NP = {1: "u1", 2: "u2", 4: "u4", 8: "u8"}


def _check_ply_polygons(p: Path, header: str, fmt: str, body_start: int, nv: int) -> None:
    """open3d triangulates a polygon (more than 3 indices) by looking up its vertices
    without a range check, and crashes the process (SIGSEGV) on a bad index or on a face
    with no index at all: check the face lists first.
    Only the usual layout is checked (scalar-only elements before ``face``)."""
    elements: list = []
    for line in header.splitlines():
        parts = line.split()
        if parts[:1] == ["element"]:
            elements.append((parts[1], int(parts[2]), []))
        elif parts[:1] == ["property"] and elements:
            elements[-1][2].append(parts[1:])
    offset, lines_before = 0, 0
    for name, count, props in elements:
        if name == "face":
            break
        if any(pr[0] == "list" for pr in props):
            return
        offset += count * sum(_PLY_SIZES.get(pr[0], 1) for pr in props)
        lines_before += count
    else:
        return
    lists = [i for i, pr in enumerate(props) if pr[0] == "list"]
    if len(lists) != 1 or count == 0:
        return
    bad = MeshError(f"{p}: face indices out of range [0, {nv - 1}] (or a malformed face list)")
    if fmt == "ascii":
        with open(p, "rb") as fh:
            fh.seek(body_start)
            rows = fh.read().split(b"\n")[lines_before:lines_before + count]
        k = lists[0]
        for row in rows:
            t = row.split()
            try:  # scalar properties before the list take one token each
                n = int(t[k])
                ids = [int(x) for x in t[k + 1:k + 1 + n]]
            except (IndexError, ValueError):
                return  # malformed: RPly reports it
            if n < 3:
                raise MeshError(f"{p}: a face with {n} vertex indices (malformed PLY)")
            if n > 3 and any(not 0 <= i < nv for i in ids):
                raise bad
        return
    order = "<" if fmt == "binary_little_endian" else ">"
    fields, k = [], lists[0]
    for i, pr in enumerate(props):
        if i == k:
            fields += [("n", order + _PLY_NP[_PLY_SIZES.get(pr[1], 1)]),
                       ("ids", order + _PLY_NP[_PLY_SIZES.get(pr[2], 1)], (3,))]
        else:
            fields.append((f"s{i}", f"V{_PLY_SIZES.get(pr[0], 1)}"))
    tri = np.dtype(fields)
    with open(p, "rb") as fh:
        fh.seek(body_start + offset)
        body = fh.read()
    if len(body) >= count * tri.itemsize:  # fast path: all triangles
        rec = np.frombuffer(body, dtype=tri, count=count)
        if np.all(rec["n"] == 3):
            return
    # polygons: walk the records
    sizes = [_PLY_SIZES.get(pr[0], 1) for pr in props]
    csize, isize = _PLY_SIZES.get(props[k][1], 1), _PLY_SIZES.get(props[k][2], 1)
    signed = props[k][2] in ("char", "int8", "short", "int16", "int", "int32")
    pos, end = 0, len(body)
    for _ in range(count):
        pos += sum(sizes[:k])
        if pos + csize > end:
            raise MeshError(f"{p}: truncated or malformed PLY face list")
        n = int.from_bytes(body[pos:pos + csize], "little" if order == "<" else "big")
        pos += csize
        if pos + n * isize > end:
            raise MeshError(f"{p}: truncated or malformed PLY face list")
        if n < 3:  # open3d crashes on an empty face; fewer than 3 indices is no polygon anyway
            raise MeshError(f"{p}: a face with {n} vertex indices (truncated or malformed PLY)")
        if n > 3:
            ids = np.frombuffer(body, dtype=f"{order}{'i' if signed else 'u'}{isize}", count=n, offset=pos)
            if np.any((ids < 0) | (ids >= nv)):
                raise bad
        pos += n * isize + sum(sizes[k + 1:])


def _read_text(p: Path) -> list[str]:
    try:
        text = p.read_bytes().decode("utf-8", errors="replace")
    except OSError as exc:
        raise MeshError(f"{p}: cannot read ({exc.strerror or exc})") from None
    return text.replace("\\\r\n", " ").replace("\\\n", " ").splitlines()


def _floats(tokens, p: Path, lineno: int) -> list[float]:
    try:
        return [float(t) for t in tokens]
    except ValueError:
        raise MeshError(f"{p}:{lineno}: expected numbers, got {' '.join(tokens)!r}") from None


def _fan(ids: list[int], faces: list) -> None:
    for k in range(1, len(ids) - 1):
        faces.append((ids[0], ids[k], ids[k + 1]))


def _read_obj(p: Path) -> tuple[np.ndarray, np.ndarray]:
    """Positions (``v``) and polygons (``f``, fan-triangulated) of a Wavefront OBJ, in file order."""
    verts: list = []
    faces: list = []
    for lineno, line in enumerate(_read_text(p), 1):
        s = line.split()
        if not s:
            continue
        if s[0] == "v":
            if len(s) < 4:
                raise MeshError(f"{p}:{lineno}: a vertex needs x y z, got {line.strip()!r}")
            verts.append(_floats(s[1:4], p, lineno))
        elif s[0] == "f":
            if len(s) < 4:
                raise MeshError(f"{p}:{lineno}: a face needs at least 3 vertices, got {line.strip()!r}")
            nv = len(verts)
            try:
                ids = [int(t.split("/", 1)[0]) for t in s[1:]]
            except ValueError:
                raise MeshError(f"{p}:{lineno}: malformed face {line.strip()!r}") from None
            # 1-based; negative counts back from the last vertex so far; 0 is invalid (-> -1)
            _fan([i - 1 if i > 0 else (nv + i if i < 0 else -1) for i in ids], faces)
    return _arrays(verts, faces)


def _read_off(p: Path) -> tuple[np.ndarray, np.ndarray]:
    """An ASCII OFF (also COFF/NOFF/STOFF: the extra per-vertex values are ignored)."""
    lines = [(i, ln.split("#", 1)[0].split()) for i, ln in enumerate(_read_text(p), 1)]
    lines = [(i, s) for i, s in lines if s]
    if not lines or not lines[0][1][0].upper().endswith("OFF"):
        raise MeshError(f"{p}: not an OFF file (it does not start with 'OFF')")
    head = lines[0][1]
    if head[0].upper() not in ("OFF", "COFF", "NOFF", "CNOFF", "STOFF", "STCOFF", "STNOFF", "STCNOFF") \
            or "BINARY" in (t.upper() for t in head[1:]):
        raise MeshError(f"{p}: unsupported OFF variant {' '.join(head)!r} (ASCII 3-D OFF only)")
    rest = lines[1:]
    counts = head[1:] or (rest.pop(0)[1] if rest else [])
    try:
        nv, nf = int(counts[0]), int(counts[1])
    except (IndexError, ValueError):
        raise MeshError(f"{p}: OFF header needs vertex and face counts") from None
    if nv < 0 or nf < 0 or len(rest) < nv + nf:
        raise MeshError(f"{p}: truncated OFF (the header declares {nv} vertices and {nf} faces, "
                        f"the file has {len(rest)} data lines)")
    verts: list = []
    for i, s in rest[:nv]:
        if len(s) < 3:
            raise MeshError(f"{p}:{i}: a vertex needs x y z")
        verts.append(_floats(s[:3], p, i))
    faces: list = []
    for i, s in rest[nv:nv + nf]:
        try:
            k = int(s[0])
            ids = [int(t) for t in s[1:1 + k]]
        except ValueError:
            raise MeshError(f"{p}:{i}: malformed face {' '.join(s)!r}") from None
        if k < 3 or len(ids) != k:
            raise MeshError(f"{p}:{i}: a face needs a count >= 3 and that many indices")
        _fan(ids, faces)
    return _arrays(verts, faces)


def _arrays(verts: list, faces: list) -> tuple[np.ndarray, np.ndarray]:
    v = np.array(verts, dtype=np.float64).reshape(-1, 3)
    try:
        f = np.array(faces, dtype=np.int64).reshape(-1, 3)
    except OverflowError:  # an index beyond int64: out of range by any measure
        f = np.full((len(faces), 3), -1, dtype=np.int64)
    return v, f


def _weld_exact(mesh: Mesh) -> Mesh:
    """STL stores every triangle's corners separately; join corners at exactly equal positions
    (coordinates untouched), numbered in order of first appearance."""
    _, first, inv = np.unique(mesh.vertices, axis=0, return_index=True, return_inverse=True)
    inv = inv.reshape(-1)
    order = np.argsort(first, kind="stable")
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    return Mesh(mesh.vertices[first[order]], rank[inv][mesh.faces], path=mesh.path)


class _captured_output:
    """Collect what C code writes on file descriptors 1 and 2 (RPly, assimp) instead of
    letting it reach the terminal; the text is in ``said[0]`` after the block."""

    def __enter__(self):
        import sys
        import tempfile

        self.said = [""]
        self.saved = []
        try:
            sys.stdout.flush()
            sys.stderr.flush()
        except (OSError, ValueError):
            pass
        try:
            self.tmp = tempfile.TemporaryFile()
            for fd in (1, 2):
                self.saved.append((fd, os.dup(fd)))
                os.dup2(self.tmp.fileno(), fd)
        except OSError:  # no such descriptor (a daemon): nothing to capture
            self._restore()
        return self.said

    def _restore(self):
        for fd, copy in self.saved:
            os.dup2(copy, fd)
            os.close(copy)
        self.saved = []

    def __exit__(self, *exc):
        self._restore()
        if hasattr(self, "tmp"):
            self.tmp.seek(0)
            self.said[0] = self.tmp.read(1 << 16).decode("utf-8", "replace")
            self.tmp.close()
        return False
