"""The :class:`Mesh` container: validated, frozen, read-only.

Symbols: ``n`` vertices, ``m`` triangles.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from geofmap._validation import check_faces, check_vertices

__all__ = ["Mesh", "face_areas", "face_normals", "farthest_point_sampling"]


def face_areas(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area of every triangle.

    Parameters
    ----------
    vertices : (n, 3) float array
    faces : (m, 3) int array

    Returns
    -------
    areas : (m,) float array

    Examples
    --------
    >>> import numpy as np
    >>> face_areas(np.eye(3), np.array([[0, 1, 2]])).round(6)
    array([0.866025])
    """
    return 0.5 * np.linalg.norm(_cross(vertices, faces), axis=1)


def face_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Unit normal of every triangle, oriented by the right-hand rule on ``faces``.

    Parameters
    ----------
    vertices : (n, 3) float array
    faces : (m, 3) int array

    Returns
    -------
    normals : (m, 3) float array
    """
    c = _cross(vertices, faces)
    return c / np.linalg.norm(c, axis=1, keepdims=True)


def _cross(vertices, faces):
    v0, v1, v2 = (vertices[faces[:, i]] for i in range(3))
    return np.cross(v1 - v0, v2 - v0)


@dataclass(frozen=True, eq=False)
class Mesh:
    """A triangle mesh, or a point cloud when ``faces`` is empty.

    Construction validates the arrays and stores read-only float64 / intp copies.

    Parameters
    ----------
    vertices : (n, 3) float array
        Finite coordinates, ``n >= 1``.
    faces : (m, 3) int array, optional
        Triangle indices into ``[0, n)``. ``None`` or an empty array gives a point cloud.
        Triangles of zero area and vertices referenced by no triangle are rejected.

    Attributes
    ----------
    area : float
        Total surface area (0.0 for a point cloud), computed once at construction.

    Examples
    --------
    >>> import numpy as np
    >>> from geofmap import Mesh
    >>> mesh = Mesh(np.eye(3), [[0, 1, 2]])
    >>> mesh.n_vertices, mesh.n_faces, round(mesh.area, 6)
    (3, 1, 0.866025)
    """

    vertices: np.ndarray
    faces: np.ndarray = field(default=None)
    area: float = field(init=False)

    def __post_init__(self):
        v = np.array(check_vertices(self.vertices), dtype=np.float64, copy=True)
        f = np.array(check_faces(self.faces, v.shape[0]), dtype=np.intp, copy=True)
        area = 0.0
        if f.shape[0]:
            areas = face_areas(v, f)
            scale = max(float(np.ptp(v, axis=0).max()), np.finfo(float).tiny)
            tiny = areas <= 1e-14 * scale * scale
            if np.any(tiny):
                idx = np.flatnonzero(tiny)
                raise ValueError(
                    f"`faces` has {idx.size} triangle(s) of zero area (first: face {idx[0]} = {f[idx[0]].tolist()}); "
                    "remove degenerate triangles before building a Mesh"
                )
            used = np.zeros(v.shape[0], dtype=bool)
            used[f.ravel()] = True
            if not used.all():
                idx = np.flatnonzero(~used)
                raise ValueError(
                    f"`vertices` has {idx.size} vertex(es) referenced by no face (first: vertex {idx[0]}); "
                    "remove unreferenced vertices, or pass faces=None for a point cloud"
                )
            area = float(areas.sum())
        v.flags.writeable = False
        f.flags.writeable = False
        object.__setattr__(self, "vertices", v)
        object.__setattr__(self, "faces", f)
        object.__setattr__(self, "area", area)

    @property
    def n_vertices(self) -> int:
        """Number of vertices ``n``."""
        return self.vertices.shape[0]

    @property
    def n_faces(self) -> int:
        """Number of triangles ``m`` (0 for a point cloud)."""
        return self.faces.shape[0]

    @property
    def is_point_cloud(self) -> bool:
        """True when the mesh has no faces."""
        return self.faces.shape[0] == 0

    def __repr__(self) -> str:
        kind = "point cloud" if self.is_point_cloud else f"{self.n_faces} faces, area {self.area:.4g}"
        return f"Mesh({self.n_vertices} vertices, {kind})"


def farthest_point_sampling(points, n_samples: int, *, start: int = 0) -> np.ndarray:
    """Greedy farthest-point sampling in Euclidean space.

    Parameters
    ----------
    points : (n, d) float array
        E.g. ``mesh.vertices``.
    n_samples : int
        ``1 <= n_samples <= n``.
    start : int, default=0
        The first sample.

    Returns
    -------
    samples : (n_samples,) int array
        Distinct indices; each is the point farthest from those before it (once only
        duplicates of samples are left, the lowest unpicked index).

    Examples
    --------
    >>> import numpy as np
    >>> farthest_point_sampling(np.array([[0.], [1.], [10.], [4.]]), 3)
    array([0, 2, 3])
    """
    from geofmap._validation import check_array, check_positive_int

    pts = check_array(points, "points", ndim=2)
    n_samples = check_positive_int(n_samples, "n_samples", maximum=pts.shape[0])
    start = check_positive_int(start, "start", minimum=0, maximum=pts.shape[0] - 1)
    out = np.empty(n_samples, dtype=np.intp)
    out[0] = start
    dist = np.sum((pts - pts[start]) ** 2, axis=1)
    dist[start] = -np.inf  # a sample is never picked again, even where duplicates leave only 0s
    for i in range(1, n_samples):
        out[i] = int(dist.argmax())
        np.minimum(dist, np.sum((pts - pts[out[i]]) ** 2, axis=1), out=dist)
        dist[out[i]] = -np.inf
    return out
