"""Tests of :mod:`geofmap.fmap`: fitting a functional map from descriptors.

References used here, all built independently of the library's solver:

- exact descriptors ``F2 = F1[p2p_21]`` on a permuted rigid copy, where the minimiser is
  known (``C_gt = p2p_to_fmap(p2p_21)``);
- the full quadratic energy written in vectorised (Kronecker) form and solved densely;
- brute-force loops for the operators, and a per-triangle gradient computed from scratch.

Vectorisation convention (row-major, ``c = C.ravel()``, ``C`` of shape ``(k2, k1)``):
``vec(C X) = kron(I_k2, X^T) c`` and ``vec(Y C) = kron(Y, I_k1) c``.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest

from geofmap import Mesh, conversion, fmap
from geofmap.shapes import demo_pair, icosphere, random_rotation
from geofmap.spectral import laplacian_basis

# these tests compare against the raw energy of geofmap/fmap.py's module docstring
fit_raw = functools.partial(fmap.fit, normalize_weights=False)

EPS = np.finfo(float).eps


# --------------------------------------------------------------------------- helpers


def _rigid_copy(mesh, seed):
    """A rotated, translated copy of ``mesh`` with shuffled vertices, and its ``p2p_21``."""
    rng = np.random.default_rng(seed)
    v = mesh.vertices @ random_rotation(rng).T + rng.standard_normal(3)
    perm = rng.permutation(mesh.n_vertices)  # vertex i of shape 2 is vertex perm[i] of shape 1
    inv = np.empty_like(perm)
    inv[perm] = np.arange(perm.size)
    return Mesh(v[perm], inv[mesh.faces]), perm


def _mirror_copy(mesh):
    """A reflected copy (x -> -x) with the face order flipped so normals point outwards:
    the identity vertex map is then an orientation-*reversing* isometry."""
    return Mesh(mesh.vertices * np.array([-1.0, 1.0, 1.0]), mesh.faces[:, ::-1])


def _stacked_system(A1, A2, evals1, evals2, *, descr_weight=1.0, lap_weight=0.0, resolvent_weight=0.0,
                    op_terms=()):
    """The energy of ``fmap`` as one dense least-squares system ``||K c - y||^2``.

    Built from the definitions of the module docstring, not from the library's masks:
    the Laplacian term as ``kron(I, L1) - kron(L2, I)``; the resolvent term of Ren et al.
    2019 from the complex resolvents ``R(l) = 1 / (x - i)``, ``x = (l / s)^0.5``;
    each operator pair ``(O1, O2)`` as ``kron(I, O1_q^T) - kron(O2_q, I)``.
    """
    k1, k2 = A1.shape[0], A2.shape[0]
    I1, I2 = np.eye(k1), np.eye(k2)
    blocks = [np.sqrt(descr_weight) * np.kron(I2, A1.T)]
    rhs = [np.sqrt(descr_weight) * A2.ravel()]  # vec(C A1) has row-major layout of (k2, p)

    def add(K, w):
        blocks.append(np.sqrt(w) * K)
        rhs.append(np.zeros(K.shape[0]))

    if lap_weight:
        add(np.kron(I2, np.diag(evals1)) - np.kron(np.diag(evals2), I1), lap_weight)
    if resolvent_weight:
        s = max(evals1.max(), evals2.max())
        r1 = 1.0 / (np.sqrt(np.clip(evals1, 0, None) / s) - 1j)
        r2 = 1.0 / (np.sqrt(np.clip(evals2, 0, None) / s) - 1j)
        K = np.kron(I2, np.diag(r1)) - np.kron(np.diag(r2), I1)
        add(np.vstack([K.real, K.imag]), resolvent_weight)  # |z|^2 = re^2 + im^2
    for O1, O2, w in op_terms:
        for q in range(O1.shape[0]):
            add(np.kron(I2, O1[q].T) - np.kron(O2[q], I1), w)
    return np.vstack(blocks), np.concatenate(rhs)


def _dense_minimiser(K, y, shape):
    """Solve the normal equations ``K^T K c = K^T y`` densely; also return ``lambda_min``."""
    H = K.T @ K
    c = np.linalg.solve(H, K.T @ y)
    return c.reshape(shape), float(np.linalg.eigvalsh(H)[0])


# --------------------------------------------------------------------------- fixtures


@pytest.fixture(scope="module")
def bumpy_copy():
    """An asymmetric shape and its permuted rigid copy (642 vertices), 20 eigenpairs each."""
    mesh1, mesh2, gt = demo_pair(3, bend=0.0, seed=0)
    return mesh1, mesh2, gt, laplacian_basis(mesh1, 20), laplacian_basis(mesh2, 20)


@pytest.fixture(scope="module")
def sphere_copy():
    """An icosphere (162 vertices) and its permuted rigid copy: repeated eigenvalues."""
    mesh1 = icosphere(2)
    mesh2, gt = _rigid_copy(mesh1, seed=7)
    return mesh1, mesh2, gt, laplacian_basis(mesh1, 16), laplacian_basis(mesh2, 16)


@pytest.fixture(scope="module", params=["lumped", "full"])
def noisy_problem(request):
    """A bent (non-isometric) pair with noisy, incomplete descriptors, k1 != k2, so that
    every regulariser moves the minimiser and a transposition would be caught. With the
    full mass matrix the multiplication operators are not symmetric (with the lumped one
    they are, and the orientation operators are antisymmetric), so a confusion of O with
    O^T in the solver is caught too."""
    mesh1, mesh2, gt = demo_pair(2, bend=0.3, seed=0)
    b1 = laplacian_basis(mesh1, 8, mass=request.param)
    b2 = laplacian_basis(mesh2, 10, mass=request.param)
    rng = np.random.default_rng(0)
    F1 = b1.evecs @ rng.standard_normal((8, 6)) + 0.3 * rng.standard_normal((mesh1.n_vertices, 6))
    F2 = F1[gt] + 0.3 * rng.standard_normal((mesh2.n_vertices, 6))
    return mesh1, mesh2, b1, b2, F1, F2


def _complete_descriptors(basis1, p2p_21, p, seed):
    """``F1 = Phi1 A`` with ``A`` Gaussian ``(k1, p)``, full row rank (a.s.) for ``p >= k1``."""
    A = np.random.default_rng(seed).standard_normal((basis1.k, p))
    F1 = basis1.evecs @ A
    return F1, F1[p2p_21]


# --------------------------------------------------------------------------- exact inputs


@pytest.mark.parametrize("k1,k2", [(12, 12), (10, 16), (16, 10)])
def test_fit_exact_descriptors_give_exact_map(bumpy_copy, k1, k2):
    _, _, gt, B1, B2 = bumpy_copy
    b1, b2 = B1.truncate(k1), B2.truncate(k2)
    F1, F2 = _complete_descriptors(b1, gt, 2 * k1 + 3, seed=k1 + k2)
    C_gt = conversion.p2p_to_fmap(gt, b1, b2)
    C = fit_raw(F1, F2, b1, b2)
    assert C.shape == (k2, k1)
    # C_gt A1 = A2 holds exactly (A2 = Phi2^T M2 Pi Phi1 A and A1 = A); the only error is
    # rounding in the projections times cond(A1) ~ 10, i.e. ~1e-13.
    np.testing.assert_allclose(C, C_gt, atol=1e-8)


@pytest.mark.parametrize("k", [4, 9, 16])  # the ends of the eigenvalue clusters 1 + 3 + 5 + (4 + 3)
def test_fit_exact_descriptors_with_repeated_eigenvalues(sphere_copy, k):
    _, _, gt, B1, B2 = sphere_copy
    b1, b2 = B1.truncate(k), B2.truncate(k)
    F1, F2 = _complete_descriptors(b1, gt, 2 * k, seed=k)
    C_gt = conversion.p2p_to_fmap(gt, b1, b2)
    # inside an eigenvalue cluster the two bases differ by an arbitrary rotation, so C_gt is
    # block-diagonal, not diagonal: this is the case the test is meant to cover
    assert np.abs(C_gt - np.diag(np.diag(C_gt))).max() > 0.1
    # same argument as above (rounding times cond(A1))
    np.testing.assert_allclose(fit_raw(F1, F2, b1, b2), C_gt, atol=1e-8)


@pytest.mark.parametrize("kwargs", [
    dict(lap_weight=1.0, resolvent_weight=1.0),
    dict(descr_comm_weight=1.0),
    dict(orient_weight=1.0, with_meshes=True),
    dict(lap_weight=0.1, descr_comm_weight=0.5, orient_weight=0.5, with_meshes=True),
], ids=["row-separable", "descr-comm", "orient", "all"])
def test_fit_exact_descriptors_every_term_vanishes_at_the_truth(bumpy_copy, kwargs):
    """On an exact copy C_gt zeroes every term of the energy (isometry: it commutes with
    the Laplacian, the descriptor multiplications and the orientation operators)."""
    mesh1, mesh2, gt, B1, B2 = bumpy_copy
    b1, b2 = B1.truncate(10), B2.truncate(10)
    F1, F2 = _complete_descriptors(b1, gt, 14, seed=1)
    kwargs = dict(kwargs)
    if kwargs.pop("with_meshes", False):
        kwargs.update(mesh1=mesh1, mesh2=mesh2)
    C = fit_raw(F1, F2, b1, b2, **kwargs)
    # the terms vanish at C_gt up to rounding of the eigenbases (~1e-13), far below this
    np.testing.assert_allclose(C, conversion.p2p_to_fmap(gt, b1, b2), atol=1e-8)


def test_fit_orientation_reversing_recovers_a_mirror_map(bumpy_copy):
    mesh1, _, _, B1, _ = bumpy_copy
    b1 = B1.truncate(10)
    mesh_m = _mirror_copy(mesh1)
    b_m = laplacian_basis(mesh_m, 10)
    ident = np.arange(mesh1.n_vertices)
    C_gt = conversion.p2p_to_fmap(ident, b1, b_m)
    F1, F2 = _complete_descriptors(b1, ident, 14, seed=2)
    kw = dict(orient_weight=1.0, mesh1=mesh1, mesh2=mesh_m)
    C_rev = fit_raw(F1, F2, b1, b_m, orientation="reversing", **kw)
    C_pre = fit_raw(F1, F2, b1, b_m, orientation="preserving", **kw)
    # reversing: every term vanishes at C_gt (see the test above for the tolerance)
    np.testing.assert_allclose(C_rev, C_gt, atol=1e-8)
    # preserving: ||C O1 - O2 C|| = 2 ||C_gt O1|| != 0 at C_gt, so the minimiser moves away
    # (measured 0.89; 0.1 leaves a wide margin)
    assert np.abs(C_pre - C_gt).max() > 0.1


# --------------------------------------------------------------------------- dense references


@pytest.mark.parametrize("lap_weight,resolvent_weight", [(0.05, 0.0), (0.0, 2.0), (0.05, 2.0)])
def test_closed_form_matches_dense_kron_solve(noisy_problem, lap_weight, resolvent_weight):
    _, _, b1, b2, F1, F2 = noisy_problem
    kw = dict(descr_weight=0.7, lap_weight=lap_weight, resolvent_weight=resolvent_weight)
    C = fit_raw(F1, F2, b1, b2, **kw)
    K, y = _stacked_system(b1.project(F1), b2.project(F2), b1.evals, b2.evals, **kw)
    C_ref, _ = _dense_minimiser(K, y, C.shape)
    # both are direct solves of systems with condition number <~ 1e3 (measured 240): the
    # difference is rounding, ~1e-13; 1e-10 relative to max|C| ~ 1 leaves room for BLAS
    np.testing.assert_allclose(C, C_ref, atol=1e-10 * np.abs(C_ref).max())
    # the regulariser matters here, so the comparison can tell a wrong mask from a right one
    C_plain = fit_raw(F1, F2, b1, b2, descr_weight=0.7)
    assert np.abs(C_plain - C_ref).max() > 1e-2


@pytest.fixture
def solver_calls(monkeypatch):
    """Record the L-BFGS runs of ``fmap.fit`` (a list of ``OptimizeResult``)."""
    calls = []
    real_minimize = fmap.minimize

    def recording_minimize(*args, **kwargs):
        res = real_minimize(*args, **kwargs)
        calls.append(res)
        return res

    monkeypatch.setattr(fmap, "minimize", recording_minimize)
    return calls


def _lbfgs_tolerance(e_min, lam_min):
    """How close L-BFGS-B can get to the minimiser of a quadratic in double precision.

    It stops when the relative energy decrease falls below ftol = 1e-15, i.e. at the
    energy's resolution eps * max(E, 1). Since E(c) - E(c*) >= lambda_min |c - c*|^2, that
    pins c down to sqrt(eps * max(E, 1) / lambda_min); a factor 100 covers the line search's
    slack (measured errors are 0.2-0.5 of the estimate).
    """
    return 100 * np.sqrt(EPS * max(e_min, 1.0) / lam_min)


_COUPLED_CASES = [
    (0.5, 0.0, "preserving"),
    (0.0, 0.5, "preserving"),
    (0.0, 0.5, "reversing"),
    (0.5, 0.5, "preserving"),
]


@pytest.mark.parametrize("path", ["direct", "lbfgs"])
@pytest.mark.parametrize("wc,wo,orientation", _COUPLED_CASES)
def test_coupled_energy_matches_dense_kron_solve(noisy_problem, monkeypatch, solver_calls, path, wc, wo,
                                                 orientation):
    """Descriptor commutativity / orientation couple the rows. Small problems are solved
    directly, large ones by L-BFGS; ``_DIRECT_MAX_UNKNOWNS = 0`` forces L-BFGS here."""
    mesh1, mesh2, b1, b2, F1, F2 = noisy_problem
    if path == "lbfgs":
        monkeypatch.setattr(fmap, "_DIRECT_MAX_UNKNOWNS", 0)
    kw = dict(descr_weight=0.7, lap_weight=0.05, resolvent_weight=0.5)
    C = fit_raw(F1, F2, b1, b2, descr_comm_weight=wc, orient_weight=wo, mesh1=mesh1, mesh2=mesh2,
                 orientation=orientation, **kw)
    assert len(solver_calls) == (path == "lbfgs")  # the path under test is the one that ran
    terms = []
    if wc:
        terms.append((fmap.multiplication_operators(F1, b1), fmap.multiplication_operators(F2, b2), wc))
    if wo:
        rev = orientation == "reversing"
        terms.append((fmap.orientation_operators(F1, b1, mesh1),
                      fmap.orientation_operators(F2, b2, mesh2, reversing=rev), wo))
    K, y = _stacked_system(b1.project(F1), b2.project(F2), b1.evals, b2.evals, op_terms=terms, **kw)
    C_ref, lam_min = _dense_minimiser(K, y, C.shape)
    if path == "direct":
        # two direct solves of systems with condition number <~ 1e2 (measured 10-40): the
        # difference is rounding, ~1e-14; 1e-10 relative to max|C| ~ 1 leaves room for BLAS
        tol = 1e-10 * np.abs(C_ref).max()
    else:
        tol = _lbfgs_tolerance(float(np.sum((K @ C_ref.ravel() - y) ** 2)), lam_min)  # ~2e-6 here
    np.testing.assert_allclose(C, C_ref, atol=tol)
    # the coupling terms change the answer by far more than the tolerance (measured ~0.5)
    C_closed = fit_raw(F1, F2, b1, b2, **kw)
    assert np.abs(C_closed - C_ref).max() > 1e3 * max(tol, 1e-6)


def test_lbfgs_path_above_the_direct_size_limit(monkeypatch, solver_calls):
    """k1 * k2 = 2601 > 2500: fit runs L-BFGS without any patching, and agrees with the
    direct solve (checked against the Kronecker reference above) of the same energy."""
    mesh1, mesh2, gt = demo_pair(2, bend=0.3, seed=1)
    b1, b2 = laplacian_basis(mesh1, 51), laplacian_basis(mesh2, 51)
    rng = np.random.default_rng(10)
    F1 = b1.evecs @ rng.standard_normal((51, 8)) + 0.3 * rng.standard_normal((mesh1.n_vertices, 8))
    F2 = F1[gt] + 0.3 * rng.standard_normal((mesh2.n_vertices, 8))
    kw = dict(lap_weight=0.01, descr_comm_weight=0.5, orient_weight=0.5, mesh1=mesh1, mesh2=mesh2)
    C = fit_raw(F1, F2, b1, b2, **kw)
    assert len(solver_calls) == 1 and solver_calls[0].nit > 1
    monkeypatch.setattr(fmap, "_DIRECT_MAX_UNKNOWNS", 10**9)
    C_direct = fit_raw(F1, F2, b1, b2, **kw)
    assert len(solver_calls) == 1  # the second fit solved directly
    A1, A2 = b1.project(F1), b2.project(F2)
    masks = 0.01 * (b2.evals[:, None] - b1.evals[None, :]) ** 2
    ops1 = (fmap.multiplication_operators(F1, b1), fmap.orientation_operators(F1, b1, mesh1))
    ops2 = (fmap.multiplication_operators(F2, b2), fmap.orientation_operators(F2, b2, mesh2))
    e_min, _ = fmap.fmap_energy(C_direct, A1, A2, masks=masks, ops1=ops1, ops2=ops2, op_weights=(0.5, 0.5))
    # lambda_min of the Hessian is at least that of its row-separable part (the coupling
    # terms are PSD): min over rows of lambda_min(A1 A1^T + diag(masks_i))
    lam_lb = min(np.linalg.eigvalsh(A1 @ A1.T + np.diag(masks[i]))[0] for i in range(51))
    np.testing.assert_allclose(C, C_direct, atol=_lbfgs_tolerance(e_min, lam_lb))


def test_lbfgs_warns_when_it_runs_out_of_iterations(noisy_problem, monkeypatch):
    _, _, b1, b2, F1, F2 = noisy_problem
    monkeypatch.setattr(fmap, "_DIRECT_MAX_UNKNOWNS", 0)
    with pytest.warns(RuntimeWarning, match="L-BFGS stopped after 1 iterations"):
        fit_raw(F1, F2, b1, b2, descr_comm_weight=0.5, max_iter=1)


def test_fmap_energy_matches_stacked_system_and_finite_differences(noisy_problem):
    mesh1, mesh2, b1, b2, F1, F2 = noisy_problem
    A1, A2 = b1.project(F1), b2.project(F2)
    ops1 = (fmap.multiplication_operators(F1, b1), fmap.orientation_operators(F1, b1, mesh1))
    ops2 = (fmap.multiplication_operators(F2, b2), fmap.orientation_operators(F2, b2, mesh2))
    w_ops, w_d, w_l = (0.3, 0.8), 0.7, 0.05
    masks = w_l * (b2.evals[:, None] - b1.evals[None, :]) ** 2
    rng = np.random.default_rng(3)
    C = rng.standard_normal((b2.k, b1.k))

    def energy(X):
        return fmap.fmap_energy(X, A1, A2, masks=masks, ops1=ops1, ops2=ops2, op_weights=w_ops,
                                descr_weight=w_d)

    e, g = energy(C)
    assert g.shape == C.shape
    K, y = _stacked_system(A1, A2, b1.evals, b2.evals, descr_weight=w_d, lap_weight=w_l,
                           op_terms=[(o1, o2, w) for o1, o2, w in zip(ops1, ops2, w_ops)])
    # same sum of squares evaluated in another order: rounding only, ~1e-14 relative
    assert e == pytest.approx(float(np.sum((K @ C.ravel() - y) ** 2)), rel=1e-10)
    # the energy is quadratic, so central differences are exact up to rounding,
    # ~eps * E / h ~ 1e-13 * E with h = 1e-3; rel=1e-7 is far above that and far below any
    # wrong gradient (a factor or a transposition changes it by O(1))
    h = 1e-3
    for _ in range(5):
        D = rng.standard_normal(C.shape)
        fd = (energy(C + h * D)[0] - energy(C - h * D)[0]) / (2 * h)
        assert np.sum(g * D) == pytest.approx(fd, rel=1e-7)
    for i, j in [(0, 0), (9, 7), (3, 5)]:
        E_ij = np.zeros(C.shape)
        E_ij[i, j] = 1.0
        fd = (energy(C + h * E_ij)[0] - energy(C - h * E_ij)[0]) / (2 * h)
        assert g[i, j] == pytest.approx(fd, rel=1e-7, abs=1e-9 * e)
    # a zero weight skips its term
    e0, _ = fmap.fmap_energy(C, A1, A2, masks=masks, ops1=ops1, ops2=ops2, op_weights=(0.0, 0.0),
                             descr_weight=w_d)
    assert e0 == pytest.approx(w_d * np.sum((C @ A1 - A2) ** 2) + np.sum(masks * C**2), rel=1e-12)


# --------------------------------------------------------------------------- operators


@pytest.fixture(scope="module")
def small_sphere():
    mesh = icosphere(1)  # 42 vertices, 80 faces: small enough for Python loops
    return mesh, laplacian_basis(mesh, 6), laplacian_basis(mesh, 6, mass="full")


@pytest.mark.parametrize("mass", ["lumped", "full"])
def test_multiplication_operators_against_brute_force(small_sphere, mass):
    mesh, b_lumped, b_full = small_sphere
    basis = b_lumped if mass == "lumped" else b_full
    rng = np.random.default_rng(4)
    d = rng.standard_normal((mesh.n_vertices, 3))
    ops = fmap.multiplication_operators(d, basis)
    assert ops.shape == (3, basis.k, basis.k)
    phi, M = basis.evecs, basis.mass.toarray()
    ref = np.zeros_like(ops)
    for j in range(3):
        for a in range(basis.k):
            for b in range(basis.k):
                ref[j, a, b] = sum(phi[u, a] * M[u, w] * d[w, j] * phi[w, b]
                                   for u in range(mesh.n_vertices) for w in range(mesh.n_vertices))
    # sums of ~n^2 terms of size ~1e-2 in another order: rounding ~1e-15
    np.testing.assert_allclose(ops, ref, atol=1e-12)


def test_multiplication_operators_properties(bumpy_copy):
    _, _, _, B1, _ = bumpy_copy
    b = B1.truncate(10)
    n = b.n_vertices
    rng = np.random.default_rng(5)
    d = rng.standard_normal(n)
    # multiplication by 1 is the identity in an M-orthonormal basis (to its orthonormality, ~1e-14)
    np.testing.assert_allclose(fmap.multiplication_operators(np.ones(n), b)[0], np.eye(10), atol=1e-10)
    ops = fmap.multiplication_operators(d, b)
    assert ops.shape == (1, 10, 10)  # a 1-D descriptor is one column
    # with a lumped (diagonal) mass the operator is symmetric: phi_a^T M D phi_b
    np.testing.assert_allclose(ops[0], ops[0].T, atol=1e-12)
    # D c = Phi^+ (d * (Phi c)) for a function in the span: the operator's definition
    c = rng.standard_normal(10)
    np.testing.assert_allclose(ops[0] @ c, b.project(d * (b.evecs @ c)), atol=1e-12)


def _brute_triangle_gradient(p, values):
    """Gradient of the linear interpolant of ``values`` on triangle ``p`` (3 x 3): the vector g
    in the triangle's plane with g . (p_i - p_0) = values_i - values_0."""
    e1, e2 = p[1] - p[0], p[2] - p[0]
    n = np.cross(e1, e2)
    return np.linalg.solve(np.array([e1, e2, n]), np.array([values[1] - values[0], values[2] - values[0], 0.0]))


def test_orientation_operators_against_brute_force(small_sphere):
    mesh, basis, _ = small_sphere
    rng = np.random.default_rng(6)
    d = rng.standard_normal((mesh.n_vertices, 2))
    ops = fmap.orientation_operators(d, basis, mesh)
    assert ops.shape == (2, basis.k, basis.k)
    phi = basis.evecs
    ref = np.zeros_like(ops)
    for face in mesh.faces:
        p = mesh.vertices[face]
        cr = np.cross(p[1] - p[0], p[2] - p[0])
        area, normal = 0.5 * np.linalg.norm(cr), cr / np.linalg.norm(cr)
        grads_phi = [_brute_triangle_gradient(p, phi[face, b]) for b in range(basis.k)]
        for j in range(2):
            rot = np.cross(normal, _brute_triangle_gradient(p, d[face, j]))
            for a in range(basis.k):
                for b in range(basis.k):
                    ref[j, a, b] += area * phi[face, a].mean() * rot @ grads_phi[b]
    # per-triangle 3 x 3 solves against the sparse operator: rounding ~1e-15
    np.testing.assert_allclose(ops, ref, atol=1e-12)


def test_orientation_operators_properties(bumpy_copy):
    mesh1, mesh2, gt, B1, B2 = bumpy_copy
    b1, b2 = B1.truncate(10), B2.truncate(10)
    rng = np.random.default_rng(7)
    d1 = b1.evecs @ rng.standard_normal((10, 4)) + 0.1 * rng.standard_normal((mesh1.n_vertices, 4))
    O1 = fmap.orientation_operators(d1, b1, mesh1)
    scale = np.abs(O1).max()
    assert scale > 0.1  # a non-degenerate operator, so the checks below are not vacuous
    # Antisymmetry: O[a, b] + O[b, a] = sum_t <X_t, int_t grad(phi_a phi_b)> with X_t = n_t x grad d
    # (the face average times the area is the exact integral of a linear function). By the
    # divergence theorem each triangle gives the flux of the constant field X_t through its
    # edges; X_t . nu_e = -(d_end - d_start) / |e| depends only on the shared edge and flips
    # sign with the edge's orientation, so on a closed, consistently oriented mesh the fluxes
    # cancel exactly. Rounding only (~1e-15 relative).
    np.testing.assert_allclose(O1 + O1.transpose(0, 2, 1), 0.0, atol=1e-12 * scale)
    # phi_0 is constant: zero gradient, so column 0 vanishes (and row 0 by antisymmetry)
    np.testing.assert_allclose(O1[:, :, 0], 0.0, atol=1e-12 * scale)
    # a constant descriptor has zero gradient: the operator is zero
    np.testing.assert_allclose(fmap.orientation_operators(np.full(mesh1.n_vertices, 3.0), b1, mesh1), 0.0,
                               atol=1e-12)
    # reversing negates, bit for bit
    np.testing.assert_array_equal(fmap.orientation_operators(d1, b1, mesh1, reversing=True), -O1)
    # flipping every face flips every normal, hence X: the operator is negated (rounding only)
    flipped = Mesh(mesh1.vertices, mesh1.faces[:, ::-1])
    np.testing.assert_allclose(fmap.orientation_operators(d1, b1, flipped), -O1, atol=1e-12 * scale)
    # equivariance under a proper rigid motion + relabelling: O2 = C O1 C^T with C = C_gt
    # orthogonal; the bases agree to ~1e-13 (well-separated eigenvalues)
    C = conversion.p2p_to_fmap(gt, b1, b2)
    O2 = fmap.orientation_operators(d1[gt], b2, mesh2)
    np.testing.assert_allclose(O2, np.einsum("ab,qbc,dc->qad", C, O1, C), atol=1e-10 * scale)
    # a mirror image (orientation-reversing isometry) gives O2 = -C O1 C^T
    mirror = _mirror_copy(mesh1)
    b_m = laplacian_basis(mirror, 10)
    C_m = conversion.p2p_to_fmap(np.arange(mesh1.n_vertices), b1, b_m)
    O_m = fmap.orientation_operators(d1, b_m, mirror)
    np.testing.assert_allclose(O_m, -np.einsum("ab,qbc,dc->qad", C_m, O1, C_m), atol=1e-10 * scale)


def test_operators_bad_input(small_sphere):
    mesh, basis, _ = small_sphere
    d = np.ones((mesh.n_vertices, 2))
    with pytest.raises(ValueError, match="descr"):
        fmap.multiplication_operators(d[:-1], basis)
    with pytest.raises(ValueError, match="descr"):
        fmap.orientation_operators(d[:-1], basis, mesh)
    with pytest.raises(TypeError, match="mesh"):
        fmap.orientation_operators(d, basis, Mesh(mesh.vertices))  # a point cloud has no faces
    with pytest.raises(TypeError, match="mesh"):
        fmap.orientation_operators(d, basis, mesh.vertices)
    with pytest.raises(ValueError, match="mesh"):
        fmap.orientation_operators(d, basis, icosphere(2))


# --------------------------------------------------------------------------- resolvent mask


def test_resolvent_mask_hand_computed():
    # scale = 4; x1 = sqrt([0, 1] / 4) = [0, 0.5], x2 = sqrt([0, 4] / 4) = [0, 1]
    # re = x / (x^2 + 1): re1 = [0, 0.4], re2 = [0, 0.5]; im = 1 / (x^2 + 1): im1 = [1, 0.8], im2 = [1, 0.5]
    # mask[i, j] = (re2_i - re1_j)^2 + (im2_i - im1_j)^2
    expected = np.array([[0.0, 0.16 + 0.04],
                         [0.25 + 0.25, 0.01 + 0.09]])
    mask = fmap.resolvent_mask(np.array([0.0, 1.0]), np.array([0.0, 4.0]))
    assert mask.shape == (2, 2)
    np.testing.assert_allclose(mask, expected, rtol=1e-14)  # a few float ops on exact inputs


def test_resolvent_mask_shape_zeros_and_complex_form(bumpy_copy):
    _, _, _, B1, B2 = bumpy_copy
    ev1, ev2 = B1.evals[:7], B2.evals[:11]
    mask = fmap.resolvent_mask(ev1, ev2)
    assert mask.shape == (11, 7)
    assert np.all(mask >= 0)
    # zero where eigenvalues are equal: same spectrum on both sides gives a zero diagonal
    ev = np.array([0.0, 1.0, 1.0, 3.0])
    m_same = fmap.resolvent_mask(ev, ev)
    np.testing.assert_array_equal(m_same[ev[:, None] == ev[None, :]], 0.0)
    assert np.all(m_same[ev[:, None] != ev[None, :]] > 0)
    # the mask is |r2_i - r1_j|^2 for the complex resolvents r = 1 / (x - i), x = (l / s)^gamma
    s = max(ev1.max(), ev2.max())
    for gamma in (0.5, 1.0):
        r1 = 1 / ((np.clip(ev1, 0, None) / s) ** gamma - 1j)
        r2 = 1 / ((np.clip(ev2, 0, None) / s) ** gamma - 1j)
        np.testing.assert_allclose(fmap.resolvent_mask(ev1, ev2, gamma=gamma),
                                   np.abs(r2[:, None] - r1[None, :]) ** 2, atol=1e-15)  # O(1) values


# --------------------------------------------------------------------------- bad input


@pytest.fixture(scope="module")
def fit_args(bumpy_copy):
    mesh1, mesh2, gt, B1, B2 = bumpy_copy
    b1, b2 = B1.truncate(6), B2.truncate(6)
    F1, F2 = _complete_descriptors(b1, gt, 8, seed=8)
    return mesh1, mesh2, b1, b2, F1, F2


def _nan_rows(F):
    G = F.copy()
    G[3, 1] = np.nan
    return G


@pytest.mark.parametrize("change,exc,match", [
    (dict(descr1=lambda F1, F2: F1[:-1]), ValueError, "`descr1` must have 642 rows"),
    (dict(descr2=lambda F1, F2: F2[:-1]), ValueError, "`descr2` must have 642 rows"),
    (dict(descr1=lambda F1, F2: F1[:, :, None, None]), ValueError, "`descr1` must be 1-D or 2-D"),
    (dict(descr1=lambda F1, F2: _nan_rows(F1)), ValueError, "`descr1` contains 1 NaN"),
    (dict(descr2=lambda F1, F2: "abc"), TypeError, "`descr2` must be an array"),
    (dict(descr2=lambda F1, F2: F2[:, :-1]), ValueError, "`descr1` and `descr2` must have the same number of col"),
    (dict(basis1="basis"), TypeError, "`basis1` must be a geofmap.spectral.SpectralBasis"),
    (dict(basis2=np.eye(3)), TypeError, "`basis2` must be a geofmap.spectral.SpectralBasis"),
    (dict(descr_weight=-1.0), ValueError, "`descr_weight` must be a finite float >= 0"),
    (dict(lap_weight=np.nan), ValueError, "`lap_weight` must be a finite float >= 0"),
    (dict(resolvent_weight=np.inf), ValueError, "`resolvent_weight` must be a finite float >= 0"),
    (dict(descr_comm_weight=True), ValueError, "`descr_comm_weight` must be a finite float >= 0"),
    (dict(orient_weight="1"), ValueError, "`orient_weight` must be a finite float >= 0"),
    (dict(orient_weight=-0.5), ValueError, "`orient_weight` must be a finite float >= 0"),
    (dict(orient_weight=1.0), ValueError, "`orient_weight` > 0 needs `mesh1` and `mesh2`"),
    (dict(orient_weight=1.0, mesh1="mesh1"), ValueError, "`orient_weight` > 0 needs `mesh1` and `mesh2`"),
    (dict(descr_weight=0.0), ValueError, "all weights are zero"),
    (dict(orientation="reversed"), ValueError, "`orientation` must be 'preserving' or 'reversing'"),
    (dict(max_iter=0), ValueError, "`max_iter` must be >= 1"),
    (dict(max_iter=2.5), TypeError, "`max_iter` must be an integer"),
    (dict(max_iter=True), TypeError, "`max_iter` must be an integer"),
])
def test_fit_bad_input(fit_args, change, exc, match):
    _, _, b1, b2, F1, F2 = fit_args
    args = dict(descr1=F1, descr2=F2, basis1=b1, basis2=b2)
    kwargs = {}
    for key, value in change.items():
        if key in ("descr1", "descr2"):
            args[key] = value(F1, F2)
        elif key in args:
            args[key] = value
        else:
            kwargs[key] = value
    with pytest.raises(exc, match=match):
        fit_raw(args["descr1"], args["descr2"], args["basis1"], args["basis2"], **kwargs)


def test_fit_bad_meshes_for_orientation(fit_args):
    mesh1, mesh2, b1, b2, F1, F2 = fit_args
    point_cloud, wrong_size = Mesh(mesh2.vertices), icosphere(2)
    for name, meshes in (("mesh1", dict(mesh1=point_cloud, mesh2=mesh2)),
                         ("mesh2", dict(mesh1=mesh1, mesh2=point_cloud)),
                         ("mesh2", dict(mesh1=mesh1, mesh2=mesh2.vertices))):
        with pytest.raises(TypeError, match=f"`{name}` must be a geofmap.Mesh with faces"):
            fit_raw(F1, F2, b1, b2, orient_weight=1.0, **meshes)
    for name, meshes in (("mesh1", dict(mesh1=wrong_size, mesh2=mesh2)), ("mesh2", dict(mesh1=mesh1, mesh2=wrong_size))):
        with pytest.raises(ValueError, match=f"`{name}` has 162 vertices but `basis{name[-1]}` has 642"):
            fit_raw(F1, F2, b1, b2, orient_weight=1.0, **meshes)
    # without the orientation term the meshes are not used (nor checked)
    fit_raw(F1, F2, b1, b2, mesh1=wrong_size, mesh2=point_cloud)


def test_fit_rank_deficient_descriptors_give_minimum_norm_solution(bumpy_copy):
    """Fewer descriptors than k1: the least-squares problem has many solutions; fit returns
    the minimum-norm one, A2 A1^+ (at 51d91a2 it returned an arbitrary, rounding-dependent
    solution with entries ~20x larger)."""
    _, _, gt, B1, B2 = bumpy_copy
    b1, b2 = B1.truncate(10), B2.truncate(10)
    F1, F2 = _complete_descriptors(b1, gt, 3, seed=9)  # p = 3 < k1 = 10
    A1, A2 = b1.project(F1), b2.project(F2)
    C = fit_raw(F1, F2, b1, b2)
    # A1 has condition number ~10 on its range, so A2 A1^+ is computed to ~1e-14
    np.testing.assert_allclose(C, A2 @ np.linalg.pinv(A1), atol=1e-8)
    # masks only (descr_weight=0): every row system is diagonal with a zero entry where the
    # eigenvalues match; the right-hand side is 0, so the minimum-norm minimiser is C = 0
    np.testing.assert_array_equal(fit_raw(F1, F2, b1, b2, descr_weight=0.0, lap_weight=1.0), 0.0)


def test_normalized_weights_are_scale_free(noisy_problem):
    mesh1, mesh2, b1, b2, F1, F2 = noisy_problem
    kw = dict(lap_weight=2.0, resolvent_weight=0.5, descr_comm_weight=0.3, orient_weight=0.7, mesh1=mesh1, mesh2=mesh2)
    C = fmap.fit(F1, F2, b1, b2, **kw)
    # rescaling the descriptors by 10 multiplies every term by 100 (A, the multiplication and
    # the orientation operators are linear in d) but the Laplacian masks by 1: the
    # normalisation divides each term by its own scale, so the minimiser is unchanged
    C_scaled = fmap.fit(10.0 * F1, 10.0 * F2, b1, b2, **kw)
    np.testing.assert_allclose(C_scaled, C, atol=1e-8)
    raw = fit_raw(10.0 * F1, 10.0 * F2, b1, b2, **kw)
    assert np.abs(raw - fit_raw(F1, F2, b1, b2, **kw)).max() > 1e-3  # the raw energy is not


def test_normalized_weights_equal_raw_weights_divided_by_the_scales(noisy_problem):
    mesh1, mesh2, b1, b2, F1, F2 = noisy_problem
    A2 = b2.project(F2)
    lap_mask = (b2.evals[:, None] - b1.evals[None, :]) ** 2
    tau_d = np.sum(A2**2)
    tau_l = lap_mask.sum() / b1.k
    C = fmap.fit(F1, F2, b1, b2, lap_weight=3.0)
    ref = fit_raw(F1, F2, b1, b2, descr_weight=1.0 / tau_d, lap_weight=3.0 / tau_l)
    np.testing.assert_allclose(C, ref, atol=1e-10)


def test_unit_gradient_orientation_operators_ignore_descriptor_scale(bumpy_copy):
    mesh1, _, _, b1, _ = bumpy_copy
    d = b1.evecs[:, 1:4]
    a = fmap.orientation_operators(d, b1, mesh1, normalize=True)
    b = fmap.orientation_operators(d * np.array([1.0, 5.0, 0.1]), b1, mesh1, normalize=True)
    np.testing.assert_allclose(a, b, atol=1e-12 * np.abs(a).max())
    raw = fmap.orientation_operators(d * np.array([1.0, 5.0, 0.1]), b1, mesh1)
    np.testing.assert_allclose(raw[1], 5.0 * fmap.orientation_operators(d, b1, mesh1)[1], rtol=1e-12, atol=1e-14)


# --------------------------------------------------------------------------- fix_constant, weight_norm


def test_constant_coefficient_is_the_fmap_of_the_constant_function(noisy_problem):
    _, _, b1, b2, _, _ = noisy_problem
    s = fmap.constant_coefficient(b1, b2)
    # the constant function 1 has coefficients Phi^+ 1 = (sqrt(area), 0, ...) on each shape
    c1, c2 = b1.project(np.ones(b1.n_vertices)), b2.project(np.ones(b2.n_vertices))
    np.testing.assert_allclose(c1[1:], 0.0, atol=1e-10)
    np.testing.assert_allclose(s, c2[0] / c1[0], rtol=1e-12)
    assert abs(s - 1.0) > 1e-3  # the bend changes the area: the coefficient is not 1


def test_constant_coefficient_needs_a_constant_first_function(bumpy_copy):
    _, _, _, b1, _ = bumpy_copy
    shifted = b1.__class__(b1.evals[1:], b1.evecs[:, 1:], b1.mass)
    with pytest.raises(ValueError, match="constant first basis function"):
        fmap.constant_coefficient(shifted, b1)


@pytest.mark.parametrize("path", ["closed", "direct", "lbfgs"])
def test_fix_constant_matches_dense_constrained_solve(noisy_problem, monkeypatch, path):
    """The first column is held at (s, 0, ..., 0); the other entries minimise the same
    energy, checked against the stacked system with the fixed unknowns eliminated."""
    mesh1, mesh2, b1, b2, F1, F2 = noisy_problem
    if path == "lbfgs":
        monkeypatch.setattr(fmap, "_DIRECT_MAX_UNKNOWNS", 0)
    kw = dict(descr_weight=0.7, lap_weight=0.05, resolvent_weight=0.5)
    wc, wo = (0.0, 0.0) if path == "closed" else (0.5, 0.5)
    C = fit_raw(F1, F2, b1, b2, descr_comm_weight=wc, orient_weight=wo, mesh1=mesh1, mesh2=mesh2,
                fix_constant=True, **kw)
    col0 = np.zeros(b2.k)
    col0[0] = fmap.constant_coefficient(b1, b2)
    np.testing.assert_array_equal(C[:, 0], col0)
    terms = []
    if wc:
        terms.append((fmap.multiplication_operators(F1, b1), fmap.multiplication_operators(F2, b2), wc))
        terms.append((fmap.orientation_operators(F1, b1, mesh1), fmap.orientation_operators(F2, b2, mesh2), wo))
    K, y = _stacked_system(b1.project(F1), b2.project(F2), b1.evals, b2.evals, op_terms=terms, **kw)
    fixed = np.zeros(C.shape, dtype=bool)
    fixed[:, 0] = True
    fixed = fixed.ravel()
    Kf = K[:, ~fixed]
    c_ref = np.zeros(C.size)
    c_ref[fixed] = col0
    c_ref[~fixed] = np.linalg.solve(Kf.T @ Kf, Kf.T @ (y - K[:, fixed] @ col0))
    C_ref = c_ref.reshape(C.shape)
    tol = 1e-5 if path == "lbfgs" else 1e-10
    np.testing.assert_allclose(C, C_ref, atol=tol * np.abs(C_ref).max())
    free = fit_raw(F1, F2, b1, b2, descr_comm_weight=wc, orient_weight=wo, mesh1=mesh1, mesh2=mesh2, **kw)
    assert np.abs(free[:, 0] - col0).max() > 1e-3  # the constraint is active


def test_fix_constant_keeps_the_exact_map(bumpy_copy):
    _, _, gt, B1, B2 = bumpy_copy
    b1, b2 = B1.truncate(8), B2.truncate(8)
    F1, F2 = _complete_descriptors(b1, gt, 19, seed=4)
    C = fit_raw(F1, F2, b1, b2, fix_constant=True)
    np.testing.assert_allclose(C, conversion.p2p_to_fmap(gt, b1, b2), atol=1e-8)


def test_expected_weight_norm_scales_are_random_map_averages(noisy_problem):
    """The 'expected' operator scale is the mean of ||C O1 - O2 C||^2 over random maps with
    orthonormal columns (k1 = 8 < k2 = 10); checked by Monte Carlo."""
    mesh1, mesh2, b1, b2, F1, F2 = noisy_problem
    rng = np.random.default_rng(3)
    for O1, O2 in ((fmap.multiplication_operators(F1, b1), fmap.multiplication_operators(F2, b2)),
                   (fmap.orientation_operators(F1, b1, mesh1), fmap.orientation_operators(F2, b2, mesh2))):
        vals = []
        for _ in range(3000):
            q, r = np.linalg.qr(rng.standard_normal((b2.k, b2.k)))
            C = (q * np.sign(np.diag(r)))[:, : b1.k]  # Haar-distributed columns
            vals.append(np.sum((np.einsum("ij,qjk->qik", C, O1) - np.einsum("qij,jk->qik", O2, C)) ** 2))
        expected = fmap._op_scale(O1, O2, "expected")
        np.testing.assert_allclose(np.mean(vals), expected, rtol=0.05)


def test_expected_weight_norm_equals_raw_weights_divided_by_the_scales(noisy_problem):
    mesh1, mesh2, b1, b2, F1, F2 = noisy_problem
    A2 = b2.project(F2)
    lap_mask = (b2.evals[:, None] - b1.evals[None, :]) ** 2
    O1, O2 = fmap.orientation_operators(F1, b1, mesh1), fmap.orientation_operators(F2, b2, mesh2)
    M1, M2 = fmap.multiplication_operators(F1, b1), fmap.multiplication_operators(F2, b2)
    m = min(b1.k, b2.k)
    tau_d = np.sum(A2[1:] ** 2)
    tau_l = lap_mask.sum() / b1.k
    tau_o = m * (np.sum(O1**2) / b1.k + np.sum(O2**2) / b2.k)  # traceless operators
    tau_c = m * (np.sum(M1**2) / b1.k + np.sum(M2**2) / b2.k
                 - 2 * np.sum(np.trace(M1, axis1=1, axis2=2) * np.trace(M2, axis1=1, axis2=2)) / (b1.k * b2.k))
    kw = dict(mesh1=mesh1, mesh2=mesh2)
    C = fmap.fit(F1, F2, b1, b2, lap_weight=3.0, orient_weight=0.5, descr_comm_weight=0.2, weight_norm="expected", **kw)
    ref = fit_raw(F1, F2, b1, b2, descr_weight=1.0 / tau_d, lap_weight=3.0 / tau_l, orient_weight=0.5 / tau_o,
                  descr_comm_weight=0.2 / tau_c, **kw)
    np.testing.assert_allclose(C, ref, atol=1e-10)
    # and it differs from the default scales
    C_sizes = fmap.fit(F1, F2, b1, b2, lap_weight=3.0, orient_weight=0.5, descr_comm_weight=0.2, **kw)
    assert np.abs(C_sizes - C).max() > 1e-3


def test_fix_constant_and_weight_norm_bad_input(noisy_problem):
    _, _, b1, b2, F1, F2 = noisy_problem
    with pytest.raises(ValueError, match="`weight_norm` must be one of"):
        fmap.fit(F1, F2, b1, b2, weight_norm="pyfm")
    with pytest.raises(TypeError, match="`fix_constant` must be a bool"):
        fmap.fit(F1, F2, b1, b2, fix_constant="yes")
    with pytest.raises(TypeError, match="`normalize_weights` must be a bool"):
        fmap.fit(F1, F2, b1, b2, normalize_weights="False")  # a non-empty string would read as True
    with pytest.raises(ValueError, match="`basis2` must hold at least 2 functions, got 1"):
        fmap.fit(F1, F2, b1, b2.truncate(1), weight_norm="expected")  # no non-constant coefficient to scale by
    fmap.fit(F1, F2, b1, b2.truncate(1), weight_norm="expected", normalize_weights=False)  # no scale: fine
