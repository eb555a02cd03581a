"""Discrete Laplace-Beltrami operators and mass matrices.

Conventions (see ``docs/conventions.md``):

- every Laplacian here is **positive semi-definite**: ``L @ ones(n) == 0`` and
  ``x @ L @ x >= 0``. This is the opposite sign of ``igl.cotmatrix``;
- the generalised eigenproblem is ``L v = lambda M v``;
- ``mass_matrix(kind="lumped")`` is the barycentric lumped mass (one third of the area of
  every incident triangle), equal to libigl's ``MASSMATRIX_TYPE_BARYCENTRIC``;
  ``kind="full"`` is the consistent (Galerkin) P1 mass matrix.

Symbols: ``n`` vertices, ``m`` triangles.
"""

from __future__ import annotations

import numbers

import numpy as np
import scipy.sparse as sp

from geofmap._validation import check_choice, check_faces, check_positive_int, check_vertices
from geofmap.mesh import Mesh, face_areas

__all__ = [
    "cotan_laplacian",
    "mass_matrix",
    "robust_laplacian",
    "laplacian_and_mass",
    "gradient_operator",
    "LAPLACIANS",
    "MASS_KINDS",
]

LAPLACIANS = ("cotan", "robust")
MASS_KINDS = ("lumped", "full")


def _mesh_arrays(vertices, faces):
    v = check_vertices(vertices)
    f = check_faces(faces, v.shape[0], allow_empty=False)
    return v, f


#: A triangle of area ``<= _DEGENERATE_RTOL * (longest edge)^2`` is numerically flat: its
#: cotangents and gradients are rounding noise or inf/NaN. Every triangle a Mesh accepts passes.
_DEGENERATE_RTOL = 1e-15


def _check_nondegenerate(v, f, what, hint=""):
    """Refuse triangles of (numerically) zero area, whose ``what`` is undefined."""
    e_max2 = np.max([np.einsum("ij,ij->i", d, d) for d in
                     (v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 1]], v[f[:, 0]] - v[f[:, 2]])], axis=0)
    bad = face_areas(v, f) <= _DEGENERATE_RTOL * e_max2
    if np.any(bad):
        idx = np.flatnonzero(bad)
        raise ValueError(
            f"`faces` has {idx.size} degenerate triangle(s) of zero area (first: face {idx[0]} = {f[idx[0]].tolist()}), "
            f"on which {what} is undefined; remove them{hint}"
        )


def _cotangents(v, f):
    """(m, 3) cotangent of the angle at each corner of each triangle."""
    cots = np.empty((f.shape[0], 3))
    for i in range(3):
        a, b, c = f[:, i], f[:, (i + 1) % 3], f[:, (i + 2) % 3]
        e1 = v[b] - v[a]
        e2 = v[c] - v[a]
        dot = np.einsum("ij,ij->i", e1, e2)
        cross = np.linalg.norm(np.cross(e1, e2), axis=1)
        cots[:, i] = dot / cross
    return cots


def cotan_laplacian(vertices, faces) -> sp.csr_matrix:
    """Cotangent Laplacian, positive semi-definite.

    ``L[i, j] = -(cot a_ij + cot b_ij) / 2`` for an edge ``(i, j)`` with opposite angles
    ``a_ij, b_ij``, and ``L[i, i] = -sum_j L[i, j]``.

    Parameters
    ----------
    vertices : (n, 3) float array
    faces : (m, 3) int array
        No triangle of (numerically) zero area: one raises ``ValueError``.

    Returns
    -------
    L : (n, n) scipy.sparse.csr_matrix, float64
        Symmetric, positive semi-definite, ``L @ ones(n) == 0``.

    See Also
    --------
    mass_matrix, robust_laplacian
    igl.cotmatrix : libigl's operator, equal to ``-L``.

    References
    ----------
    .. [1] Pinkall & Polthier, "Computing discrete minimal surfaces and their
       conjugates", Experimental Mathematics 2(1), 1993. doi:10.1080/10586458.1993.10504266

    Examples
    --------
    >>> import numpy as np
    >>> V = np.array([[0., 0, 0], [1, 0, 0], [0, 1, 0]])
    >>> L = cotan_laplacian(V, [[0, 1, 2]])
    >>> L.toarray().round(3)
    array([[ 1. , -0.5, -0.5],
           [-0.5,  0.5,  0. ],
           [-0.5,  0. ,  0.5]])
    """
    v, f = _mesh_arrays(vertices, faces)
    _check_nondegenerate(v, f, "the cotangent Laplacian", ", or use robust_laplacian")
    n = v.shape[0]
    cots = _cotangents(v, f)
    rows, cols, vals = [], [], []
    for i in range(3):
        # the angle at corner i is opposite the edge (i+1, i+2)
        a, b = f[:, (i + 1) % 3], f[:, (i + 2) % 3]
        w = -0.5 * cots[:, i]
        rows += [a, b]
        cols += [b, a]
        vals += [w, w]
    rows = np.concatenate(rows)
    cols = np.concatenate(cols)
    vals = np.concatenate(vals)
    off = sp.coo_matrix((vals, (rows, cols)), shape=(n, n)).tocsr()
    diag = -np.asarray(off.sum(axis=1)).ravel()
    L = (off + sp.diags(diag)).tocsr()
    L.sum_duplicates()
    L.sort_indices()
    return L


def mass_matrix(vertices, faces, *, kind: str = "lumped") -> sp.csr_matrix:
    """Mass (area) matrix of piecewise-linear functions.

    Parameters
    ----------
    vertices : (n, 3) float array
    faces : (m, 3) int array
    kind : {'lumped', 'full'}, default='lumped'
        ``'lumped'``: diagonal, one third of the area of the incident triangles
        (libigl's barycentric mass). ``'full'``: the consistent Galerkin matrix,
        ``area/6`` on the diagonal and ``area/12`` per edge, per triangle.

    Returns
    -------
    M : (n, n) scipy.sparse.csr_matrix, float64
        Symmetric positive definite (semi-definite where a vertex is in no face: its row
        is zero); ``M.sum()`` is the total area for both kinds.

    See Also
    --------
    cotan_laplacian
    igl.massmatrix : libigl's ``MASSMATRIX_TYPE_BARYCENTRIC`` equals ``kind='lumped'``.

    Examples
    --------
    >>> import numpy as np
    >>> V = np.array([[0., 0, 0], [1, 0, 0], [0, 1, 0]])
    >>> mass_matrix(V, [[0, 1, 2]]).diagonal().round(4)
    array([0.1667, 0.1667, 0.1667])
    """
    check_choice(kind, "kind", MASS_KINDS)
    v, f = _mesh_arrays(vertices, faces)
    n = v.shape[0]
    areas = face_areas(v, f)
    if kind == "lumped":
        diag = np.bincount(f.ravel(), weights=np.repeat(areas / 3.0, 3), minlength=n)
        return sp.diags(diag).tocsr()
    rows, cols, vals = [], [], []
    for i in range(3):
        for j in range(3):
            rows.append(f[:, i])
            cols.append(f[:, j])
            vals.append(areas / 6.0 if i == j else areas / 12.0)
    M = sp.coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n)).tocsr()
    M.sum_duplicates()
    M.sort_indices()
    return M


def robust_laplacian(vertices, faces=None, *, mollify_factor: float = 1e-5, n_neighbors: int | None = None):
    """Robust intrinsic-Delaunay Laplacian (Sharp & Crane 2020) for meshes or point clouds.

    A thin wrapper over the optional ``robust-laplacian`` package, with the same sign
    convention as :func:`cotan_laplacian` (positive semi-definite) and a lumped mass.

    Parameters
    ----------
    vertices : (n, 3) float array
    faces : (m, 3) int array or None, default=None
        ``None`` or an empty array builds the point-cloud Laplacian (at least 4 points).
    mollify_factor : float, default=1e-5
        Intrinsic mollification, relative to the mean edge length.
    n_neighbors : int, optional
        Neighbourhood size of the point-cloud variant (ignored for meshes), ``>= 3`` (with 2
        the package fails or returns a wrong operator); default 30, or ``n - 1`` for a cloud
        of 30 points or fewer.

    Returns
    -------
    L : (n, n) scipy.sparse.csr_matrix, float64
    M : (n, n) scipy.sparse.csr_matrix, float64, diagonal

    References
    ----------
    .. [1] Sharp & Crane, "A Laplacian for Nonmanifold Triangle Meshes", SGP 2020.
       doi:10.1111/cgf.14069
    """
    v = check_vertices(vertices)
    f = check_faces(faces, v.shape[0])
    if isinstance(mollify_factor, bool) or not isinstance(mollify_factor, numbers.Real):
        raise TypeError(f"`mollify_factor` must be a float, got {type(mollify_factor).__name__}")
    mollify_factor = float(mollify_factor)
    if not np.isfinite(mollify_factor) or mollify_factor < 0:
        raise ValueError(f"`mollify_factor` must be a finite float >= 0, got {mollify_factor}")
    try:
        import robust_laplacian as rl
    except ImportError as err:
        raise ImportError(
            "laplacian='robust' needs the robust-laplacian package: pip install 'geofmap[robust]'"
        ) from err
    if f.shape[0] == 0:
        if v.shape[0] < 4:
            raise ValueError(f"`vertices` must hold at least 4 points for the point-cloud Laplacian "
                             f"(3 neighbours each), got shape {v.shape}")
        if n_neighbors is None:
            n_neighbors = min(30, v.shape[0] - 1)
        n_neighbors = check_positive_int(n_neighbors, "n_neighbors", minimum=3, maximum=v.shape[0] - 1)
        L, M = rl.point_cloud_laplacian(v, mollify_factor=mollify_factor, n_neighbors=n_neighbors)
    else:
        L, M = rl.mesh_laplacian(v, f.astype(np.int64), mollify_factor=mollify_factor)
    return sp.csr_matrix(L, dtype=np.float64), sp.csr_matrix(M, dtype=np.float64)


def laplacian_and_mass(mesh: Mesh, *, laplacian: str = "cotan", mass: str = "lumped"):
    """``(L, M)`` of a :class:`~geofmap.Mesh` by name.

    Parameters
    ----------
    mesh : Mesh
    laplacian : {'cotan', 'robust'}, default='cotan'
        ``'robust'`` is the only choice for a point cloud.
    mass : {'lumped', 'full'}, default='lumped'
        ``'full'`` is only available with ``laplacian='cotan'``.

    Returns
    -------
    L, M : (n, n) scipy.sparse.csr_matrix
    """
    if not isinstance(mesh, Mesh):
        raise TypeError(f"`mesh` must be a geofmap.Mesh, got {type(mesh).__name__}")
    check_choice(laplacian, "laplacian", LAPLACIANS)
    check_choice(mass, "mass", MASS_KINDS)
    if laplacian == "robust":
        if mass != "lumped":
            raise ValueError("`mass` must be 'lumped' with laplacian='robust' (robust-laplacian builds a lumped mass)")
        return robust_laplacian(mesh.vertices, mesh.faces)
    if mesh.is_point_cloud:
        raise ValueError("`mesh` is a point cloud (no faces): use laplacian='robust'")
    return cotan_laplacian(mesh.vertices, mesh.faces), mass_matrix(mesh.vertices, mesh.faces, kind=mass)


def gradient_operator(vertices, faces) -> sp.csr_matrix:
    """Per-triangle gradient of piecewise-linear functions.

    Parameters
    ----------
    vertices : (n, 3) float array
    faces : (m, 3) int array
        No triangle of (numerically) zero area: one raises ``ValueError``.

    Returns
    -------
    G : (3 m, n) scipy.sparse.csr_matrix
        ``(G @ f).reshape(m, 3)[t]`` is the (constant) gradient of ``f`` on triangle ``t``.
        ``G.T @ diag(repeat(areas, 3)) @ G`` equals :func:`cotan_laplacian`.

    See Also
    --------
    igl.grad : the same operator, rows ordered by coordinate instead of by triangle.
    """
    v, f = _mesh_arrays(vertices, faces)
    _check_nondegenerate(v, f, "the gradient")
    m, n = f.shape[0], v.shape[0]
    e_cross = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    dbl_area = np.linalg.norm(e_cross, axis=1)
    normal = e_cross / dbl_area[:, None]
    rows, cols, vals = [], [], []
    for i in range(3):
        # gradient of the hat function of corner i: (n x e_i) / (2 A), e_i the opposite edge
        e = v[f[:, (i + 2) % 3]] - v[f[:, (i + 1) % 3]]
        g = np.cross(normal, e) / dbl_area[:, None]
        for c in range(3):
            rows.append(3 * np.arange(m) + c)
            cols.append(f[:, i])
            vals.append(g[:, c])
    G = sp.coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(3 * m, n))
    return G.tocsr()


