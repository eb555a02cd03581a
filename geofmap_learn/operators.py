"""Per-shape operators as torch tensors (layer 1 of geofmap_learn).

Everything is computed by :mod:`geofmap` (mass, Laplace-Beltrami eigenpairs) or from its
meshes (vertex normals, tangent frames and the gradient operators DiffusionNet needs);
nothing here reimplements the core. A shape is first centred and scaled to unit area, so
that diffusion times and temperatures mean the same on every shape; the scale is kept in
:attr:`Operators.scale`.

Caching: the eigenbasis goes through the core's cache (``laplacian_basis(...,
cache_dir=...)``, ``.npz``, SHA-256 keyed, atomic); the gradient operators are stored
beside it the same way. No pickle anywhere.

Batching: :func:`pad_operators` stacks the operators of shapes of different sizes into
zero-padded tensors with a validity mask; a padded vertex has zero mass, so projections
``Phi^T M f`` ignore it.
"""

from __future__ import annotations

import hashlib
import io as _io
import warnings
import weakref
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np
import scipy.sparse as sp
import torch

from geofmap._validation import check_positive_int
from geofmap.io import atomic_write
from geofmap.mesh import Mesh, face_areas, face_normals
from geofmap.spectral import SpectralBasis, laplacian_basis

__all__ = ["Operators", "compute_operators", "sparse_mm", "normalize_mesh", "tangent_gradients", "pad_operators",
           "PaddedOperators", "core_basis"]

_GRAD_CACHE_VERSION = 1


def _check_float_dtype(dtype, name: str = "dtype"):
    if not isinstance(dtype, torch.dtype) or not dtype.is_floating_point:
        raise TypeError(f"`{name}` must be a floating torch dtype (e.g. torch.float32), got {dtype!r}")
    return dtype


def normalize_mesh(mesh: Mesh) -> tuple[Mesh, np.ndarray, float]:
    """Centre a mesh (area-weighted for meshes, mean for point clouds) and scale it to unit area.

    Point clouds (no faces) are scaled to unit mean distance to their centre instead.

    Returns
    -------
    mesh : Mesh
        The normalised mesh, same faces.
    center : (3,) float array
    scale : float
        ``normalised = (vertices - center) * scale``.
    """
    if not isinstance(mesh, Mesh):
        raise TypeError(f"`mesh` must be a geofmap.Mesh, got {type(mesh).__name__}")
    v = mesh.vertices
    if mesh.n_faces:
        a = face_areas(v, mesh.faces)
        center = (a[:, None] * v[mesh.faces].mean(axis=1)).sum(axis=0) / a.sum()
        scale = 1.0 / np.sqrt(a.sum())
    else:
        center = v.mean(axis=0)
        scale = 1.0 / max(np.linalg.norm(v - center, axis=1).mean(), np.finfo(float).tiny)
    return Mesh((v - center) * scale, mesh.faces), center, float(scale)


def _vertex_normals(mesh: Mesh, neighbors: np.ndarray | None) -> np.ndarray:
    v = mesh.vertices
    if mesh.n_faces:
        fn = face_normals(v, mesh.faces) * face_areas(v, mesh.faces)[:, None]
        normals = np.zeros_like(v)
        for c in range(3):
            np.add.at(normals, mesh.faces[:, c], fn)
    else:  # PCA normal of the k nearest neighbours: the least-variance direction
        nb = v[neighbors] - v[neighbors].mean(axis=1, keepdims=True)
        cov = np.einsum("nki,nkj->nij", nb, nb)
        normals = np.linalg.eigh(cov)[1][:, :, 0]
    norm = np.linalg.norm(normals, axis=1, keepdims=True)
    bad = norm[:, 0] < 1e-12
    normals[bad] = [0.0, 0.0, 1.0]
    norm[bad] = 1.0
    return normals / norm


def _tangent_frames(normals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    # a deterministic first axis: the coordinate axis least aligned with the normal, projected
    helper = np.eye(3)[np.argmin(np.abs(normals), axis=1)]
    x = helper - np.einsum("ij,ij->i", helper, normals)[:, None] * normals
    x /= np.linalg.norm(x, axis=1, keepdims=True)
    return x, np.cross(normals, x)


def _neighbor_edges(mesh: Mesh, n_neighbors: int):
    """Directed edges (i, j), j a neighbour of i: the mesh 1-ring, or k-NN for point clouds."""
    n = mesh.n_vertices
    if mesh.n_faces:
        f = mesh.faces
        i = np.concatenate([f[:, 0], f[:, 1], f[:, 2], f[:, 1], f[:, 2], f[:, 0]])
        j = np.concatenate([f[:, 1], f[:, 2], f[:, 0], f[:, 0], f[:, 1], f[:, 2]])
        adj = sp.coo_matrix((np.ones(i.size), (i, j)), shape=(n, n)).tocsr()
        adj.sum_duplicates()
        adj = adj.tocoo()
        return adj.row.astype(np.int64), adj.col.astype(np.int64), None
    from scipy.spatial import cKDTree

    k = min(n_neighbors + 1, n)
    idx = cKDTree(mesh.vertices).query(mesh.vertices, k=k)[1]
    rows = np.repeat(np.arange(n), k - 1)
    return rows, idx[:, 1:].reshape(-1).astype(np.int64), idx


def tangent_gradients(mesh: Mesh, *, n_neighbors: int = 30, regularization: float = 1e-8):
    """Vertex gradient operators in per-vertex tangent frames (as DiffusionNet uses them).

    At vertex ``i`` with unit normal ``n_i`` and tangent frame ``(x_i, y_i)``, the gradient of
    a function ``f`` is the least-squares fit ``g = argmin sum_j (f_j - f_i - g . e_ij)^2``
    over the neighbours ``j`` (mesh 1-ring, or the ``n_neighbors`` nearest points of a point
    cloud), ``e_ij`` the edge projected on the tangent plane in frame coordinates.

    Parameters
    ----------
    mesh : Mesh
    n_neighbors : int, default=30
        Neighbourhood size for point clouds (ignored for meshes).
    regularization : float, default=1e-8
        Ridge added to each 2 x 2 normal matrix (relative to its trace).

    Returns
    -------
    grad_x, grad_y : (n, n) scipy.sparse.csr_matrix
        ``grad_x @ f`` and ``grad_y @ f`` are the frame coordinates of the gradient.
    frames : (n, 3, 3) float array
        Rows ``x_i, y_i, n_i`` per vertex.

    Notes
    -----
    Exact for linear functions on a flat patch: for ``f = a . p`` the result is the
    tangential part of ``a`` (tested); on a curved surface it is first-order accurate.
    The frame choice is arbitrary; DiffusionNet's gradient features are invariant to it.
    """
    n_neighbors = check_positive_int(n_neighbors, "n_neighbors", minimum=2)  # a 2-D fit needs 2 neighbours
    v = mesh.vertices
    n = mesh.n_vertices
    rows, cols, knn = _neighbor_edges(mesh, n_neighbors)
    normals = _vertex_normals(mesh, knn)
    fx, fy = _tangent_frames(normals)
    e = v[cols] - v[rows]
    a = np.einsum("ij,ij->i", e, fx[rows])
    b = np.einsum("ij,ij->i", e, fy[rows])
    saa = np.bincount(rows, a * a, minlength=n)
    sab = np.bincount(rows, a * b, minlength=n)
    sbb = np.bincount(rows, b * b, minlength=n)
    ridge = regularization * (saa + sbb) + np.finfo(float).tiny
    saa, sbb = saa + ridge, sbb + ridge
    det = saa * sbb - sab * sab
    # (E^T E)^-1 E^T: coefficient of f_j - f_i in each gradient coordinate
    wx = (sbb[rows] * a - sab[rows] * b) / det[rows]
    wy = (saa[rows] * b - sab[rows] * a) / det[rows]
    diag_x = -np.bincount(rows, wx, minlength=n)
    diag_y = -np.bincount(rows, wy, minlength=n)
    ar = np.arange(n)
    gx = sp.coo_matrix((np.concatenate([wx, diag_x]), (np.concatenate([rows, ar]), np.concatenate([cols, ar]))),
                       shape=(n, n)).tocsr()
    gy = sp.coo_matrix((np.concatenate([wy, diag_y]), (np.concatenate([rows, ar]), np.concatenate([cols, ar]))),
                       shape=(n, n)).tocsr()
    return gx, gy, np.stack([fx, fy, normals], axis=1)


def _sparse_to_torch(S: sp.spmatrix, dtype) -> torch.Tensor:
    S = S.tocoo()
    idx = torch.from_numpy(np.vstack([S.row, S.col]).astype(np.int64))
    return torch.sparse_coo_tensor(idx, torch.from_numpy(S.data).to(dtype), S.shape, check_invariants=True).coalesce()


_CSR_PAIRS: dict = {}  # id(A) -> (weak reference to A, (A CSR, A^T CSR)); entries leave with A


def _csr_pair(A: torch.Tensor):
    """``(A, A^T)`` in CSR layout, built once per sparse tensor object ``A`` (kept while ``A``
    lives; a new view such as ``A.t()`` or ``A.coalesce()`` is a new object and converts
    again, and an in-place change of ``A`` is not seen).

    Keyed by identity: a ``WeakKeyDictionary`` would compare tensors with ``==``."""
    if A.requires_grad:
        raise ValueError("sparse_mm: `A` requires grad, but no gradient flows to the operator; pass A.detach()")
    entry = _CSR_PAIRS.get(id(A))
    if entry is not None and entry[0]() is A:
        return entry[1]
    with warnings.catch_warnings(), torch.no_grad():  # "sparse CSR support is in beta": these products are stable
        warnings.simplefilter("ignore", UserWarning)
        coo = A.coalesce() if A.layout == torch.sparse_coo else A.to_sparse_coo().coalesce()
        pair = (coo.to_sparse_csr(), coo.t().coalesce().to_sparse_csr())
    _CSR_PAIRS[id(A)] = (weakref.ref(A), pair)
    weakref.finalize(A, _CSR_PAIRS.pop, id(A), None)
    return pair


class _CSRMatmul(torch.autograd.Function):
    """``a @ x`` for a constant CSR ``a`` whose transpose ``at`` is given: the backward is
    ``at @ grad``, itself a product of this kind (so it is differentiable again)."""

    @staticmethod
    def forward(ctx, a, at, x):
        ctx.pair = (a, at)
        return a @ x

    @staticmethod
    def backward(ctx, grad):
        a, at = ctx.pair
        return None, None, _CSRMatmul.apply(at, a, grad) if ctx.needs_input_grad[2] else None


def sparse_mm(A: torch.Tensor, x: torch.Tensor, *, transpose: bool = False) -> torch.Tensor:
    """``A @ x`` (or ``A^T @ x``) for a constant sparse operator ``A`` and a dense ``x``.

    Equal to ``torch.sparse.mm(A, x)`` (tested) and faster on CPU, forward and backward
    (a DiffusionNet training step 0.74 times as long, docs/learn.md): ``A`` and ``A^T`` are
    converted to CSR once per tensor (cached while it lives) and the backward multiplies by
    the stored transpose instead of transposing a COO tensor each time. ``A`` is a constant
    (the operators of a shape): an ``A`` that requires grad is refused, since no gradient
    would reach it.

    Parameters
    ----------
    A : (n, m) sparse float tensor
        COO or CSR.
    x : (m, c) float tensor, or (n, c) with ``transpose=True``
    transpose : bool, default=False
        Multiply by ``A^T`` instead of ``A``.

    Returns
    -------
    (n, c) float tensor, or (m, c) with ``transpose=True``
        Differentiable in ``x`` (to any order).

    Examples
    --------
    >>> import torch
    >>> A = torch.tensor([[0.0, 2.0], [1.0, 0.0]]).to_sparse()
    >>> sparse_mm(A, torch.tensor([[1.0], [3.0]])).flatten().tolist()
    [6.0, 1.0]
    >>> sparse_mm(A, torch.tensor([[1.0], [3.0]]), transpose=True).flatten().tolist()
    [3.0, 2.0]
    """
    a, at = _csr_pair(A)
    if transpose:
        a, at = at, a
    return _CSRMatmul.apply(a, at, x)


@dataclass(frozen=True, eq=False)
class Operators:
    """The torch operators of one (normalised) shape.

    Attributes
    ----------
    vertices : (n, 3) float tensor
        Centred, unit-area vertices (the network's ``xyz`` input).
    faces : (m, 3) int64 tensor
        Empty ``(0, 3)`` for a point cloud.
    mass : (n,) float tensor
        Lumped (diagonal) mass of the normalised shape; sums to 1 on a mesh.
    evals : (k,) float tensor
        Ascending eigenvalues of the normalised shape.
    evecs : (n, k) float tensor
        Mass-orthonormal eigenvectors.
    grad_x, grad_y : (n, n) sparse float tensors or None
        Tangent-frame gradient operators (see :func:`tangent_gradients`).
    scale : float
        ``vertices = (original - center) * scale``.
    """

    vertices: torch.Tensor
    faces: torch.Tensor
    mass: torch.Tensor
    evals: torch.Tensor
    evecs: torch.Tensor
    grad_x: torch.Tensor | None = None
    grad_y: torch.Tensor | None = None
    scale: float = 1.0

    def __post_init__(self):
        n = self.vertices.shape[0]
        if self.vertices.ndim != 2 or self.vertices.shape[1] != 3:
            raise ValueError(f"`vertices` must have shape (n, 3), got {tuple(self.vertices.shape)}")
        if self.mass.shape != (n,):
            raise ValueError(f"`mass` must have shape ({n},) to match `vertices`, got {tuple(self.mass.shape)}")
        if self.evecs.ndim != 2 or self.evecs.shape[0] != n:
            raise ValueError(f"`evecs` must have shape ({n}, k) to match `vertices`, got {tuple(self.evecs.shape)}")
        if self.evals.shape != (self.evecs.shape[1],):
            raise ValueError(f"`evals` must have shape ({self.evecs.shape[1]},) to match `evecs`, "
                             f"got {tuple(self.evals.shape)}")
        if self.faces.ndim != 2 or self.faces.shape[1] != 3:
            raise ValueError(f"`faces` must have shape (m, 3), got {tuple(self.faces.shape)}")
        for name in ("grad_x", "grad_y"):
            g = getattr(self, name)
            if g is not None and tuple(g.shape) != (n, n):
                raise ValueError(f"`{name}` must have shape ({n}, {n}), got {tuple(g.shape)}")
        if (self.grad_x is None) != (self.grad_y is None):
            raise ValueError("`grad_x` and `grad_y` must be given together (or both None)")

    @property
    def n_vertices(self) -> int:
        """Number of vertices ``n``."""
        return self.vertices.shape[0]

    @property
    def k(self) -> int:
        """Number of eigenpairs."""
        return self.evals.shape[0]

    @property
    def has_gradients(self) -> bool:
        """Whether the gradient operators are present (DiffusionNet needs them)."""
        return self.grad_x is not None

    def to(self, device=None, dtype=None) -> "Operators":
        """A copy on another device and/or floating dtype (faces stay int64)."""
        if dtype is not None:
            _check_float_dtype(dtype)
        kw = {}
        for f in fields(self):
            val = getattr(self, f.name)
            if isinstance(val, torch.Tensor):
                val = val.to(device=device, dtype=dtype if val.is_floating_point() else None)
            kw[f.name] = val
        return Operators(**kw)

    def project(self, values: torch.Tensor, k: int | None = None) -> torch.Tensor:
        """Spectral coefficients ``Phi_k^T M values``: ``(n, c)`` -> ``(k, c)``."""
        from geofmap_learn.functional import spectral_project

        evecs = self.evecs if k is None else self.evecs[:, :check_positive_int(k, "k", maximum=self.k)]
        return spectral_project(values, evecs, self.mass)

    def __repr__(self) -> str:
        return (f"Operators(n_vertices={self.n_vertices}, n_faces={self.faces.shape[0]}, k={self.k}, "
                f"gradients={self.has_gradients})")


def core_basis(ops: Operators, k: int | None = None) -> SpectralBasis:
    """The :class:`geofmap.spectral.SpectralBasis` (float64) of a shape's first ``k`` eigenpairs."""
    k = ops.k if k is None else check_positive_int(k, "k", maximum=ops.k)  # [:k] would clip it
    return SpectralBasis(ops.evals[:k].double().cpu().numpy(), ops.evecs[:, :k].double().cpu().numpy(),
                         sp.diags(ops.mass.double().cpu().numpy()).tocsr())


def _grad_cache_path(cache_dir, mesh: Mesh, n_neighbors: int) -> tuple[Path, str]:
    h = hashlib.sha256()
    h.update(f"geofmap_learn-grad-v{_GRAD_CACHE_VERSION}-{n_neighbors}".encode())
    h.update(np.ascontiguousarray(mesh.vertices, dtype=np.float64).tobytes())
    h.update(np.ascontiguousarray(mesh.faces, dtype=np.int64).tobytes())
    key = h.hexdigest()
    return Path(cache_dir) / f"grad-{key[:40]}.npz", key


def _load_grads(path: Path, key: str, n: int):
    import warnings

    try:
        with np.load(path, allow_pickle=False) as z:
            if str(z["key"]) != key:
                return None
            out = []
            for name in ("gx", "gy"):
                S = sp.csr_matrix((z[f"{name}_data"], z[f"{name}_indices"], z[f"{name}_indptr"]), shape=(n, n))
                out.append(S)
            return out
    except Exception as exc:  # corrupt or truncated file: recompute, never crash
        warnings.warn(f"ignoring unreadable gradient cache {path} ({exc}); recomputing", UserWarning, stacklevel=3)
        return None


def _save_grads(path: Path, key: str, gx, gy) -> None:
    buf = _io.BytesIO()
    np.savez(buf, key=np.array(key), gx_data=gx.data, gx_indices=gx.indices, gx_indptr=gx.indptr,
             gy_data=gy.data, gy_indices=gy.indices, gy_indptr=gy.indptr)
    atomic_write(path, lambda fh: fh.write(buf.getvalue()))


def compute_operators(mesh: Mesh, *, k: int = 128, laplacian: str | None = None, gradients: bool = True,
                      n_neighbors: int = 30, cache_dir=None, seed: int = 0, dtype=torch.float32) -> Operators:
    """Operators of one shape for the networks and the fmap layer.

    Parameters
    ----------
    mesh : Mesh
        A mesh or a point cloud (no faces).
    k : int, default=128
        Eigenpairs (128 for diffusion and smoothing; the fmap uses the first 30).
    laplacian : {'cotan', 'robust'}, optional
        Default: ``'cotan'`` for meshes, ``'robust'`` (the only choice) for point clouds.
    gradients : bool, default=True
        Compute the tangent-frame gradient operators (DiffusionNet needs them).
    n_neighbors : int, default=30
        Point-cloud neighbourhood of the gradients.
    cache_dir : str or os.PathLike, optional
        Store and reuse the basis and gradients there (``.npz``, atomic, no pickle).
    seed : int, default=0
        Eigensolver seed.
    dtype : torch.dtype, default=torch.float32

    Returns
    -------
    ops : Operators
    """
    _check_float_dtype(dtype)
    norm_mesh, _, scale = normalize_mesh(mesh)
    if laplacian is None:
        laplacian = "cotan" if mesh.n_faces else "robust"
    if k >= mesh.n_vertices:
        raise ValueError(f"`k` must be < the number of vertices ({mesh.n_vertices}), got {k}")
    basis = laplacian_basis(norm_mesh, k, laplacian=laplacian, mass="lumped", seed=seed, cache_dir=cache_dir)
    gx = gy = None
    if gradients:
        grads = None
        if cache_dir is not None:
            path, key = _grad_cache_path(cache_dir, norm_mesh, n_neighbors)
            if path.is_file():
                grads = _load_grads(path, key, mesh.n_vertices)
        if grads is None:
            g1, g2, _ = tangent_gradients(norm_mesh, n_neighbors=n_neighbors)
            grads = [g1, g2]
            if cache_dir is not None:
                _save_grads(path, key, g1, g2)
        gx, gy = (_sparse_to_torch(g, dtype) for g in grads)
    return Operators(
        vertices=torch.tensor(norm_mesh.vertices, dtype=dtype),
        faces=torch.tensor(np.asarray(norm_mesh.faces, dtype=np.int64).reshape(-1, 3)),
        mass=torch.tensor(basis.mass.diagonal(), dtype=dtype),
        evals=torch.tensor(basis.evals, dtype=dtype),
        evecs=torch.tensor(basis.evecs, dtype=dtype),
        grad_x=gx,
        grad_y=gy,
        scale=scale,
    )


@dataclass(frozen=True, eq=False)
class PaddedOperators:
    """Operators of several shapes, zero-padded to the largest ``n``.

    Attributes
    ----------
    mass : (B, n_max) float tensor
        Zero on padded vertices.
    evals : (B, k) float tensor
    evecs : (B, n_max, k) float tensor
        Zero rows on padded vertices.
    valid : (B, n_max) bool tensor
    n_vertices : tuple of int
    """

    mass: torch.Tensor
    evals: torch.Tensor
    evecs: torch.Tensor
    valid: torch.Tensor
    n_vertices: tuple

    def pad(self, values: list) -> torch.Tensor:
        """Stack per-shape ``(n_b, c)`` tensors into ``(B, n_max, c)`` with zero padding."""
        if len(values) != len(self.n_vertices):
            raise ValueError(f"`values` must hold {len(self.n_vertices)} tensors, got {len(values)}")
        n_max = self.valid.shape[1]
        out = []
        for b, (val, n) in enumerate(zip(values, self.n_vertices)):
            if val.shape[0] != n:
                raise ValueError(f"`values[{b}]` must have {n} rows, got shape {tuple(val.shape)}")
            out.append(torch.nn.functional.pad(val, (0, 0, 0, n_max - n)))
        return torch.stack(out)


def pad_operators(ops: list, k: int | None = None) -> PaddedOperators:
    """Zero-pad the mass and eigenvectors of shapes of different sizes into batched tensors.

    Parameters
    ----------
    ops : list of Operators
    k : int, optional
        Keep the first ``k`` eigenpairs (default: the smallest ``k`` among the shapes).
    """
    if not ops or not all(isinstance(o, Operators) for o in ops):
        raise TypeError("`ops` must be a non-empty list of Operators")
    k_min = min(o.k for o in ops)
    k = k_min if k is None else check_positive_int(k, "k")
    if k > k_min:
        raise ValueError(f"`k` must be <= {k_min} (the smallest basis in `ops`), got {k}")
    n_max = max(o.n_vertices for o in ops)
    F = torch.nn.functional
    mass = torch.stack([F.pad(o.mass, (0, n_max - o.n_vertices)) for o in ops])
    evecs = torch.stack([F.pad(o.evecs[:, :k], (0, 0, 0, n_max - o.n_vertices)) for o in ops])
    evals = torch.stack([o.evals[:k] for o in ops])
    valid = torch.stack([torch.arange(n_max, device=o.mass.device) < o.n_vertices for o in ops])
    return PaddedOperators(mass, evals, evecs, valid, tuple(o.n_vertices for o in ops))
