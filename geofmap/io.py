"""Read and write meshes (OFF, OBJ, PLY), keeping the vertex order.

OFF and OBJ are read by the parsers of this module (``#`` comments anywhere, the
``[ST][C][N][4][n]OFF`` header family, negative OBJ indices counted from the vertices read so
far, polygons fanned into triangles in place); PLY through trimesh.
"""

from __future__ import annotations

import os
import re
import tempfile
from pathlib import Path

import numpy as np

from geofmap.mesh import Mesh

__all__ = ["load_mesh", "save_mesh", "atomic_write", "current_umask", "default_cache_dir"]

_FORMATS = (".off", ".obj", ".ply")


def _trimesh():
    try:
        import trimesh
    except ImportError as err:  # pragma: no cover - trimesh is a core dependency
        raise ImportError("geofmap.io needs trimesh: pip install trimesh") from err
    return trimesh


_OFF_HEADER = re.compile(r"^(ST)?(C)?(N)?(4)?(n)?(?:OFF|off)$")


class _Lines:
    """The non-empty lines of a text file with ``#`` comments cut, with their line numbers
    (``items``: ``(number, text)``); ``tokens(i)`` splits line ``i``."""

    def __init__(self, path: Path):
        self.path = path
        text = path.read_text(encoding="latin-1")
        raw = text.splitlines()
        if "#" in text:
            raw = [line.split("#", 1)[0] for line in raw]
        self.items = [(number, line) for number, line in enumerate(raw, 1) if line and not line.isspace()]

    def error(self, number, what) -> ValueError:
        return ValueError(f"`path` is not a valid mesh file ({self.path}, line {number}): {what}")


def _polygon_triangles(poly) -> list:
    """A polygon fanned into triangles from its first vertex, in order (a triangle as is)."""
    return [(poly[0], poly[j], poly[j + 1]) for j in range(1, len(poly) - 1)]


def _read_off(path: Path):
    lines = _Lines(path)
    if not lines.items:
        raise ValueError(f"`path` holds no vertices: {path}")
    number, head = lines.items[0][0], lines.items[0][1].split()
    match = _OFF_HEADER.match(head[0])
    if head[0].lower().endswith("off") and match is None:
        raise lines.error(number, f"unknown OFF header {head[0]!r}")
    tokens = head[1:] if match else list(head)  # the header keyword is optional
    if match and tokens[:1] and tokens[0].upper() == "BINARY":
        raise lines.error(number, "binary OFF is not supported; convert it to ASCII OFF or PLY")
    at = 1  # the next line of lines.items to read

    def more(tokens, need):
        nonlocal at, number
        while len(tokens) < need:
            if at >= len(lines.items):
                raise lines.error(number, "the header ends before the vertex and face counts")
            number, extra = lines.items[at]
            tokens, at = tokens + extra.split(), at + 1
        return tokens

    dim, homogeneous = 3, bool(match and match.group(4))
    if match and match.group(5):  # nOFF: the dimension comes first
        tokens = more(tokens, 1)
        dim, tokens = int(tokens[0]), tokens[1:]
    tokens = more(tokens, 2)
    try:
        n_vertices, n_faces = int(tokens[0]), int(tokens[1])
    except ValueError:
        raise lines.error(number, f"expected the vertex and face counts, got {' '.join(tokens[:3])!r}") from None
    if n_vertices < 0 or n_faces < 0:
        raise lines.error(number, f"negative counts {n_vertices} {n_faces}")
    if dim != 3:
        raise lines.error(number, f"a mesh here has 3-D vertices, got dimension {dim}")
    body = lines.items[at:]
    width = dim + homogeneous
    if len(body) < n_vertices + n_faces:
        raise lines.error(body[-1][0] if body else number, f"the file ends after {len(body)} of the "
                          f"{n_vertices} vertex and {n_faces} face lines its header announces")
    vertex_lines, face_lines = body[:n_vertices], body[n_vertices:n_vertices + n_faces]
    split = [line.split() for _, line in vertex_lines]
    rows = None
    if all(len(tok) == width for tok in split):  # the common case in one go: the coordinates, nothing else
        try:
            rows = np.array(split, dtype=np.float64).reshape(n_vertices, width)
        except ValueError:
            pass  # the loop below names the line
    if rows is None:
        rows = np.empty((n_vertices, width))
        for i, ((num, _), tok) in enumerate(zip(vertex_lines, split)):
            if len(tok) < width:
                raise lines.error(num, f"vertex {i} has {len(tok)} values, expected at least {width}")
            try:
                rows[i] = [float(t) for t in tok[:width]]
            except ValueError:
                raise lines.error(num, f"vertex {i} is not numeric: {' '.join(tok[:width])!r}") from None
    vertices = rows[:, :dim] / rows[:, dim:] if homogeneous else rows
    split = [line.split() for _, line in face_lines]
    if all(len(tok) == 4 for tok in split):  # triangles only, nothing after them: in one go
        try:
            table = np.array(split, dtype=np.intp).reshape(n_faces, 4)
            if np.all(table[:, 0] == 3):
                return vertices, table[:, 1:].copy()
        except ValueError:
            pass  # the loop below names the line
    triangles = []
    for i, ((num, _), tok) in enumerate(zip(face_lines, split)):
        try:
            k = int(tok[0])
            poly = [int(t) for t in tok[1:1 + k]]
        except ValueError:
            raise lines.error(num, f"face {i} is not a list of integer indices: {' '.join(tok)!r}") from None
        if k < 3 or len(poly) != k:
            raise lines.error(num, f"face {i} must list at least 3 vertex indices (it says {k}, gives {len(poly)})")
        triangles += _polygon_triangles(poly)
    return vertices, np.asarray(triangles, dtype=np.intp).reshape(-1, 3)


def _read_obj(path: Path):
    lines = _Lines(path)
    vertices, triangles = [], []
    for num, line in lines.items:
        tok = line.split()
        if tok[0] == "v":
            if len(tok) < 4:
                raise lines.error(num, f"a vertex needs 3 coordinates, got {' '.join(tok)!r}")
            try:
                vertices.append([float(t) for t in tok[1:4]])
            except ValueError:
                raise lines.error(num, f"vertex is not numeric: {' '.join(tok)!r}") from None
        elif tok[0] == "f":
            poly = []
            for t in tok[1:]:
                try:
                    idx = int(t.split("/", 1)[0])
                except ValueError:
                    raise lines.error(num, f"face index {t!r} is not an integer") from None
                if idx == 0:
                    raise lines.error(num, "OBJ indices start at 1 (0 is not an index)")
                poly.append(idx - 1 if idx > 0 else len(vertices) + idx)  # negative: from the last read
            if len(poly) < 3:
                raise lines.error(num, f"a face needs at least 3 vertices, got {' '.join(tok)!r}")
            triangles += _polygon_triangles(poly)
        # vt, vn, vp, usemtl, mtllib, g, o, s, l, p: nothing a mesh here keeps
    if not vertices:
        raise ValueError(f"`path` holds no vertices: {path}")
    return np.asarray(vertices, dtype=np.float64), np.asarray(triangles, dtype=np.intp).reshape(-1, 3)


def _check_indices(faces, n_vertices, path):
    if faces.size and (faces.min() < 0 or faces.max() >= n_vertices):
        raise ValueError(f"`path` has face indices in [{faces.min()}, {faces.max()}] for {n_vertices} vertices "
                         f"(0-based after reading): {path}")


def load_mesh(path) -> Mesh:
    """Load a triangle mesh or a point cloud, vertex order preserved.

    Parameters
    ----------
    path : str or os.PathLike
        An ``.off``, ``.obj`` or ``.ply`` file. A file with no faces loads as a point cloud.
        Polygons are fanned into triangles from their first vertex, in the file's face
        order; OFF colours, normals and texture coordinates and OBJ ``vt``/``vn``, groups
        and materials are ignored.

    Returns
    -------
    mesh : Mesh

    Raises
    ------
    FileNotFoundError
        If ``path`` does not exist.
    ValueError
        If the suffix is not supported or the file holds no vertices.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in _FORMATS:
        raise ValueError(f"`path` must end in one of {', '.join(_FORMATS)}, got {path.name!r}")
    if not path.is_file():
        raise FileNotFoundError(f"`path` does not exist: {path}")
    if suffix in (".off", ".obj"):
        vertices, faces = (_read_off if suffix == ".off" else _read_obj)(path)
        if vertices.shape[0] == 0:
            raise ValueError(f"`path` holds no vertices: {path}")
        _check_indices(faces, vertices.shape[0], path)
        return Mesh(vertices, faces)
    trimesh = _trimesh()
    loaded = trimesh.load(str(path), process=False, maintain_order=True, force=None)
    if isinstance(loaded, trimesh.Scene):
        geoms = list(loaded.geometry.values())
        if len(geoms) != 1:
            raise ValueError(f"`path` holds a scene of {len(geoms)} geometries, expected one mesh: {path}")
        loaded = geoms[0]
    vertices = np.asarray(getattr(loaded, "vertices", np.zeros((0, 3))), dtype=np.float64)
    faces = np.asarray(getattr(loaded, "faces", np.zeros((0, 3))), dtype=np.intp).reshape(-1, 3)
    if vertices.shape[0] == 0:
        raise ValueError(f"`path` holds no vertices: {path}")
    return Mesh(vertices, faces)


def default_cache_dir() -> Path:
    """The user cache folder of geofmap: ``$XDG_CACHE_HOME/geofmap``, or ``~/.cache/geofmap``
    where ``XDG_CACHE_HOME`` is unset, empty or relative (the XDG base directory rule: a
    relative value is ignored). Nothing is created.

    Returns
    -------
    pathlib.Path
        The folder (absolute). ``geofmap evaluate`` keeps its eigenbases there, ``geofmap-learn
        evaluate`` its per-shape operators for shipped models under ``learn/``.
    """
    base = os.environ.get("XDG_CACHE_HOME", "")
    root = Path(base) if base and os.path.isabs(base) else Path.home() / ".cache"
    return root / "geofmap"


def current_umask() -> int:
    """The process's umask, read without changing it where the system says it
    (``/proc/self/status`` on Linux): setting it to read it back, the portable way, is a race
    with other threads creating files meanwhile."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    umask = os.umask(0o022)
    os.umask(umask)
    return umask


def atomic_write(path, write_fn, *, mode: str = "wb") -> Path:
    """Write a file atomically: ``write_fn(fileobj)`` writes to a temporary file beside
    ``path``, which then replaces ``path`` in one rename. On error nothing is left behind
    and an existing ``path`` is untouched. A symbolic link is followed: its target is
    replaced and the link kept (replacing the link itself would leave the target stale)."""
    path = Path(path)
    if path.is_symlink():
        path = path.resolve()
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        # mkstemp creates 0600; give the file the mode of the one it replaces, else the umask's
        try:
            mode_bits = path.stat().st_mode & 0o7777
        except FileNotFoundError:
            mode_bits = 0o666 & ~current_umask()
        os.chmod(tmp, mode_bits)
        with os.fdopen(fd, mode) as fh:
            write_fn(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def _off_text(mesh: Mesh) -> str:
    lines = ["OFF", f"{mesh.n_vertices} {mesh.n_faces} 0"]
    lines += [" ".join(repr(float(c)) for c in row) for row in mesh.vertices]
    lines += ["3 " + " ".join(str(int(i)) for i in row) for row in mesh.faces]
    return "\n".join(lines) + "\n"


def _obj_text(mesh: Mesh) -> str:
    lines = ["v " + " ".join(repr(float(c)) for c in row) for row in mesh.vertices]
    lines += ["f " + " ".join(str(int(i) + 1) for i in row) for row in mesh.faces]
    return "\n".join(lines) + "\n"


def _ply_bytes(mesh: Mesh) -> bytes:
    """Binary little-endian PLY with float64 vertices and int32 triangle lists."""
    header = ["ply", "format binary_little_endian 1.0", f"element vertex {mesh.n_vertices}",
              "property double x", "property double y", "property double z"]
    if not mesh.is_point_cloud:
        header += [f"element face {mesh.n_faces}", "property list uchar int vertex_indices"]
    header.append("end_header")
    body = np.ascontiguousarray(mesh.vertices, dtype="<f8").tobytes()
    if not mesh.is_point_cloud:
        faces = np.zeros(mesh.n_faces, dtype=[("n", "u1"), ("idx", "<i4", (3,))])
        faces["n"] = 3
        faces["idx"] = mesh.faces
        body += faces.tobytes()
    return ("\n".join(header) + "\n").encode("ascii") + body


def save_mesh(mesh: Mesh, path) -> Path:
    """Write ``mesh`` to ``path`` (OFF, OBJ or PLY by suffix), atomically.

    Coordinates are written at full float64 precision, so ``load_mesh(save_mesh(m, p))``
    returns the same arrays.

    Parameters
    ----------
    mesh : Mesh
    path : str or os.PathLike

    Returns
    -------
    path : pathlib.Path
    """
    if not isinstance(mesh, Mesh):
        raise TypeError(f"`mesh` must be a geofmap.Mesh, got {type(mesh).__name__}")
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in _FORMATS:
        raise ValueError(f"`path` must end in one of {', '.join(_FORMATS)}, got {path.name!r}")
    if suffix == ".off":
        data = _off_text(mesh).encode()
    elif suffix == ".obj":
        data = _obj_text(mesh).encode()
    else:
        data = _ply_bytes(mesh)
    return atomic_write(path, lambda fh: fh.write(data))
