"""Laplace-Beltrami eigenbases and spectral descriptors.

Conventions (tested in ``tests/test_spectral.py``):

- ``L v = lambda M v`` with ``L`` positive semi-definite: eigenvalues are ``>= 0`` (up to
  round-off) and **ascending**;
- eigenvectors are **M-orthonormal**: ``evecs.T @ M @ evecs = I``;
- the sign of each eigenvector is fixed so that its entry of largest magnitude is
  positive (the first such entry when several tie);
- the same inputs give bit-identical arrays on every call (a seeded start vector).

Symbols: ``n`` vertices, ``k`` eigenpairs, ``p`` descriptor columns.
"""

from __future__ import annotations

import hashlib
import warnings
import zipfile
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.csgraph as csgraph
from scipy.sparse.linalg import ArpackError, ArpackNoConvergence, LinearOperator, eigsh

from geofmap._validation import check_array, check_choice, check_positive_int
from geofmap.laplacian import LAPLACIANS, MASS_KINDS, laplacian_and_mass
from geofmap.mesh import Mesh

__all__ = [
    "SpectralBasis",
    "eigenpairs",
    "laplacian_basis",
    "hks",
    "wks",
    "hks_landmarks",
    "wks_landmarks",
    "normalize_descriptors",
]

#: Bumped whenever a change in the solver could change cached arrays.
_CACHE_VERSION = "geofmap-basis-v2"
_SOLVERS = ("auto", "slicing", "arpack", "dense")
#: ``solver='auto'`` uses slicing from this many eigenpairs on (a lumped mass needed).
_SLICING_MIN_K = 64
#: Below this size (or for k close to n) the dense solver is both exact and fastest.
_DENSE_MAX_N = 400


def _freeze_sparse(M):
    M = sp.csr_matrix(M, dtype=np.float64, copy=True)
    for a in (M.data, M.indices, M.indptr):
        a.flags.writeable = False
    return M


@dataclass(frozen=True, eq=False)
class SpectralBasis:
    """A truncated Laplace-Beltrami eigenbasis (frozen, read-only arrays).

    Parameters
    ----------
    evals : (k,) float array
        Ascending eigenvalues.
    evecs : (n, k) float array
        M-orthonormal eigenvectors, one per column.
    mass : (n, n) sparse matrix
        The mass matrix ``M`` the eigenvectors are orthonormal for.

    Notes
    -----
    ``project(f)`` is the pseudo-inverse ``Phi^+ f = Phi^T M f``; ``reconstruct(c)`` is
    ``Phi c``, so ``reconstruct(project(f))`` is the M-orthogonal projection of ``f`` on the
    span of the basis.
    """

    evals: np.ndarray
    evecs: np.ndarray
    mass: sp.csr_matrix

    def __post_init__(self):
        evals = np.array(check_array(self.evals, "evals", ndim=1), copy=True)
        evecs = np.array(check_array(self.evecs, "evecs", ndim=2), copy=True)
        if evecs.shape[1] != evals.shape[0]:
            raise ValueError(
                f"`evecs` must have shape (n, {evals.shape[0]}) to match `evals`, got {evecs.shape}"
            )
        if not sp.issparse(self.mass):
            raise TypeError(f"`mass` must be a scipy sparse matrix, got {type(self.mass).__name__}")
        if self.mass.shape != (evecs.shape[0], evecs.shape[0]):
            raise ValueError(f"`mass` must have shape ({evecs.shape[0]}, {evecs.shape[0]}), got {self.mass.shape}")
        if evals.size > 1 and np.any(np.diff(evals) < -1e-12 * max(1.0, abs(evals).max())):
            raise ValueError("`evals` must be ascending")
        evals.flags.writeable = False
        evecs.flags.writeable = False
        object.__setattr__(self, "evals", evals)
        object.__setattr__(self, "evecs", evecs)
        object.__setattr__(self, "mass", _freeze_sparse(self.mass))

    @property
    def k(self) -> int:
        """Number of basis functions."""
        return self.evals.shape[0]

    @property
    def n_vertices(self) -> int:
        """Number of vertices ``n``."""
        return self.evecs.shape[0]

    def project(self, values) -> np.ndarray:
        """Spectral coefficients ``Phi^+ f = Phi^T M f``.

        Parameters
        ----------
        values : (n,) or (n, p) float array

        Returns
        -------
        coeffs : (k,) or (k, p) float array
        """
        f = check_array(values, "values", ndim=(1, 2))
        if f.shape[0] != self.n_vertices:
            raise ValueError(f"`values` must have {self.n_vertices} rows (one per vertex), got shape {f.shape}")
        return self.evecs.T @ (self.mass @ f)

    def reconstruct(self, coeffs) -> np.ndarray:
        """Function values ``Phi c`` from spectral coefficients.

        Parameters
        ----------
        coeffs : (k,) or (k, p) float array

        Returns
        -------
        values : (n,) or (n, p) float array
        """
        c = check_array(coeffs, "coeffs", ndim=(1, 2))
        if c.shape[0] != self.k:
            raise ValueError(f"`coeffs` must have {self.k} rows (one per basis function), got shape {c.shape}")
        return self.evecs @ c

    def truncate(self, k: int) -> "SpectralBasis":
        """The first ``k`` eigenpairs, as a new basis."""
        k = check_positive_int(k, "k", maximum=self.k)
        return replace(self, evals=self.evals[:k].copy(), evecs=self.evecs[:, :k].copy())

    def __repr__(self) -> str:
        return f"SpectralBasis(n={self.n_vertices}, k={self.k}, evals=[{self.evals[0]:.4g} .. {self.evals[-1]:.4g}])"


def _is_diagonal(M) -> bool:
    M = sp.coo_matrix(M)
    return bool(np.all(M.row == M.col) or M.nnz == 0)


def _fix_signs(evecs: np.ndarray) -> np.ndarray:
    idx = np.abs(evecs).argmax(axis=0)
    signs = np.sign(evecs[idx, np.arange(evecs.shape[1])])
    signs[signs == 0] = 1.0
    return evecs * signs


class _ShiftedInverse:
    """Factorisation of a sparse SPD matrix ``S``; ``solve(X)`` returns ``S^{-1} X``.

    A sparse Cholesky (``cholespy``, a pip wheel) when installed, SuperLU otherwise.
    """

    def __init__(self, S):
        from geofmap._eigsolve import cholesky_solver

        S = sp.csc_matrix(S)
        self._solve = cholesky_solver(S)
        self.backend = "cholespy" if self._solve is not None else "superlu"
        if self._solve is None:
            from scipy.sparse.linalg import splu

            self._solve = splu(S, permc_spec="MMD_AT_PLUS_A", options={"SymmetricMode": True}).solve

    def solve(self, X):
        return self._solve(np.asarray(X, dtype=np.float64))


def _check_operators(L, M, k):
    for name, A in (("L", L), ("M", M)):
        if not sp.issparse(A):
            raise TypeError(f"`{name}` must be a scipy sparse matrix, got {type(A).__name__}")
        if A.ndim != 2 or A.shape[0] != A.shape[1]:
            raise ValueError(f"`{name}` must be square (n, n), got shape {A.shape}")
    if L.shape != M.shape:
        raise ValueError(f"`L` and `M` must have the same shape, got {L.shape} and {M.shape}")
    n = L.shape[0]
    if n < 2:
        raise ValueError(f"`L` must have at least 2 rows to hold an eigenbasis, got shape {L.shape}")
    k = check_positive_int(k, "k", maximum=n - 1)
    for name, A in (("L", L), ("M", M)):
        if not np.all(np.isfinite(A.data)):
            raise ValueError(f"`{name}` contains NaN or inf entries")
    if np.any(M.diagonal() <= 0):
        raise ValueError("`M` must have a positive diagonal (a mass matrix); got entries <= 0")
    diag = L.diagonal()
    if np.any(diag < 0):
        raise ValueError(f"`L` must be positive semi-definite, but {int(np.sum(diag < 0))} of its diagonal entries "
                         "are negative (libigl's cotmatrix is -L: pass its negation)")
    for name, A in (("L", L), ("M", M)):
        scale = abs(A).max()
        asym = abs(A - A.T).max() if A.nnz else 0.0
        if asym > 1e-8 * scale:
            raise ValueError(f"`{name}` must be symmetric, got max |{name} - {name}^T| = {asym:.3g} against "
                             f"max |{name}| = {scale:.3g}")
    return n, k


def eigenpairs(L, M, k: int, *, seed: int = 0, solver: str = "auto"):
    """The ``k`` smallest eigenpairs of ``L v = lambda M v``.

    Solvers:

    - ``'slicing'`` (the default for a diagonal ``M`` and ``k >= 64``): the symmetric standard form
      ``M^{-1/2} L M^{-1/2}``, cut into slices of about 100 eigenpairs (narrower when a
      slice's Krylov basis would pass 256 MiB), each computed by a block shift-invert
      Lanczos run (sparse Cholesky or symmetric LDL^T factor) and verified by Sylvester's
      law of inertia, so that no eigenvalue is skipped (``geofmap._eigsolve``). On
      5k-vertex FAUST_r shapes, 1.2-1.4x (k = 128) and 1.6-2.0x (k = 200) faster than
      scipy's shift-invert ``eigsh`` in the 2026-12-25 run (one or two BLAS threads; the
      ratio depends on the machine: 2.1-2.4x and 2.9x with one thread on a slower one)
      (``benchmarks/bench_spectral.py``, ``docs/benchmarks.md``).
    - ``'arpack'`` (the default otherwise): shift-invert ARPACK with a
      Cholesky factor of the shifted matrix as the inverse operator, on the standard form
      when ``M`` is diagonal.
    - ``'dense'``: ``scipy.linalg.eigh``; used automatically for small problems.

    If the slicing solver fails (it raises when its inertia counts do not reconcile), a
    ``RuntimeWarning`` says so and ARPACK computes the result. An ARPACK result with repeated
    eigenvalues is checked by an inertia count (single-vector Lanczos can skip copies of a
    highly repeated eigenvalue, e.g. on a mesh of identical components): a miss is recomputed
    densely with a ``RuntimeWarning`` up to 4000 vertices, an error above.

    Parameters
    ----------
    L : (n, n) sparse matrix
        Symmetric positive semi-definite.
    M : (n, n) sparse matrix
        Symmetric positive definite (diagonal for the fast paths).
    k : int
        Number of eigenpairs, ``1 <= k <= n - 1``.
    seed : int, default=0
        Seed of the solvers' random start vectors.
    solver : {'auto', 'slicing', 'arpack', 'dense'}, default='auto'

    Returns
    -------
    evals : (k,) float array
        Ascending.
    evecs : (n, k) float array
        M-orthonormal, sign fixed (largest-magnitude entry positive).

    Raises
    ------
    RuntimeError
        If ARPACK does not converge (the message gives ``n``, ``k`` and the shift), or skips
        eigenpairs above 4000 vertices.

    See Also
    --------
    scipy.sparse.linalg.eigsh, igl.eigs : libigl returns ``(U, S)``, descending.
    """
    n, k = _check_operators(L, M, k)
    check_choice(solver, "solver", _SOLVERS)
    L = sp.csr_matrix(L, dtype=np.float64)
    M = sp.csr_matrix(M, dtype=np.float64)
    diag_mass = _is_diagonal(M)
    if solver == "slicing" and not diag_mass:
        raise ValueError("solver='slicing' needs a diagonal (lumped) `M`")
    if solver == "auto":
        if n <= _DENSE_MAX_N or k >= n - 2:
            solver = "dense"
        else:  # below ~64 pairs slicing has a single slice and ARPACK is faster (bench_spectral.py)
            solver = "slicing" if diag_mass and k >= _SLICING_MIN_K else "arpack"
    if solver == "slicing":
        from geofmap._eigsolve import fast_eigenpairs

        try:
            evals, evecs = fast_eigenpairs(L, M, k, seed=seed)
        except RuntimeError as err:
            warnings.warn(f"the slicing eigensolver failed ({err}); using ARPACK instead", RuntimeWarning,
                          stacklevel=2)
            solver = "arpack"
    if solver == "dense":
        evals, evecs = _dense(L, M, k)
    elif solver == "arpack":
        evals, evecs = _arpack(L, M, k, n, diag_mass, seed)
        missed = _arpack_missed(L, M, evals)
        if missed:
            if n > _DENSE_FALLBACK_N:
                raise RuntimeError(
                    f"ARPACK skipped at least {missed} eigenpair(s) of a repeated eigenvalue below {evals.max():.6g} "
                    f"(n={n}, k={k}; Sylvester's inertia count disagrees), as single-vector Lanczos can on "
                    "meshes of identical components; use solver='slicing' (a lumped M) or 'dense'")
            warnings.warn(f"ARPACK skipped at least {missed} eigenpair(s) of a repeated eigenvalue (n={n}, k={k}); "
                          "using the dense solver instead", RuntimeWarning, stacklevel=2)
            evals, evecs = _dense(L, M, k)
    order = np.argsort(evals, kind="stable")
    evals = _clamp_roundoff(np.ascontiguousarray(evals[order]))
    evecs = np.ascontiguousarray(evecs[:, order])
    return evals, _fix_signs(evecs)


def _clamp_roundoff(evals: np.ndarray, rtol: float = 1e-10) -> np.ndarray:
    """``evals`` with the negative values of round-off size (``|lambda| <= rtol * max |lambda|``,
    the solver's noise on a zero eigenvalue, and ``-0.0``) set to exactly ``+0.0``, so that a PSD
    Laplacian's spectrum is never negative; a larger negative value (an operator that is not
    PSD) is kept. Positive round-off is left as it is."""
    out = np.array(evals, dtype=np.float64, copy=True)
    if out.size:
        tol = rtol * float(np.abs(out).max())
        out[np.signbit(out) & (out >= -tol)] = 0.0  # signbit: -0.0 too
    return out


def _dense(L, M, k):
    return sla.eigh(L.toarray(), M.toarray(), subset_by_index=[0, k - 1])


#: Up to this size a result that ARPACK got wrong is recomputed densely; above, an error.
_DENSE_FALLBACK_N = 4000


def _arpack_missed(L, M, evals) -> int:
    """How many eigenvalues below the top of ``evals`` ARPACK skipped: Sylvester's inertia of
    ``L - x M`` counts the generalized eigenvalues below ``x``, just under the largest
    returned. Only where the result has repeated eigenvalues (where single-vector Lanczos
    can miss copies); 0 otherwise, at no cost."""
    ev = np.sort(np.asarray(evals, dtype=np.float64))
    top = float(ev[-1])
    if ev.size < 2 or top <= 0 or not np.any(np.diff(ev) <= 1e-6 * top):
        return 0
    from geofmap._eigsolve import _count_below

    x = top * (1.0 - 1e-6)
    try:
        below = _count_below(L, x, top, M=M)
    except RuntimeError:  # no inertia to be had (SuperLU pivoted, a singular pivot): the result stands
        return 0
    return max(0, below - int(np.count_nonzero(ev < x)))


def _arpack(L, M, k, n, diag_mass, seed):
    rng = np.random.default_rng(seed)
    v0 = rng.uniform(-1.0, 1.0, n)
    ncv = min(n, max(2 * k + 1, 20) if k < 64 else int(1.5 * k) + 1)
    scale = float(abs(L.diagonal()).mean() / M.diagonal().mean())
    sigma = -1e-5 * scale
    try:
        if diag_mass:
            s = 1.0 / np.sqrt(M.diagonal())
            A = sp.diags(s) @ L @ sp.diags(s)
            A = (A + A.T) * 0.5
            inv = _ShiftedInverse(A - sigma * sp.eye(n))
            op = LinearOperator((n, n), matvec=inv.solve, matmat=inv.solve, dtype=np.float64)
            mu, u = eigsh(op, k=k, which="LM", v0=v0, ncv=ncv)
            return sigma + 1.0 / mu, u * s[:, None]
        inv = _ShiftedInverse(L - sigma * M)
        op = LinearOperator((n, n), matvec=inv.solve, matmat=inv.solve, dtype=np.float64)
        return eigsh(L, k=k, M=M, sigma=sigma, OPinv=op, which="LM", v0=v0, ncv=ncv)
    except (ArpackNoConvergence, ArpackError) as err:
        raise RuntimeError(
            f"the eigensolver did not converge for n={n}, k={k}, shift={sigma:.3g}: {err}. "
            "Check that L is positive semi-definite and M positive definite."
        ) from err


def _n_components(L) -> int:
    return int(csgraph.connected_components(sp.csr_matrix(L) != 0, directed=False)[0])


def _cache_key(mesh, k, laplacian, mass, seed, solver) -> str:
    h = hashlib.sha256()
    h.update(_CACHE_VERSION.encode())
    h.update(f"|{k}|{laplacian}|{mass}|{seed}|{solver}|{mesh.vertices.shape}|{mesh.faces.shape}|".encode())
    h.update(np.ascontiguousarray(mesh.vertices, dtype="<f8").tobytes())
    h.update(np.ascontiguousarray(mesh.faces, dtype="<i8").tobytes())
    return h.hexdigest()


def _load_cached(path: Path, key: str, n: int, k: int):
    try:
        with np.load(path, allow_pickle=False) as z:
            if str(z["key"]) != key:
                return None
            evals, evecs = z["evals"], z["evecs"]
            mass = sp.csr_matrix((z["mass_data"], z["mass_indices"], z["mass_indptr"]), shape=(n, n))
        if evals.shape != (k,) or evecs.shape != (n, k):
            warnings.warn(f"ignoring cache file {path} with unexpected shapes; recomputing", RuntimeWarning,
                          stacklevel=3)
            return None
        return SpectralBasis(evals, evecs, mass)  # checks the arrays (a NaN in a damaged file)
    # a truncated or damaged .npz (a killed copy, a full disk) is a BadZipFile or an EOFError
    except (OSError, KeyError, ValueError, EOFError, zipfile.BadZipFile) as err:
        warnings.warn(f"ignoring unreadable cache file {path} ({err}); recomputing", RuntimeWarning, stacklevel=3)
        return None


def _save_cached(path: Path, key: str, basis: SpectralBasis) -> None:
    from geofmap.io import atomic_write

    M = basis.mass
    atomic_write(
        path,
        lambda fh: np.savez(
            fh, key=np.array(key), evals=basis.evals, evecs=basis.evecs,
            mass_data=M.data, mass_indices=M.indices, mass_indptr=M.indptr,
        ),
    )


def laplacian_basis(
    mesh: Mesh,
    k: int,
    *,
    laplacian: str = "cotan",
    mass: str = "lumped",
    seed: int = 0,
    solver: str = "auto",
    cache_dir=None,
) -> SpectralBasis:
    """The first ``k`` Laplace-Beltrami eigenpairs of a mesh or point cloud.

    Parameters
    ----------
    mesh : Mesh
    k : int
        Number of eigenpairs, ``1 <= k < mesh.n_vertices``.
    laplacian : {'cotan', 'robust'}, default='cotan'
        ``'robust'``: the intrinsic-Delaunay Laplacian of Sharp & Crane (2020), the one the
        Attaiki & Ovsjanikov paper uses; the only choice for point clouds.
    mass : {'lumped', 'full'}, default='lumped'
    seed : int, default=0
        Seed of the eigensolver's start vector.
    solver : {'auto', 'slicing', 'arpack', 'dense'}, default='auto'
        See :func:`eigenpairs`.
    cache_dir : str or os.PathLike, optional
        When given, the basis is stored in ``cache_dir`` as an ``.npz`` (no pickle, written
        atomically) keyed by a SHA-256 of the vertices, faces and every argument, and
        reused on the next call with the same inputs.

    Returns
    -------
    basis : SpectralBasis

    Warns
    -----
    UserWarning
        If the mesh has several connected components (the zero eigenvalue is then
        repeated and the basis mixes the components).

    Examples
    --------
    >>> from geofmap.shapes import icosphere
    >>> basis = laplacian_basis(icosphere(2), 4)
    >>> basis.evals.round(1)  # l (l + 1) for l = 0, 1 on the unit sphere
    array([0., 2., 2., 2.])
    """
    if not isinstance(mesh, Mesh):
        raise TypeError(f"`mesh` must be a geofmap.Mesh, got {type(mesh).__name__}")
    check_choice(laplacian, "laplacian", LAPLACIANS)
    check_choice(mass, "mass", MASS_KINDS)
    check_choice(solver, "solver", _SOLVERS)
    k = check_positive_int(k, "k", maximum=mesh.n_vertices - 1)
    path = key = None
    if cache_dir is not None:
        key = _cache_key(mesh, k, laplacian, mass, seed, solver)
        path = Path(cache_dir) / f"basis-{key[:40]}.npz"
        if path.is_file():
            cached = _load_cached(path, key, mesh.n_vertices, k)
            if cached is not None:
                return cached
    L, M = laplacian_and_mass(mesh, laplacian=laplacian, mass=mass)
    n_comp = _n_components(L)
    if n_comp > 1:
        warnings.warn(
            f"`mesh` has {n_comp} connected components: the eigenvalue 0 is repeated {n_comp} times "
            "and the basis mixes the components", UserWarning, stacklevel=2,
        )
    evals, evecs = eigenpairs(L, M, k, seed=seed, solver=solver)
    basis = SpectralBasis(evals, evecs, M)
    if path is not None:
        _save_cached(path, key, basis)
    return basis


def _check_basis(basis):
    if not isinstance(basis, SpectralBasis):
        raise TypeError(f"`basis` must be a geofmap.spectral.SpectralBasis, got {type(basis).__name__}")


def _positive_evals(basis):
    """Indices of the eigenvalues treated as non-zero (relative threshold)."""
    ev = basis.evals
    keep = ev > 1e-8 * max(abs(ev).max(), 1e-300)
    if keep.sum() < 2:
        raise ValueError("`basis` needs at least two non-zero eigenvalues for automatic scales; use a larger k")
    return np.flatnonzero(keep)


def _check_scales(values, name):
    v = check_array(values, name, ndim=1)
    if v.size == 0:
        raise ValueError(f"`{name}` must not be empty")
    return v


def hks(basis: SpectralBasis, times=None, *, n_times: int = 16) -> np.ndarray:
    """Heat kernel signature (Sun, Ovsjanikov & Guibas 2009).

    ``HKS(x, t) = sum_i exp(-t lambda_i) phi_i(x)^2``.

    Parameters
    ----------
    basis : SpectralBasis
    times : (p,) float array, optional
        Diffusion times. By default ``n_times`` log-spaced times in
        ``[4 ln 10 / lambda_max, 4 ln 10 / lambda_min]`` (``lambda_min``: the first
        non-zero eigenvalue), the choice of the original paper.
    n_times : int, default=16

    Returns
    -------
    descr : (n, p) float array

    References
    ----------
    .. [1] Sun, Ovsjanikov & Guibas, "A concise and provably informative multi-scale
       signature based on heat diffusion", SGP 2009. doi:10.1111/j.1467-8659.2009.01515.x
    """
    _check_basis(basis)
    return (basis.evecs**2) @ _hks_weights(basis, times, n_times)


def _hks_weights(basis, times, n_times):
    """(k, p) weights ``exp(-t_j lambda_i)``, with the automatic times of :func:`hks`."""
    if times is None:
        n_times = check_positive_int(n_times, "n_times")
        ev = basis.evals[_positive_evals(basis)]
        times = np.geomspace(4 * np.log(10) / ev[-1], 4 * np.log(10) / ev[0], n_times)
    times = _check_scales(times, "times")
    if np.any(times <= 0):
        raise ValueError(f"`times` must be > 0, got min {times.min()}")
    return np.exp(-np.outer(np.clip(basis.evals, 0, None), times))


def hks_landmarks(basis: SpectralBasis, landmarks, times=None, *, n_times: int = 16) -> np.ndarray:
    """Heat kernel maps centred at landmarks: ``sum_i exp(-t lambda_i) phi_i(x) phi_i(l)``.

    Parameters
    ----------
    basis : SpectralBasis
    landmarks : (q,) int array
        Vertex indices.
    times : (p,) float array, optional
        As in :func:`hks`.
    n_times : int, default=16

    Returns
    -------
    descr : (n, q * p) float array
        Column ``j * p + t`` is landmark ``j`` at time ``t``.
    """
    _check_basis(basis)
    lm = _check_landmarks(landmarks, basis.n_vertices)
    return _landmark_descr(basis, lm, _hks_weights(basis, times, n_times))


def _check_landmarks(landmarks, n):
    from geofmap._validation import check_p2p

    lm = check_p2p(landmarks, n, name="landmarks")
    if lm.size == 0:
        raise ValueError("`landmarks` must hold at least one vertex index")
    return lm


def _landmark_descr(basis, lm, coefs):
    phi_l = basis.evecs[lm]  # (q, k)
    # (n, k) x (k, q, p): weight each eigenfunction by phi_i(l) * coef_i(t)
    w = phi_l.T[:, :, None] * coefs[:, None, :]  # (k, q, p)
    return basis.evecs @ w.reshape(basis.k, -1)


def _wks_weights(basis, energies, n_energies, sigma):
    idx = _positive_evals(basis)
    log_ev = np.log(basis.evals[idx])
    if energies is None:
        n_energies = check_positive_int(n_energies, "n_energies")
        e_min, e_max = log_ev[0], log_ev[-1]
        default_sigma = sigma is None
        if default_sigma:
            sigma = 7.0 * (e_max - e_min) / n_energies
        lo, hi = e_min + 2 * sigma, e_max - 2 * sigma
        if e_max > e_min and (lo > hi or (hi - lo <= 1e-9 * (e_max - e_min) and n_energies > 1)):
            # the 2-sigma insets from both ends would cross: energies reversed, or all alike
            if default_sigma:
                raise ValueError(
                    f"`n_energies` = {n_energies} is too few for the default sigma = 7 (log lambda_max - "
                    "log lambda_min) / n_energies: the energies, inset by 2 sigma from each end of the log "
                    "spectrum, would cross; use n_energies > 28, or give `sigma` or `energies`")
            raise ValueError(
                f"`sigma` = {sigma} is too large for the log spectrum [{e_min:.4g}, {e_max:.4g}]: the energies, "
                f"inset by 2 sigma from each end, would cross; use sigma < {(e_max - e_min) / 4:.4g}, "
                "or give `energies`")
        energies = np.linspace(lo, hi, n_energies)
    energies = _check_scales(energies, "energies")
    if sigma is None:
        span = energies.max() - energies.min()
        sigma = 7.0 * span / max(energies.size, 1) if span > 0 else 1.0
    sigma = float(sigma)
    if not np.isfinite(sigma) or sigma <= 0:
        raise ValueError(f"`sigma` must be a finite float > 0, got {sigma}")
    g = np.exp(-((energies[None, :] - log_ev[:, None]) ** 2) / (2 * sigma**2))  # (k', p)
    g = g / g.sum(axis=0, keepdims=True)
    coefs = np.zeros((basis.k, energies.size))
    coefs[idx] = g
    return coefs


def wks(basis: SpectralBasis, energies=None, *, n_energies: int = 100, sigma: float | None = None) -> np.ndarray:
    """Wave kernel signature (Aubry, Schlickewei & Cremers 2011).

    ``WKS(x, e) = sum_i phi_i(x)^2 g_i(e) / sum_i g_i(e)``, with
    ``g_i(e) = exp(-(e - log lambda_i)^2 / (2 sigma^2))`` over the non-zero eigenvalues.

    Parameters
    ----------
    basis : SpectralBasis
    energies : (p,) float array, optional
        Log-energies. By default ``n_energies`` values evenly spaced in
        ``[log lambda_min + 2 sigma, log lambda_max - 2 sigma]`` (pyFM's range); an
        interval that this inset would empty or reverse is refused (with the default sigma:
        ``n_energies <= 28``).
    n_energies : int, default=100
    sigma : float, optional
        Gaussian width; by default ``7 (log lambda_max - log lambda_min) / n_energies``.

    Returns
    -------
    descr : (n, p) float array

    References
    ----------
    .. [1] Aubry, Schlickewei & Cremers, "The wave kernel signature: A quantum mechanical
       approach to shape analysis", ICCV Workshops 2011. doi:10.1109/ICCVW.2011.6130444
    """
    _check_basis(basis)
    coefs = _wks_weights(basis, energies, n_energies, sigma)
    return (basis.evecs**2) @ coefs


def wks_landmarks(basis: SpectralBasis, landmarks, energies=None, *, n_energies: int = 100,
                  sigma: float | None = None) -> np.ndarray:
    """Wave kernel maps centred at landmarks (the landmark variant of :func:`wks`).

    Returns
    -------
    descr : (n, q * p) float array
        Column ``j * p + e`` is landmark ``j`` at energy ``e``.
    """
    _check_basis(basis)
    lm = _check_landmarks(landmarks, basis.n_vertices)
    coefs = _wks_weights(basis, energies, n_energies, sigma)
    return _landmark_descr(basis, lm, coefs)


def normalize_descriptors(descr, basis: SpectralBasis) -> np.ndarray:
    """Scale every descriptor column to unit M-norm (``f^T M f = 1``).

    Parameters
    ----------
    descr : (n, p) float array
    basis : SpectralBasis
        Supplies the mass matrix.

    Returns
    -------
    descr : (n, p) float array
    """
    _check_basis(basis)
    d = check_array(descr, "descr", ndim=2)
    if d.shape[0] != basis.n_vertices:
        raise ValueError(f"`descr` must have {basis.n_vertices} rows, got shape {d.shape}")
    norms = np.sqrt(np.einsum("ij,ij->j", d, basis.mass @ d))
    if np.any(norms == 0):
        raise ValueError(f"`descr` has {int((norms == 0).sum())} all-zero column(s), which cannot be normalised")
    return d / norms
