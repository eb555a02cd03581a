"""Fast exact eigensolver for the low end of a Laplace-Beltrami spectrum.

``fast_eigenpairs(L, M, k)`` computes the ``k`` smallest eigenpairs of ``L v = lambda M v``
for a sparse symmetric positive semi-definite ``L`` and a diagonal positive ``M`` (a
lumped mass matrix) by *spectrum slicing*:

1. The problem is put in the symmetric standard form ``A = M^{-1/2} L M^{-1/2}``.
2. The wanted part of the spectrum is cut into a few slices.  Each slice is computed by a
   *block* shift-invert Lanczos run (full reorthogonalisation in BLAS-3, no restart)
   around a shift inside the slice: the bottom slice uses a shift just below zero and
   a sparse Cholesky factor (``cholespy`` when installed, SuperLU otherwise), the other
   slices an interior shift and a symmetric, non-pivoted SuperLU factorisation
   ``P^T (A - tau I) P = L D L^T``.  Small Krylov bases keep the ``O(n N^2)``
   orthogonalisation cost low; the blocks make multiple eigenvalues (symmetric shapes)
   come out together and let the sparse triangular solves work on several vectors at
   once.
3. Slices are separated at points ``x`` chosen in the middle of clear gaps of the
   computed spectrum, and each slice is *verified* with Sylvester's law of inertia: the
   number of negative pivots of an ``L D L^T`` factorisation of ``A - x I`` is the
   number of eigenvalues below ``x``.  A slice whose count does not match is computed
   again, deflated against the pairs already found and with a larger block, so
   eigenvalues missed by the Krylov run (e.g. of a multiplicity above the block size)
   are recovered; the solver raises if it cannot reconcile the counts.

The result is exact to the Lanczos tolerance (eigenvalue errors ~1e-13 relative, residual
checked explicitly at the end) and deterministic for a given ``seed``.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
from scipy.sparse.linalg import splu

__all__ = ["fast_eigenpairs"]

#: Below this size a dense symmetric eigensolver is used.
_DENSE_MAX_N = 500
#: Relative Lanczos tolerance on ``||(A - tau)^{-1} y - theta y|| / |theta|``.
_TOL = 1e-10
#: Target number of eigenpairs per slice (``k / _SLICE_TARGET`` rounded is the number of
#: slices).  Fewer, wider slices win on 5k-vertex meshes: every interior slice costs an
#: ``L D L^T`` factorisation, which outweighs the larger Krylov basis
#: (``benchmarks/tune_slices.py``, output in ``benchmarks/results/tune_slices.md``: at
#: k = 128 one slice is 11-15 % faster than two single-threaded, at k = 200 two are faster
#: than four).
_SLICE_TARGET = 100
#: Memory bound of one slice's Krylov basis (bytes, about ``2.6 * width * n * 8``): very
#: large meshes get narrower slices so the basis stays below it.
_KRYLOV_BYTES = 256 * 2**20
#: Block size of the block Lanczos runs (>= the largest expected multiplicity).
_BLOCK = 8
#: Smaller block for small windows (less start-up overhead).
_SMALL_BLOCK = 4
_SMALL_WIDTH = 40


# --------------------------------------------------------------------------- factorisations
def cholesky_solver(S):
    """``solve(B) = S^{-1} B`` (``B`` of shape (n,) or (n, m)) from a ``cholespy`` sparse
    Cholesky factor of the symmetric positive definite ``S``; ``None`` when cholespy is not
    installed or the factorisation fails (the callers fall back to SuperLU)."""
    try:
        import cholespy
    except ImportError:
        return None
    n = S.shape[0]
    coo = sp.coo_matrix(S)
    try:
        chol = cholespy.CholeskySolverD(n, coo.row.astype(np.int32), coo.col.astype(np.int32),
                                        np.ascontiguousarray(coo.data, dtype=np.float64), cholespy.MatrixType.COO)
    except Exception:  # not positive definite after all
        return None

    def solve(B):
        B = np.asarray(B, dtype=np.float64)
        rhs = np.ascontiguousarray(B.reshape(n, -1))
        out = np.empty_like(rhs)
        chol.solve(rhs, out)
        return out.reshape(B.shape)

    return solve


class _Factor:
    """Factorisation of ``S = A - shift I`` with a blocked ``solve`` and an inertia count.

    Parameters
    ----------
    A : (n, n) csc matrix
        Symmetric.
    shift : float
    spd : bool
        True when ``S`` is known to be positive definite (the bottom shift): the sparse
        Cholesky of ``cholespy`` is used when installed.
    """

    def __init__(self, A, shift: float, spd: bool):
        n = A.shape[0]
        self.n = n
        self.shift = float(shift)
        S = (A - self.shift * sp.identity(n, format="csc")).tocsc()
        self._chol = None
        self._lu = None
        self.neg = None
        if spd:
            self._chol = cholesky_solver(S)
            if self._chol is not None:
                self.neg = 0
                return
        self._lu = _ldl_superlu(S)
        if self._lu is None:
            raise RuntimeError(
                f"could not factorise A - {self.shift:.6g} I without pivoting (n={n}); "
                "the shift may coincide with an eigenvalue"
            )
        self.neg = _negative_pivots(self._lu)

    def solve(self, Bt):
        """``S^{-1} B`` for a block given as rows: ``Bt`` is (b, n), the result (b, n)."""
        if self._chol is not None:
            return np.ascontiguousarray(self._chol(Bt.T).T)
        return np.ascontiguousarray(self._lu.solve(np.asfortranarray(Bt.T)).T)


def _ldl_superlu(S):
    """SuperLU in symmetric mode with diagonal pivots only, or None if it pivoted."""
    lu = splu(S, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
              options={"SymmetricMode": True})
    if not np.array_equal(lu.perm_r, lu.perm_c):
        return None
    return lu


def _negative_pivots(lu) -> int:
    """Number of negative eigenvalues of the factorised matrix (Sylvester's law of inertia).

    With a symmetric permutation and no pivoting, ``P^T S P = L U`` with ``U = D L^T``,
    so the signs of ``diag(U)`` are those of ``D``.
    """
    d = lu.U.diagonal()
    if np.any(d == 0) or not np.all(np.isfinite(d)):
        raise RuntimeError("singular pivot in the inertia factorisation")
    return int(np.count_nonzero(d < 0))


def _count_below(A, x: float, scale: float, M=None) -> int:
    """Number of eigenvalues of ``A`` (of the pencil ``(A, M)`` with ``M`` SPD) below ``x``, by
    Sylvester's inertia of ``A - x M`` (retrying at nearby points if SuperLU pivots)."""
    n = A.shape[0]
    B = sp.identity(n, format="csc") if M is None else M
    for attempt in range(4):
        xx = x * (1.0 + 1e-12 * attempt) if attempt else x
        lu = _ldl_superlu(sp.csc_matrix(A - xx * B))
        if lu is not None:
            return _negative_pivots(lu)
    raise RuntimeError(f"could not compute the inertia of A - {x:.6g} {'I' if M is None else 'M'} (n={n}, "
                       f"scale={scale:.3g})")


# --------------------------------------------------------------------------- block Lanczos
class _Run:
    """Result of one block shift-invert Lanczos run: converged Ritz pairs near the shift."""

    def __init__(self, shift, lam, vecs, radius):
        self.shift = shift
        self.lam = lam          # (c,) ascending eigenvalues of A
        self.vecs = vecs        # (c, n) orthonormal rows
        self.radius = radius    # every eigenvalue Lanczos has seen within this distance converged


def _orth_against(Wt, Q):
    """Remove from the rows of ``Wt`` their components along the orthonormal rows ``Q``."""
    if Q is not None and Q.shape[0]:
        Wt -= (Wt @ Q.T) @ Q
    return Wt


def _random_block(rng, b, n, V, m, X):
    Wt = rng.standard_normal((b, n))
    for _ in range(2):
        _orth_against(Wt, X)
        if m:
            Wt -= (Wt @ V[:m].T) @ V[:m]
    q, _ = np.linalg.qr(Wt.T)
    return np.ascontiguousarray(q.T)


def _block_qr(Wt, small):
    """Cholesky QR, twice, of the columns ``Wt.T``: returns ``(Q, R)`` with ``Wt.T = Q R``,
    or ``(None, None)`` when the block is (nearly) rank deficient."""
    G = Wt @ Wt.T
    try:
        C1 = np.linalg.cholesky(G)
    except np.linalg.LinAlgError:
        return None, None
    if np.diag(C1).min() <= small:
        return None, None
    Q = np.linalg.inv(C1) @ Wt
    try:
        C2 = np.linalg.cholesky(Q @ Q.T)
    except np.linalg.LinAlgError:
        return None, None
    Q = np.linalg.inv(C2) @ Q
    return Q.T, (C1 @ C2).T


def _lanczos(fac, n, b, rng, goal, nmax, X=None, tol=_TOL):
    """Block Lanczos on ``(A - shift I)^{-1}`` until ``goal(run)`` holds.

    Parameters
    ----------
    fac : _Factor
    n, b : int
        Problem size and block size.
    rng : numpy Generator
    goal : callable
        ``goal(lam_sorted_by_distance, conv_mask, radius) -> bool``, see `_solve_slices`.
    nmax : int
        Largest Krylov basis.
    X : (p, n) array or None
        Orthonormal rows to deflate against (their span is kept out of the basis).

    Returns
    -------
    run : _Run
    """
    sigma = fac.shift
    nmax = max(2 * b, min(nmax, n - (0 if X is None else X.shape[0]) - b))
    nblk = nmax // b
    V = np.empty(((nblk + 1) * b, n))
    T = np.zeros(((nblk + 1) * b, (nblk + 1) * b))
    V[:b] = _random_block(rng, b, n, V, 0, X)
    tnorm = 0.0
    next_check = None
    for j in range(nblk):
        lo, hi = j * b, (j + 1) * b
        Wt = fac.solve(V[lo:hi])
        if X is not None:
            _orth_against(Wt, X)
        # local three-term part exactly, then one classical Gram-Schmidt pass against the
        # whole basis (it removes the round-off components along older vectors)
        l0 = max(0, lo - b)
        C = Wt @ V[l0:hi].T
        Wt -= C @ V[l0:hi]
        H = Wt @ V[:hi].T
        Wt -= H @ V[:hi]
        H[:, l0:hi] += C
        if X is not None:
            _orth_against(Wt, X)
        T[:hi, lo:hi] = H.T
        tnorm = max(tnorm, float(np.abs(H[:, lo:hi]).max()))
        q, R = _block_qr(Wt, 1e-10 * tnorm)
        if q is None:
            # (near) rank deficiency: complete with fresh random directions
            qf, Rf = np.linalg.qr(Wt.T)
            keep = np.abs(np.diag(Rf)) > 1e-10 * tnorm
            Q = np.empty((b, n))
            Q[keep] = qf.T[keep]
            Q[~keep] = _random_block(rng, int((~keep).sum()), n, np.vstack([V[:hi], qf.T[keep]]),
                                     hi + int(keep.sum()), X)
            R = Q @ Wt.T
            q = Q.T
        V[hi:hi + b] = q.T
        T[hi:hi + b, lo:hi] = R
        N = hi
        if next_check is None:
            next_check = goal.first_check
        if N >= next_check or j == nblk - 1:
            run, done = _ritz(T, V, N, b, sigma, tol, goal)
            if done:
                run.nbasis = N
                return run
            step = b if N < 1.1 * goal.first_check else max(b, int(0.08 * N) // b * b)
            next_check = N + step
    raise RuntimeError(
        f"block Lanczos did not converge within {nmax} vectors (n={n}, shift={sigma:.6g}, block={b})"
    )


def _ritz(T, V, N, b, sigma, tol, goal):
    Tn = T[:N, :N]
    # the recurrence defines the block tridiagonal part; the rest is round-off
    Ts = np.triu(Tn, -b)
    Ts = np.tril(Ts, b)
    Ts = 0.5 * (Ts + Ts.T)
    theta, S = np.linalg.eigh(Ts)
    Rn = T[N:N + b, N - b:N]
    res = np.linalg.norm(Rn @ S[N - b:N, :], axis=0)
    atheta = np.abs(theta)
    # relative tolerance, floored at what round-off allows next to the largest value
    conv = res <= np.maximum(tol * atheta, 1e-14 * atheta.max())
    order = np.argsort(-atheta, kind="stable")
    unc = np.flatnonzero(~conv[order])
    pref = order[:unc[0]] if unc.size else order
    tedge = atheta[order[unc[0]]] if unc.size else atheta.min()
    radius = 1.0 / tedge
    Sp = S[:, pref]
    lam = sigma + 1.0 / theta[pref]
    if not goal(lam, radius, sigma):
        return None, False
    srt = np.argsort(lam, kind="stable")
    vecs = Sp[:, srt].T @ V[:N]
    return _Run(sigma, lam[srt], vecs, radius), True


# --------------------------------------------------------------------------- slicing driver
def _gap_index(mu, start, stop, min_gap):
    """Index ``i`` in ``[start, stop)`` maximising ``mu[i + 1] - mu[i]``; -1 if none >= min_gap."""
    stop = min(stop, mu.size - 1)
    if stop <= start:
        return -1
    gaps = np.diff(mu[start:stop + 1])
    i = int(np.argmax(gaps))
    if gaps[i] < min_gap:
        return -1
    return start + i


class _Goal:
    """Stopping rule of one slice run (see `_solve_slices`)."""

    def __init__(self, x_lo, lam_below, need, ncand, min_gap_rel, first_check):
        self.x_lo = x_lo              # lower boundary of the slice (-inf for the bottom)
        self.lam_below = lam_below    # largest eigenvalue below x_lo (None for the bottom)
        self.need = need              # eigenvalues wanted above x_lo
        self.ncand = ncand            # candidate gaps for the upper boundary
        self.min_gap_rel = min_gap_rel
        self.first_check = first_check
        self.cut = None

    def __call__(self, lam, radius, sigma):
        lam = np.sort(lam)
        if self.lam_below is not None:
            # the window must reach clearly below the lower boundary
            if sigma - radius > 0.5 * (self.lam_below + self.x_lo):
                return False
        mu = lam[lam >= self.x_lo]
        mu = mu[mu <= sigma + radius]
        if mu.size < self.need + 1:
            return False
        scale = max(abs(mu[-1]), abs(mu[0]), 1e-300)
        i = _gap_index(mu, self.need - 1, self.need - 1 + self.ncand, self.min_gap_rel * scale)
        if i < 0:
            # need more eigenvalues to find a clear gap
            if mu.size > self.need + 4 * self.ncand:
                i = _gap_index(mu, self.need - 1, mu.size - 1, self.min_gap_rel * scale)
            if i < 0:
                return False
        self.cut = 0.5 * (mu[i] + mu[i + 1])
        return True


class _CoverGoal:
    """Stopping rule of a deflated re-run: the converged window must cover ``[lo, hi]``."""

    def __init__(self, lo, hi, first_check):
        self.lo, self.hi, self.first_check = lo, hi, first_check

    def __call__(self, lam, radius, sigma):
        return sigma - radius < self.lo and sigma + radius > self.hi


def _diag_scale(A) -> float:
    """Typical size of ``A``'s diagonal: the median, so that a few sliver triangles or
    vertices of tiny area (whose entries ``L_ii / M_ii`` reach 1e8 and more) do not push the
    bottom shift far below zero."""
    return float(np.median(np.abs(A.diagonal())))


def _n_slices(n: int, k: int) -> int:
    """How many slices ``k`` eigenpairs of an ``n``-vertex operator are split into:
    ``k / _SLICE_TARGET`` rounded, more if one slice's Krylov basis (about 2.6 vectors
    per wanted pair, float64) would exceed ``_KRYLOV_BYTES``."""
    width_max = max(16, int(_KRYLOV_BYTES / (2.6 * 8 * n)))
    return max(1, int(round(k / _SLICE_TARGET)), int(np.ceil(k / width_max)))


def _solve_slices(A, k, seed):
    n = A.shape[0]
    rng = np.random.default_rng(seed)
    scale = _diag_scale(A)
    nslices = _n_slices(n, k)
    per = int(np.ceil(k / nslices))
    b = _BLOCK
    ncand = 4
    min_gap_rel = 1e-7
    sigma0 = -1e-5 * scale

    pieces_lam, pieces_vec = [], []
    x_lo, lam_below, count_lo = -np.inf, None, 0
    density = None
    excess = None
    j = 0
    while count_lo < k:
        remaining = k - count_lo
        need = remaining if remaining <= 1.5 * per else per
        if j == 0:
            shift = sigma0
            fac = _Factor(A, shift, spd=True)
            width = need
        else:
            # centre the window on [lam_below, estimated value of the need-th eigenvalue above]
            hi_est = x_lo + (need + ncand) / density
            shift = 0.5 * (lam_below + hi_est)
            fac = _Factor(A, shift, spd=False)
            width = need + 2 * ncand + 2
        # small windows: a smaller block has less start-up overhead (a multiplicity above
        # it is caught by the inertia count and recovered by the deflated re-run)
        b_run = _SMALL_BLOCK if width < _SMALL_WIDTH else b
        nmax = int(6 * width) + 16 * b
        # predicted basis size (learned from the previous run); check convergence from there
        pred = 2.6 * width + (excess if excess is not None else 12 * b_run)
        first = max(2 * b, int(0.95 * pred) // b * b)
        goal = _Goal(x_lo, lam_below, need, ncand, min_gap_rel, first)
        run = _lanczos(fac, n, b_run, rng, goal, nmax)
        lam_all, vec_all = run.lam, run.vecs
        cut = goal.cut
        n_below_cut = _count_below(A, cut, scale)
        for attempt in range(1, 4):
            inside = (lam_all >= x_lo) & (lam_all < cut)
            missing = n_below_cut - count_lo - int(inside.sum())
            if missing == 0:
                break
            if missing < 0 or attempt == 3:
                raise RuntimeError(
                    f"slice {j} [{x_lo:.6g}, {cut:.6g}) holds {n_below_cut - count_lo} eigenvalues by the "
                    f"inertia count but the Lanczos runs found {int(inside.sum())} (n={n}, k={k}, "
                    f"shift={shift:.6g})"
                )
            # search again, deflated against what was found, with a larger block
            lo_v = lam_below if lam_below is not None else shift
            cover = _CoverGoal(lo_v, cut, first)
            X = vec_all[(lam_all >= x_lo) & (lam_all < cut)]
            more = _lanczos(fac, n, b * (attempt + 1), rng, cover, nmax + attempt * 2 * width, X=X)
            lam_all = np.concatenate([lam_all, more.lam])
            vec_all = np.vstack([vec_all, more.vecs])
            o = np.argsort(lam_all, kind="stable")
            lam_all, vec_all = lam_all[o], vec_all[o]
        inside = (lam_all >= x_lo) & (lam_all < cut)
        excess = run.nbasis - 2.6 * width
        pieces_lam.append(lam_all[inside])
        pieces_vec.append(vec_all[inside])
        got = int(inside.sum())
        width_val = cut - (x_lo if np.isfinite(x_lo) else 0.0)
        density = max(got, 1) / max(width_val, 1e-300)
        mu_in = lam_all[inside]
        lam_below = float(mu_in[-1]) if mu_in.size else lam_below
        x_lo = cut
        count_lo = n_below_cut
        j += 1
    # slices are orthogonal up to (residual / gap at the cut): clean the round-off between
    # neighbours, then re-orthonormalise each slice (a change far below the tolerance)
    for i in range(1, len(pieces_vec)):
        Yi, Yp = pieces_vec[i], pieces_vec[i - 1]
        if Yi.shape[0] and Yp.shape[0]:
            Yi -= (Yi @ Yp.T) @ Yp
            try:
                C = np.linalg.cholesky(Yi @ Yi.T)
            except np.linalg.LinAlgError as err:
                raise RuntimeError(f"slices {i - 1} and {i} overlap (n={n}, k={k})") from err
            pieces_vec[i] = np.linalg.solve(C, Yi)
    lam = np.concatenate(pieces_lam)[:k]
    Y = np.vstack(pieces_vec)[:k]
    return lam, Y


def _residuals(A, lam, Y):
    """``||A y_i - lam_i y_i||`` for the rows ``y_i`` of ``Y``."""
    return np.linalg.norm(A @ Y.T - Y.T * lam, axis=0)


def _refine(A, Y, scale: float):
    """One step of inverse subspace iteration (``(A + s I)^{-1}``, ``s`` just above 0) on
    the rows of ``Y``, then Rayleigh-Ritz: the ascending eigenvalues and (k, n) orthonormal
    rows of the refined subspace. It factorises ``A`` again rather than keeping the bottom
    slice's factor alive through every slice: the step is rare (meshes with sliver
    triangles, see `fast_eigenpairs`), the factor's memory is not."""
    fac = _Factor(A, -1e-5 * scale, spd=True)
    Q, _ = np.linalg.qr(fac.solve(Y).T)
    H = Q.T @ (A @ Q)
    mu, W = np.linalg.eigh(0.5 * (H + H.T))
    return mu, np.ascontiguousarray((Q @ W).T)


def fast_eigenpairs(L, M, k: int, *, seed: int = 0):
    """The ``k`` smallest eigenpairs of ``L v = lambda M v`` by verified spectrum slicing.

    Parameters
    ----------
    L : (n, n) sparse matrix
        Symmetric positive semi-definite (e.g. a cotan Laplacian).
    M : (n, n) sparse matrix
        Diagonal with a positive diagonal (a lumped mass matrix).
    k : int
        Number of eigenpairs, ``1 <= k <= n - 1``.
    seed : int, default=0
        Seed of the random start blocks (the result is deterministic for a given seed).

    Returns
    -------
    evals : (k,) float array
        Ascending eigenvalues.
    evecs : (n, k) float array
        M-orthonormal eigenvectors (``evecs.T @ M @ evecs = I``), one per column; signs
        are not normalised.

    Raises
    ------
    ValueError
        If the inputs have the wrong shape or ``M`` is not diagonal positive.
    RuntimeError
        If a Lanczos run does not converge, a factorisation fails, or the computed
        eigenvalues cannot be reconciled with the inertia counts; the message gives the
        size, ``k`` and the shift or slice involved.

    Notes
    -----
    See the module docstring for the method.  Every slice of the spectrum is checked with
    Sylvester's law of inertia, so no eigenvalue (multiple ones included) is skipped.
    """
    if not (sp.issparse(L) and sp.issparse(M)):
        raise ValueError("`L` and `M` must be scipy sparse matrices")
    n = L.shape[0]
    if L.shape != (n, n) or M.shape != (n, n):
        raise ValueError(f"`L` and `M` must be square with the same shape, got {L.shape} and {M.shape}")
    k = int(k)
    if not 1 <= k <= n - 1:
        raise ValueError(f"`k` must be in [1, {n - 1}], got {k}")
    Mc = sp.coo_matrix(M)
    if Mc.nnz and not np.all(Mc.row == Mc.col):
        raise ValueError("`M` must be diagonal (a lumped mass matrix)")
    d = np.asarray(M.diagonal(), dtype=np.float64)
    if not np.all(d > 0) or not np.all(np.isfinite(d)):
        raise ValueError("`M` must have a positive finite diagonal")
    s = 1.0 / np.sqrt(d)
    Ds = sp.diags(s)
    A = Ds @ sp.csr_matrix(L, dtype=np.float64) @ Ds
    A = ((A + A.T) * 0.5).tocsc()
    if not np.all(np.isfinite(A.data)):
        raise ValueError("`L` contains NaN or inf entries")

    if n <= _DENSE_MAX_N or 3 * k >= n:
        lam, U = sla.eigh(A.toarray(), subset_by_index=[0, k - 1])
        return lam, U * s[:, None]

    lam, Y = _solve_slices(A, k, seed)
    # explicit residual check: catches a bad factorisation or a wrong count
    # relative to the largest eigenvalue sought, so the check does not weaken with the mesh's
    # units (an absolute 1e-6 floor let residuals of 1e-2 lambda_k through on shapes whose
    # eigenvalues are 1e-4..1e-2, e.g. in millimetres)
    lim = 1e-6 * max(abs(lam).max(), np.finfo(float).tiny)
    rn = _residuals(A, lam, Y)
    if not np.all(rn <= lim):
        # Lanczos converges on the shift-inverted operator, so an error component of a
        # tiny size along the top of the spectrum can remain; it is harmless for the
        # eigenvalues but multiplied by lambda_max (1e8 and more on meshes with sliver
        # triangles) in the residual. One inverse-iteration step damps it by about
        # lambda_k / lambda_max; a Rayleigh-Ritz step restores the eigen-decomposition.
        lam, Y = _refine(A, Y, scale=_diag_scale(A))
        rn = _residuals(A, lam, Y)
    evecs = Y.T * s[:, None]
    if not np.all(rn <= lim):
        i = int(np.argmax(rn))
        raise RuntimeError(
            f"eigenpair {i} (lambda={lam[i]:.6g}) has residual {rn[i]:.3g} > {lim:.3g} (n={n}, k={k})"
        )
    return np.ascontiguousarray(lam), np.ascontiguousarray(evecs)
