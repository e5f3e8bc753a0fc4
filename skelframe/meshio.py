"""Mesh input into :class:`skelframe.artifacts.Mesh`, coordinates and vertex order untouched.

OBJ and OFF are parsed here, glTF / GLB with pygltflib and numpy, PLY with numpy (open3d for
the PLY variants the fast path does not take), STL with open3d.
"""
from __future__ import annotations

import os
import struct
import warnings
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
        ``vertices (n, 3) float64`` and ``faces (m, 3) int64`` as stored in the file: vertex
        ``i`` is the file's vertex ``i``. A glTF / GLB file gives the triangle primitives of
        its default scene merged in file order (mesh instances in the order of the file's
        ``nodes``, each mesh's primitives in order, each primitive's ``POSITION`` accessor in
        order, unreferenced vertices included), every instance placed by its node's world
        transform as a viewer would (skins are not applied); see :func:`_read_gltf`.

    Raises
    ------
    MeshError
        Missing or unreadable file, unknown extension, no triangles, non-finite
        coordinates or face indices out of range.
    """
    p = Path(path)
    ext = p.suffix.lower()
    if p.is_dir():
        raise MeshError(f"{p}: is a directory, not a mesh file")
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
    elif ext in (".glb", ".gltf"):
        v, f = _read_gltf(p, ext)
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


# -- glTF / GLB -------------------------------------------------------------------------------
# Read with pygltflib (the JSON schema) and numpy (the binary data) rather than open3d: open3d
# reads glTF through assimp, which renumbers the vertices in order of first use by the faces
# and drops the unreferenced ones, so ``--head 148`` picked in a DCC named another vertex (on
# the fox, one low on the body instead of the middle of the head). The GLB container is split
# here rather than by pygltflib, whose loader fails on truncated or damaged files with struct /
# Unicode errors and warnings on stderr; every index, offset and length in the file is checked
# before numpy reads a byte.

_GLB_JSON, _GLB_BIN = 0x4E4F534A, 0x004E4942
_COMPONENTS = {5120: "i1", 5121: "u1", 5122: "i2", 5123: "u2", 5125: "u4", 5126: "f4"}
_WIDTHS = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}
_NORMALIZED = {"i1": 127.0, "u1": 255.0, "i2": 32767.0, "u2": 65535.0}
_COMPRESSED = {"KHR_draco_mesh_compression": "Draco", "EXT_meshopt_compression": "meshopt"}
_TRIANGLE_MODES = (4, 5, 6)       # triangles, strip, fan; 0-3 are points and lines
_MAX_SPARSE_COUNT = 1 << 24       # an accessor made of zeros plus substitutions: a sane bound


def _read_gltf(p: Path, ext: str) -> tuple[np.ndarray, np.ndarray]:
    """Vertices and triangles of a glTF 2.0 file (``.gltf`` JSON or ``.glb`` binary).

    The default scene (``scene``, else the first; without scenes every root node; without
    nodes every mesh, untransformed) is walked from its root nodes. Each node with a mesh
    adds one instance of it, placed by the node's world transform (its ``matrix`` or
    ``translation`` / ``rotation`` / ``scale``, composed with its ancestors'), skinned meshes
    included (the skin itself is not applied). Instances come in the order of the file's
    ``nodes`` array, primitives in their order in the mesh, vertices in the order of their
    ``POSITION`` accessor, unreferenced ones included; triangle strips and fans are
    triangulated, points and lines skipped. Buffers come from the GLB's binary chunk,
    base64 ``data:`` URIs or files next to the ``.gltf``. Positions may be float or (with
    ``KHR_mesh_quantization``) integers, normalised or not; sparse accessors are applied.
    Draco and meshopt compression are refused with a one-line error. Binary or JSON is told
    by the content, whatever the extension says.
    """
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise MeshError(f"{p}: cannot read ({exc.strerror or exc})") from None
    # by content, as viewers do: a binary glTF named .gltf, or a JSON one named .glb, still reads
    glb = data[:4] == b"glTF" or (ext == ".glb" and data.lstrip()[:1] != b"{")
    kind = "GLB" if glb else "glTF"
    binary = None
    if glb:
        text, binary = _glb_chunks(p, data)
    else:
        try:
            text = data.decode("utf-8-sig")
        except UnicodeDecodeError:
            raise MeshError(f"{p}: not a glTF file (not UTF-8 JSON text)") from None
    try:
        import pygltflib
    except ImportError as exc:
        raise MeshError(f"pygltflib cannot be imported ({exc}); run 'make install' or see README") from None
    import json

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            doc = pygltflib.GLTF2.gltf_from_json(text)
    except json.JSONDecodeError as exc:
        raise MeshError(f"{p}: not a readable {kind} file (bad JSON, line {exc.lineno} column "
                        f"{exc.colno}: {exc.msg})") from None
    except RecursionError:
        raise MeshError(f"{p}: not a readable {kind} file (JSON nested too deeply)") from None
    except Exception as exc:  # noqa: BLE001 - dataclasses-json fails in many ways on a wrong schema
        raise MeshError(f"{p}: not a readable {kind} file (malformed glTF JSON: {_short(exc)})") from None
    if not isinstance(doc, pygltflib.GLTF2):
        raise MeshError(f"{p}: not a readable {kind} file (the JSON is not a glTF document)")
    reader = _GltfReader(p, doc, binary, pygltflib)
    try:
        return reader.read()
    except (TypeError, ValueError, AttributeError, KeyError, IndexError, OverflowError) as exc:
        # a value of the wrong type somewhere the checks below did not look
        raise MeshError(f"{p}: malformed {kind} file ({_short(exc)})") from None


def _short(exc: BaseException) -> str:
    text = " ".join(str(exc).split()) or type(exc).__name__
    return text if len(text) <= 160 else text[:157] + "..."


def _glb_chunks(p: Path, data: bytes) -> tuple[str, bytes | None]:
    """The JSON text and the binary chunk (or None) of a GLB container."""
    if len(data) < 12 or data[:4] != b"glTF":
        raise MeshError(f"{p}: not a GLB file (it does not start with 'glTF')")
    version, length = struct.unpack_from("<II", data, 4)
    if version != 2:
        raise MeshError(f"{p}: GLB version {version}; only glTF 2.0 is supported")
    if length > len(data):
        raise MeshError(f"{p}: truncated GLB (the header declares {length} bytes, the file has {len(data)})")
    chunks, pos = [], 12
    while pos + 8 <= length:
        size, ctype = struct.unpack_from("<II", data, pos)
        pos += 8
        if pos + size > length:
            raise MeshError(f"{p}: truncated GLB (a chunk of {size} bytes runs past the end of the file)")
        chunks.append((ctype, data[pos:pos + size]))
        pos += size
    if not chunks or chunks[0][0] != _GLB_JSON:
        raise MeshError(f"{p}: malformed GLB (its first chunk is not the JSON chunk)")
    try:   # padded with spaces, as the format says, or with zeros, as some writers do
        text = chunks[0][1].rstrip(b" \t\r\n\0").decode("utf-8")
    except UnicodeDecodeError:
        raise MeshError(f"{p}: malformed GLB (its JSON chunk is not UTF-8 text)") from None
    binary = next((c for t, c in chunks[1:] if t == _GLB_BIN), None)
    return text, binary


class _GltfReader:
    """One glTF document: checks every reference, reads the accessors with numpy."""

    def __init__(self, path: Path, doc, binary: bytes | None, pygltflib):
        self.path, self.doc, self.binary, self.g = path, doc, binary, pygltflib
        self.buffers: dict[int, bytes] = {}

    def fail(self, message: str):
        raise MeshError(f"{self.path}: {message}")

    # -- the document's arrays and values ---------------------------------------------------
    def array(self, name: str) -> list:
        value = getattr(self.doc, name, None)
        if value is None:
            return []
        if not isinstance(value, list):
            self.fail(f"malformed glTF ('{name}' is not an array)")
        return value

    def item(self, name: str, index, cls, what: str):
        items = self.array(name)
        if isinstance(index, bool) or not isinstance(index, int) or not 0 <= index < len(items):
            self.fail(f"{what} refers to {name} {index!r}, which does not exist ({len(items)} in the file)")
        obj = items[index]
        if not isinstance(obj, cls):
            self.fail(f"malformed glTF ({name} {index} is not an object)")
        return obj

    def integer(self, value, what: str, default: int | None = None, minimum: int = 0) -> int:
        if value is None and default is not None:
            return default
        if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
            self.fail(f"{what} must be an integer >= {minimum}, got {value!r}")
        return value

    def numbers(self, value, n: int, what: str) -> np.ndarray:
        ok = isinstance(value, list) and len(value) == n and all(
            isinstance(x, (int, float)) and not isinstance(x, bool) for x in value)
        out = np.array(value, dtype=np.float64) if ok else None
        if out is None or not np.all(np.isfinite(out)):
            self.fail(f"{what} must be {n} finite numbers, got {value!r}")
        return out

    # -- the scene ---------------------------------------------------------------------------
    def read(self) -> tuple[np.ndarray, np.ndarray]:
        doc = self.doc
        version = str(getattr(doc.asset, "version", "2.0") or "2.0")
        if not version.startswith("2"):
            self.fail(f"glTF version {version}; only glTF 2.0 is supported")
        required = self.array("extensionsRequired")
        for ext, label in _COMPRESSED.items():
            if ext in required:
                self.fail(f"{label}-compressed glTF ({ext}), which skelframe does not read; "
                          f"decompress it first (e.g. 'gltf-transform copy IN OUT')")
        verts, faces, offset = [], [], 0
        for mesh_index, matrix in self.instances():
            mesh = self.item("meshes", mesh_index, self.g.Mesh, "a node")
            prims = mesh.primitives if mesh.primitives is not None else []
            if not isinstance(prims, list):
                self.fail(f"malformed glTF (mesh {mesh_index}'s primitives are not an array)")
            for k, prim in enumerate(prims):
                where = f"mesh {mesh_index} primitive {k}"
                if not isinstance(prim, self.g.Primitive):
                    self.fail(f"malformed glTF ({where} is not an object)")
                got = self.primitive(prim, where)
                if got is None:
                    continue
                v, tri = got
                if matrix is not None:
                    v = v @ matrix[:3, :3].T + matrix[:3, 3]
                verts.append(v)
                faces.append(tri + offset)
                offset += len(v)
        if not verts:
            self.fail("no triangle mesh in the glTF scene")
        return np.concatenate(verts), np.concatenate(faces)

    def instances(self) -> list[tuple[int, np.ndarray | None]]:
        """(mesh index, world matrix or None for identity) per node, in the order of ``nodes``."""
        nodes = self.array("nodes")
        if not nodes:
            return [(i, None) for i in range(len(self.array("meshes")))]
        scenes = self.array("scenes")
        if scenes:
            index = self.doc.scene if self.doc.scene is not None else 0
            scene = self.item("scenes", index, self.g.Scene, "'scene'")
            roots = scene.nodes if scene.nodes is not None else []
            if not isinstance(roots, list):
                self.fail(f"malformed glTF (scene {index}'s nodes are not an array)")
        else:
            kids = set()
            for node in nodes:
                if isinstance(node, self.g.Node) and isinstance(node.children, list):
                    kids.update(c for c in node.children if isinstance(c, int))
            roots = [i for i in range(len(nodes)) if i not in kids]
        world: dict[int, np.ndarray | None] = {}
        stack = [(r, None, "the scene") for r in reversed(roots)]
        while stack:
            i, parent, what = stack.pop()
            node = self.item("nodes", i, self.g.Node, what)
            if i in world:      # a node with two parents, or a cycle: the first place wins
                continue
            local = self.local_matrix(node, i)
            m = local if parent is None else (parent if local is None else parent @ local)
            world[i] = m
            children = node.children if node.children is not None else []
            if not isinstance(children, list):
                self.fail(f"malformed glTF (node {i}'s children are not an array)")
            stack.extend((c, m, f"node {i}") for c in reversed(children))
        out = []
        for i in sorted(world):
            mesh = nodes[i].mesh
            if mesh is not None:
                self.item("meshes", mesh, self.g.Mesh, f"node {i}")
                out.append((mesh, world[i]))
        return out

    def local_matrix(self, node, i: int) -> np.ndarray | None:
        if node.matrix is not None:
            m = self.numbers(node.matrix, 16, f"node {i}'s matrix").reshape(4, 4).T  # column-major
            return None if np.array_equal(m, np.eye(4)) else m
        if node.translation is None and node.rotation is None and node.scale is None:
            return None
        m = np.eye(4)
        if node.scale is not None:
            m[:3, :3] = np.diag(self.numbers(node.scale, 3, f"node {i}'s scale"))
        if node.rotation is not None:
            x, y, z, w = self.numbers(node.rotation, 4, f"node {i}'s rotation")
            n = np.sqrt(x * x + y * y + z * z + w * w)
            if not n > 0:
                self.fail(f"node {i}'s rotation is a zero quaternion")
            x, y, z, w = x / n, y / n, z / n, w / n
            r = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                          [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                          [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
            m[:3, :3] = r @ m[:3, :3]
        if node.translation is not None:
            m[:3, 3] = self.numbers(node.translation, 3, f"node {i}'s translation")
        return m

    # -- primitives and accessors ------------------------------------------------------------
    def primitive(self, prim, where: str) -> tuple[np.ndarray, np.ndarray] | None:
        """(vertices (n, 3) float64, triangles (t, 3) int64) of a primitive, or None to skip it."""
        extensions = prim.extensions if isinstance(prim.extensions, dict) else {}
        for ext, label in _COMPRESSED.items():
            if ext in extensions:
                self.fail(f"{where} is {label}-compressed ({ext}), which skelframe does not read; "
                          f"decompress it first (e.g. 'gltf-transform copy IN OUT')")
        mode = self.integer(prim.mode, f"{where}'s mode", default=4)
        if mode not in _TRIANGLE_MODES:
            if mode <= 3:
                return None      # points or lines: no surface
            self.fail(f"{where} has an unknown mode {mode}")
        attributes = prim.attributes
        position = attributes.get("POSITION") if isinstance(attributes, dict) else \
            getattr(attributes, "POSITION", None)
        if position is None:
            return None          # no positions: nothing to draw (the spec says skip it)
        v = self.accessor(position, ("VEC3",), f"{where}'s POSITION").astype(np.float64)
        n = len(v)
        if prim.indices is None:
            ids = np.arange(n, dtype=np.int64)
        else:
            ids = self.accessor(prim.indices, ("SCALAR",), f"{where}'s indices", indices=True)
            ids = ids.reshape(-1).astype(np.int64)
            if len(ids) and (ids.min() < 0 or ids.max() >= n):
                self.fail(f"{where}: vertex index {int(ids.max())} out of range [0, {n - 1}]")
        return v, self.triangles(ids, mode, where)

    def triangles(self, ids: np.ndarray, mode: int, where: str) -> np.ndarray:
        if mode == 4:
            if len(ids) % 3:
                self.fail(f"{where}: {len(ids)} vertex indices, not a multiple of 3 (triangles)")
            return ids.reshape(-1, 3)
        k = np.arange(max(len(ids) - 2, 0))
        if mode == 5:        # strip: every other triangle flipped, so all keep one winding
            odd = k % 2
            return np.stack([ids[k], ids[k + 1 + odd], ids[k + 2 - odd]], axis=1)
        return np.stack([np.full(len(k), ids[0] if len(ids) else 0), ids[k + 1], ids[k + 2]], axis=1)

    def accessor(self, index, types: tuple, what: str, indices: bool = False) -> np.ndarray:
        """The accessor's elements, ``(count, width)``, positions as float (normalised if so)."""
        acc = self.item("accessors", index, self.g.Accessor, what)
        name = f"accessor {index} ({what})"
        if acc.type not in types:
            self.fail(f"{name} has type {acc.type!r}, expected {' or '.join(types)}")
        width = _WIDTHS[acc.type]
        code = _COMPONENTS.get(acc.componentType) if isinstance(acc.componentType, int) else None
        if code is None or (indices and code not in ("u1", "u2", "u4")):
            self.fail(f"{name} has an invalid componentType {acc.componentType!r}")
        count = self.integer(acc.count, f"{name}'s count")
        if acc.bufferView is not None:
            out = self.view_array(acc.bufferView, acc.byteOffset, code, width, count, name)
        elif acc.sparse is not None:
            if count > _MAX_SPARSE_COUNT:
                self.fail(f"{name} declares {count} elements and no data")
            out = np.zeros((count, width), dtype=code)
        else:
            self.fail(f"{name} has no data (no bufferView and not sparse)")
        if acc.sparse is not None:
            out = self.apply_sparse(acc.sparse, out, code, width, count, name)
        if indices:
            return out
        if acc.normalized and code in _NORMALIZED:
            return np.maximum(out.astype(np.float64) / _NORMALIZED[code], -1.0)
        return out

    def apply_sparse(self, sparse, out: np.ndarray, code: str, width: int, count: int, name: str):
        if not isinstance(sparse, self.g.Sparse) or not isinstance(sparse.indices, self.g.AccessorSparseIndices) \
                or not isinstance(sparse.values, self.g.AccessorSparseValues):
            self.fail(f"{name} has a malformed sparse section")
        n = self.integer(sparse.count, f"{name}'s sparse count", minimum=1)
        icode = _COMPONENTS.get(sparse.indices.componentType) if isinstance(sparse.indices.componentType, int) else None
        if icode not in ("u1", "u2", "u4"):
            self.fail(f"{name}'s sparse indices have an invalid componentType {sparse.indices.componentType!r}")
        where = self.view_array(sparse.indices.bufferView, sparse.indices.byteOffset, icode, 1, n,
                                f"{name}'s sparse indices").reshape(-1).astype(np.int64)
        values = self.view_array(sparse.values.bufferView, sparse.values.byteOffset, code, width, n,
                                 f"{name}'s sparse values")
        if where.max() >= count:
            self.fail(f"{name}'s sparse index {int(where.max())} is out of range [0, {count - 1}]")
        out = out.copy()
        out[where] = values
        return out

    def view_array(self, view_index, byte_offset, code: str, width: int, count: int, name: str) -> np.ndarray:
        view = self.item("bufferViews", view_index, self.g.BufferView, name)
        data = self.buffer(self.integer(view.buffer, f"buffer view {view_index}'s buffer"), view_index)
        start = self.integer(view.byteOffset, f"buffer view {view_index}'s byteOffset", default=0)
        length = self.integer(view.byteLength, f"buffer view {view_index}'s byteLength")
        if start + length > len(data):
            self.fail(f"buffer view {view_index} runs past the end of its buffer "
                      f"({start} + {length} > {len(data)} bytes)")
        size = np.dtype(code).itemsize
        element = size * width
        stride = self.integer(view.byteStride, f"buffer view {view_index}'s byteStride", default=element)
        if stride < element:
            self.fail(f"buffer view {view_index}'s byteStride {stride} is smaller than {name}'s "
                      f"elements ({element} bytes)")
        offset = self.integer(byte_offset, f"{name}'s byteOffset", default=0)
        need = offset + (stride * (count - 1) + element if count else 0)
        if need > length:
            self.fail(f"{name} reads past the end of buffer view {view_index} ({need} > {length} bytes)")
        if count == 0:
            return np.zeros((0, width), dtype=code)
        return np.ndarray((count, width), dtype="<" + code, buffer=data, offset=start + offset,
                          strides=(stride, size)).astype(code)

    def buffer(self, index: int, view_index: int) -> bytes:
        if index in self.buffers:
            return self.buffers[index]
        buf = self.item("buffers", index, self.g.Buffer, f"buffer view {view_index}")
        length = self.integer(buf.byteLength, f"buffer {index}'s byteLength")
        uri = buf.uri
        if uri is None:
            if self.binary is None or index != 0:
                self.fail(f"buffer {index} has no uri and the file no binary chunk")
            data = self.binary
        elif not isinstance(uri, str):
            self.fail(f"buffer {index}'s uri is not a string")
        elif uri.startswith("data:"):
            import base64
            import binascii

            head, comma, payload = uri.partition(",")
            if not comma or not head.endswith(";base64"):
                self.fail(f"buffer {index}: a data: URI that is not base64")
            try:
                data = base64.b64decode(payload)
            except (binascii.Error, ValueError):
                self.fail(f"buffer {index}: bad base64 in its data: URI")
        else:
            from urllib.parse import unquote, urlsplit

            if urlsplit(uri).scheme or uri.startswith(("/", "\\")):
                self.fail(f"buffer {index}: {uri[:80]!r} is not a file next to the glTF (only "
                          f"relative paths and data: URIs are read)")
            path = self.path.parent / unquote(uri)
            try:
                data = path.read_bytes()
            except OSError as exc:
                self.fail(f"buffer {index}: cannot read {path} ({exc.strerror or exc})")
        if len(data) < length:
            self.fail(f"buffer {index} is truncated ({len(data)} bytes, its byteLength says {length})")
        self.buffers[index] = data[:length]
        return self.buffers[index]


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
