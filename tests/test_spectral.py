
import warnings

import numpy as np
import pytest
import scipy.linalg as sla
import scipy.sparse as sp

from geofmap import Mesh, spectral
from geofmap.laplacian import cotan_laplacian, mass_matrix
from geofmap.shapes import bumpy_shape, icosphere
from geofmap.spectral import SpectralBasis, eigenpairs, laplacian_basis


def _dense(mesh, k, kind="lumped"):
    L = cotan_laplacian(mesh.vertices, mesh.faces).toarray()
    M = mass_matrix(mesh.vertices, mesh.faces, kind=kind).toarray()
    return sla.eigh(L, M, subset_by_index=[0, k - 1])


def _assert_same_subspaces(evals, evecs, ref_vals, ref_vecs, M, rel_gap=1e-6):
    """Compare eigenvectors up to sign (and rotation inside repeated eigenvalues)."""
    k = evals.size
    scale = ref_vals.max()
    start = 0
    while start < k:
        stop = start + 1
        while stop < k and ref_vals[stop] - ref_vals[stop - 1] < rel_gap * scale:
            stop += 1
        if stop == k and start > 0:
            break  # the last cluster may continue past k: skip it
        overlap = ref_vecs[:, start:stop].T @ M @ evecs[:, start:stop]
        sv = np.linalg.svd(overlap, compute_uv=False)
        np.testing.assert_allclose(sv, 1.0, atol=1e-6)
        start = stop


@pytest.fixture(scope="module")
def bumpy2562():
    return bumpy_shape(4)


@pytest.mark.parametrize("kind", ["lumped", "full"])
def test_matches_dense_solver(bumpy2562, kind):
    k = 40
    basis = laplacian_basis(bumpy2562, k, mass=kind)
    ref_vals, ref_vecs = _dense(bumpy2562, k, kind)
    # eigenvalues to 1e-8 relative to the largest one (the criterion)
    assert np.max(np.abs(basis.evals - ref_vals)) / ref_vals.max() < 1e-8
    M = basis.mass.toarray()
    _assert_same_subspaces(basis.evals, basis.evecs, ref_vals, ref_vecs, M)


def test_conventions(bumpy):
    basis = laplacian_basis(bumpy, 30)
    ev, phi, M = basis.evals, basis.evecs, basis.mass
    assert np.all(np.diff(ev) >= 0)
    assert abs(ev[0]) < 1e-10 * ev[-1] and ev[1] > 0
    np.testing.assert_allclose(phi.T @ (M @ phi), np.eye(30), atol=1e-10)
    # the largest-magnitude entry of each eigenvector is positive
    idx = np.abs(phi).argmax(axis=0)
    assert np.all(phi[idx, np.arange(30)] > 0)
    # the first eigenvector is constant, 1 / sqrt(area)
    np.testing.assert_allclose(phi[:, 0], 1 / np.sqrt(bumpy.area), rtol=1e-8)
    L = cotan_laplacian(bumpy.vertices, bumpy.faces)
    np.testing.assert_allclose(L @ phi, (M @ phi) * ev, atol=1e-8 * ev[-1])


def test_deterministic_and_bit_identical(bumpy):
    a = laplacian_basis(bumpy, 20)
    b = laplacian_basis(bumpy, 20)
    np.testing.assert_array_equal(a.evals, b.evals)
    np.testing.assert_array_equal(a.evecs, b.evecs)


def test_sphere_spectrum_approaches_l_l_plus_1():
    basis = laplacian_basis(icosphere(4), 16)
    expected = np.concatenate([[l * (l + 1)] * (2 * l + 1) for l in range(4)])[:16].astype(float)
    assert abs(basis.evals[0]) < 1e-10
    # 2562 vertices: 0.43% measured on the first 16; 1e-2 leaves margin
    np.testing.assert_allclose(basis.evals[1:], expected[1:], rtol=1e-2)


def test_permutation_and_rigid_motion_invariance(exact_pair):
    mesh1, mesh2, p2p_21 = exact_pair
    b1, b2 = laplacian_basis(mesh1, 25), laplacian_basis(mesh2, 25)
    np.testing.assert_allclose(b2.evals, b1.evals, rtol=1e-9, atol=1e-12)
    # on non-repeated eigenvalues, the deterministic sign makes evecs equal after permuting
    gaps = np.diff(b1.evals)
    simple = [i for i in range(1, 24) if gaps[i - 1] > 1e-3 * b1.evals[-1] and gaps[i] > 1e-3 * b1.evals[-1]]
    assert simple
    np.testing.assert_allclose(b2.evecs[:, simple], b1.evecs[p2p_21][:, simple], atol=1e-7)


def test_small_mesh_uses_dense_path_consistently():
    m = icosphere(2)  # 162 vertices: dense solver
    basis = laplacian_basis(m, 161)
    ref, _ = _dense(m, 161)
    np.testing.assert_allclose(basis.evals, ref, rtol=1e-9, atol=1e-9)


def test_sparse_path_equals_dense_path():
    m = icosphere(3)  # 642 vertices, above the dense threshold
    L = cotan_laplacian(m.vertices, m.faces)
    M = mass_matrix(m.vertices, m.faces)
    ev, vec = eigenpairs(L, M, 30)
    ref, refvec = sla.eigh(L.toarray(), M.toarray(), subset_by_index=[0, 29])
    np.testing.assert_allclose(ev, ref, atol=1e-9 * ref.max())


def test_disconnected_mesh_warns():
    a, b = icosphere(2), icosphere(2)
    v = np.vstack([a.vertices, b.vertices + 5.0])
    f = np.vstack([a.faces, b.faces + a.n_vertices])
    with pytest.warns(UserWarning, match="2 connected components"):
        basis = laplacian_basis(Mesh(v, f), 5)
    assert np.sum(basis.evals < 1e-8) == 2


def test_point_cloud_basis_with_robust_laplacian():
    pytest.importorskip("robust_laplacian")
    m = icosphere(3)
    cloud = Mesh(m.vertices)
    basis = laplacian_basis(cloud, 10, laplacian="robust")
    # a point-cloud Laplacian of the unit sphere: l(l+1) within a few percent
    np.testing.assert_allclose(basis.evals[1:4], 2.0, rtol=0.05)
    with pytest.raises(ValueError, match="point cloud"):
        laplacian_basis(cloud, 10)


def test_cache_round_trip(tmp_path, bumpy, monkeypatch):
    a = laplacian_basis(bumpy, 12, cache_dir=tmp_path)
    files = list(tmp_path.iterdir())
    assert len(files) == 1 and files[0].suffix == ".npz"
    with np.load(files[0], allow_pickle=False) as z:  # readable without pickle
        assert "evecs" in z
    monkeypatch.setattr(spectral, "eigenpairs", lambda *a, **k: pytest.fail("cache was not used"))
    b = laplacian_basis(bumpy, 12, cache_dir=tmp_path)
    np.testing.assert_array_equal(a.evals, b.evals)
    np.testing.assert_array_equal(a.evecs, b.evecs)
    assert abs(a.mass - b.mass).max() == 0
    monkeypatch.undo()
    # another k, laplacian or mesh is another entry
    laplacian_basis(bumpy, 13, cache_dir=tmp_path)
    assert len(list(tmp_path.iterdir())) == 2


def test_corrupt_cache_is_recomputed(tmp_path, bumpy):
    a = laplacian_basis(bumpy, 8, cache_dir=tmp_path)
    (path,) = tmp_path.iterdir()
    path.write_bytes(b"not an npz")
    with pytest.warns(RuntimeWarning, match="unreadable cache"):
        b = laplacian_basis(bumpy, 8, cache_dir=tmp_path)
    np.testing.assert_array_equal(a.evecs, b.evecs)
    c = laplacian_basis(bumpy, 8, cache_dir=tmp_path)  # rewritten atomically, readable again
    np.testing.assert_array_equal(a.evecs, c.evecs)
    assert [p.name for p in tmp_path.iterdir()] == [path.name]


@pytest.mark.parametrize("damage", ["truncated", "byte_flipped", "empty"])
def test_damaged_cache_is_recomputed(tmp_path, bumpy, damage):
    """A half-copied or bit-rotted cache file (zipfile.BadZipFile, EOFError: not the ValueError
    of a file that is no npz at all) is recomputed too, not an error on every later call."""
    a = laplacian_basis(bumpy, 8, cache_dir=tmp_path)
    (path,) = tmp_path.iterdir()
    raw = path.read_bytes()
    if damage == "truncated":
        raw = raw[: len(raw) // 2]
    elif damage == "byte_flipped":  # inside the evecs array: a CRC error on reading it
        i = raw.index(b"evecs.npy") + 400
        raw = raw[:i] + bytes([raw[i] ^ 0xFF]) + raw[i + 1:]
    else:
        raw = b""
    path.write_bytes(raw)
    with pytest.warns(RuntimeWarning, match="unreadable cache"):
        b = laplacian_basis(bumpy, 8, cache_dir=tmp_path)
    np.testing.assert_array_equal(a.evecs, b.evecs)
    np.testing.assert_array_equal(laplacian_basis(bumpy, 8, cache_dir=tmp_path).evecs, a.evecs)  # rewritten


def test_spectral_basis_is_frozen_and_read_only(bumpy):
    basis = laplacian_basis(bumpy, 10)
    with pytest.raises(ValueError):
        basis.evecs[0, 0] = 1.0
    with pytest.raises(ValueError):
        basis.evals[0] = 1.0
    with pytest.raises(ValueError):
        basis.mass.data[0] = 1.0
    with pytest.raises(AttributeError):
        basis.evals = np.zeros(10)


def test_project_reconstruct_truncate(bumpy, rng):
    basis = laplacian_basis(bumpy, 20)
    c = rng.standard_normal((20, 3))
    np.testing.assert_allclose(basis.project(basis.reconstruct(c)), c, atol=1e-10)
    f = rng.standard_normal(bumpy.n_vertices)
    proj = basis.reconstruct(basis.project(f))
    # M-orthogonal projection: the residual is M-orthogonal to the basis
    np.testing.assert_allclose(basis.project(f - proj), 0, atol=1e-10)
    t = basis.truncate(5)
    assert t.k == 5 and t.n_vertices == bumpy.n_vertices
    np.testing.assert_array_equal(t.evecs, basis.evecs[:, :5])
    with pytest.raises(ValueError, match="k must be <= 20|`k` must be <= 20"):
        basis.truncate(21)
    with pytest.raises(ValueError, match="values.*642 rows"):
        basis.project(np.zeros(5))
    with pytest.raises(ValueError, match="coeffs.*20 rows"):
        basis.reconstruct(np.zeros(5))


def test_spectral_basis_validation(bumpy):
    M = mass_matrix(bumpy.vertices, bumpy.faces)
    n = bumpy.n_vertices
    with pytest.raises(ValueError, match="evecs.*match"):
        SpectralBasis(np.zeros(3), np.zeros((n, 4)), M)
    with pytest.raises(TypeError, match="mass.*sparse"):
        SpectralBasis(np.zeros(3), np.zeros((n, 3)), np.eye(n))
    with pytest.raises(ValueError, match="mass.*shape"):
        SpectralBasis(np.zeros(3), np.zeros((n - 1, 3)), M)
    with pytest.raises(ValueError, match="ascending"):
        SpectralBasis(np.array([0.0, 2, 1]), np.zeros((n, 3)), M)


def test_eigenpairs_bad_input(bumpy):
    L = cotan_laplacian(bumpy.vertices, bumpy.faces)
    M = mass_matrix(bumpy.vertices, bumpy.faces)
    n = bumpy.n_vertices
    with pytest.raises(TypeError, match="`L` must be a scipy sparse"):
        eigenpairs(L.toarray(), M, 3)
    with pytest.raises(ValueError, match="`L` and `M` must have the same shape"):
        eigenpairs(L, M[:-1, :-1], 3)
    with pytest.raises(ValueError, match="`M` must be square"):
        eigenpairs(L, M[:-1], 3)
    with pytest.raises(ValueError, match=f"`k` must be <= {n - 1}"):
        eigenpairs(L, M, n)
    with pytest.raises(ValueError, match="`k` must be >= 1"):
        eigenpairs(L, M, 0)
    with pytest.raises(TypeError, match="`k` must be an integer"):
        eigenpairs(L, M, 2.5)
    bad = L.copy()
    bad.data[0] = np.nan
    with pytest.raises(ValueError, match="`L` contains NaN"):
        eigenpairs(bad, M, 3)
    with pytest.raises(ValueError, match="`M` must have a positive diagonal"):
        eigenpairs(L, sp.csr_matrix((n, n)), 3)
    # libigl's sign (-L) and a non-symmetric L went through silently, each solver returning
    # another wrong spectrum
    with pytest.raises(ValueError, match="`L` must be positive semi-definite.*negation"):
        eigenpairs(-L, M, 3)
    skew = sp.csr_matrix(L + sp.triu(L, 1) * 0.1)
    with pytest.raises(ValueError, match=r"`L` must be symmetric, got max \|L - L\^T\|"):
        eigenpairs(skew, M, 3)
    with pytest.raises(ValueError, match="`M` must be symmetric"):
        eigenpairs(L, sp.csr_matrix(mass_matrix(bumpy.vertices, bumpy.faces, kind="full") + sp.triu(M, 1)
                                    + sp.diags(np.full(n, 1e-3), 1, shape=(n, n))), 3)
    # round-off asymmetry far below the tolerance is accepted
    eigenpairs(sp.csr_matrix(L + sp.triu(L, 1) * 1e-12), M, 3)
    with pytest.raises(ValueError, match=f"`k` must be <= {n - 1}"):
        laplacian_basis(bumpy, n)
    with pytest.raises(TypeError, match="mesh"):
        laplacian_basis(bumpy.vertices, 3)
    with pytest.raises(ValueError, match="mass.*'lumped', 'full'"):
        laplacian_basis(bumpy, 3, mass="voronoi")


# ---- descriptors -------------------------------------------------------------------


@pytest.fixture(scope="module")
def basis30():
    return laplacian_basis(bumpy_shape(3), 30)


def test_hks_against_loop(basis30):
    times = np.array([0.01, 0.1, 1.0])
    got = spectral.hks(basis30, times)
    ref = np.zeros((basis30.n_vertices, 3))
    for i in range(basis30.k):
        for j, t in enumerate(times):
            ref[:, j] += np.exp(-t * max(basis30.evals[i], 0)) * basis30.evecs[:, i] ** 2
    np.testing.assert_allclose(got, ref, rtol=1e-12)
    auto = spectral.hks(basis30, n_times=7)
    assert auto.shape == (basis30.n_vertices, 7) and np.all(auto > 0)
    # heat is conserved: sum_x M_x HKS(x, t) = sum_i exp(-t lambda_i)
    np.testing.assert_allclose(basis30.mass.diagonal() @ got, np.exp(-np.outer(np.clip(basis30.evals, 0, None), times)).sum(0))


def test_wks_against_loop(basis30):
    energies = np.log(basis30.evals[[3, 10, 20]])
    sigma = 0.4
    got = spectral.wks(basis30, energies, sigma=sigma)
    ref = np.zeros((basis30.n_vertices, 3))
    for j, e in enumerate(energies):
        w = np.array([np.exp(-((e - np.log(l)) ** 2) / (2 * sigma**2)) for l in basis30.evals[1:]])
        ref[:, j] = (basis30.evecs[:, 1:] ** 2) @ w / w.sum()
    np.testing.assert_allclose(got, ref, rtol=1e-12)
    auto = spectral.wks(basis30, n_energies=50)
    assert auto.shape == (basis30.n_vertices, 50) and np.all(np.isfinite(auto))


def test_landmark_descriptors_against_loop(basis30):
    lm = np.array([3, 100])
    times = np.array([0.05, 0.5])
    got = spectral.hks_landmarks(basis30, lm, times)
    phi, ev = basis30.evecs, np.clip(basis30.evals, 0, None)
    ref = np.stack([(phi * (np.exp(-t * ev) * phi[l])) .sum(1) for l in lm for t in times], axis=1)
    np.testing.assert_allclose(got, ref, rtol=1e-10, atol=1e-14)
    # the wave-kernel variant at landmark l, energy e has the same structure
    e, sigma = np.log(basis30.evals[[5, 15]]), 0.5
    got = spectral.wks_landmarks(basis30, lm, e, sigma=sigma)
    w = np.exp(-((e[None] - np.log(basis30.evals[1:, None])) ** 2) / (2 * sigma**2))
    w /= w.sum(0)
    ref = np.stack([(phi[:, 1:] * (w[:, j] * phi[l, 1:])).sum(1) for l in lm for j in range(2)], axis=1)
    np.testing.assert_allclose(got, ref, rtol=1e-10, atol=1e-14)


def test_descriptors_are_permutation_equivariant(exact_pair):
    mesh1, mesh2, p2p_21 = exact_pair
    b1, b2 = laplacian_basis(mesh1, 30), laplacian_basis(mesh2, 30)
    # HKS and WKS only use phi^2 and eigenvalues: invariant to signs and rotations in eigenspaces
    # only when eigenspaces are complete; 30 ends inside no cluster for this shape
    np.testing.assert_allclose(spectral.wks(b2, n_energies=32), spectral.wks(b1, n_energies=32)[p2p_21], rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(spectral.hks(b2, n_times=5), spectral.hks(b1, n_times=5)[p2p_21], rtol=1e-6, atol=1e-9)


def test_normalize_descriptors(basis30):
    d = spectral.normalize_descriptors(spectral.wks(basis30, n_energies=32), basis30)
    np.testing.assert_allclose(np.einsum("ij,ij->j", d, basis30.mass @ d), 1.0)
    with pytest.raises(ValueError, match="all-zero column"):
        spectral.normalize_descriptors(np.zeros((basis30.n_vertices, 2)), basis30)
    with pytest.raises(ValueError, match="descr.*rows"):
        spectral.normalize_descriptors(np.ones((3, 2)), basis30)


def test_descriptor_bad_input(basis30):
    with pytest.raises(ValueError, match="times.*> 0"):
        spectral.hks(basis30, [-1.0])
    with pytest.raises(ValueError, match="times.*empty"):
        spectral.hks(basis30, [])
    with pytest.raises(ValueError, match="sigma"):
        spectral.wks(basis30, [1.0, 2.0], sigma=0.0)
    with pytest.raises(ValueError, match="landmarks.*index"):
        spectral.hks_landmarks(basis30, [10_000])
    with pytest.raises(ValueError, match="landmarks.*at least one"):
        spectral.wks_landmarks(basis30, np.array([], dtype=int))
    with pytest.raises(TypeError, match="basis"):
        spectral.wks(np.zeros((3, 3)))
    with pytest.raises(ValueError, match="two non-zero eigenvalues"):
        spectral.wks(basis30.truncate(2))
    with pytest.raises(ValueError, match="n_energies"):
        spectral.wks(basis30, n_energies=0)


def test_wks_default_energies_never_cross(basis30):
    """pyFM's range ``[log l_min + 2 sigma, log l_max - 2 sigma]`` with sigma = 7 span / n
    empties at n = 28 and reverses below: refused by name, where the energies came back
    identical (n = 28) or running backwards beyond the spectrum (n < 28) before."""
    log_ev = np.log(basis30.evals[basis30.evals > 1e-8 * basis30.evals.max()])
    span = log_ev[-1] - log_ev[0]
    for n in (1, 8, 16, 28):
        with pytest.raises(ValueError, match=f"`n_energies` = {n} is too few.*n_energies > 28"):
            spectral.wks(basis30, n_energies=n)
        with pytest.raises(ValueError, match="`n_energies`.*too few"):
            spectral.wks_landmarks(basis30, [0, 5], n_energies=n)
    d = spectral.wks(basis30, n_energies=29)  # the first that holds: 29 distinct, ascending energies
    assert d.shape == (basis30.n_vertices, 29) and np.linalg.matrix_rank(d) > 1
    # an explicit sigma: the same inset, refused past span / 4 with the bound in the message
    with pytest.raises(ValueError, match=f"`sigma` = .* too large.*sigma < {span / 4:.4g}"):
        spectral.wks(basis30, n_energies=8, sigma=span / 4 * 1.01)
    assert spectral.wks(basis30, n_energies=8, sigma=span / 5).shape == (basis30.n_vertices, 8)
    # the explicit-energies path is left as given
    assert spectral.wks(basis30, [1.0, 1.5], sigma=10.0).shape == (basis30.n_vertices, 2)


@pytest.mark.parametrize("solver", ["slicing", "arpack", "dense"])
def test_every_solver_matches_dense(bumpy2562, solver):
    L = cotan_laplacian(bumpy2562.vertices, bumpy2562.faces)
    M = mass_matrix(bumpy2562.vertices, bumpy2562.faces)
    ev, vec = eigenpairs(L, M, 40, solver=solver)
    ref_vals, ref_vecs = _dense(bumpy2562, 40)
    assert np.max(np.abs(ev - ref_vals)) / ref_vals.max() < 1e-8
    _assert_same_subspaces(ev, vec, ref_vals, ref_vecs, M.toarray())


def test_slicing_across_several_slices_and_clusters(monkeypatch):
    import geofmap._eigsolve as fast

    # k = 120 on the sphere: two slices, eigenvalues with multiplicities 2l + 1 (up to 21)
    monkeypatch.setattr(fast, "_SLICE_TARGET", 56)
    m = icosphere(4)
    L = cotan_laplacian(m.vertices, m.faces)
    M = mass_matrix(m.vertices, m.faces)
    ev, vec = eigenpairs(L, M, 120, solver="slicing")
    ref_vals, ref_vecs = sla.eigh(L.toarray(), M.toarray(), subset_by_index=[0, 119])
    assert np.max(np.abs(ev - ref_vals)) / ref_vals.max() < 1e-8
    np.testing.assert_allclose(vec.T @ (M @ vec), np.eye(120), atol=1e-8)
    _assert_same_subspaces(ev, vec, ref_vals, ref_vecs, M.toarray(), rel_gap=1e-4)


def test_slicing_on_faust_at_k128_equals_arpack(faust_mesh):
    L = cotan_laplacian(faust_mesh.vertices, faust_mesh.faces)
    M = mass_matrix(faust_mesh.vertices, faust_mesh.faces)
    ev, vec = eigenpairs(L, M, 128, solver="slicing")
    ref, ref_vec = eigenpairs(L, M, 128, solver="arpack")
    assert np.max(np.abs(ev - ref)) / ref.max() < 1e-8
    _assert_same_subspaces(ev, vec, ref, ref_vec, M)


def test_slicing_failure_warns_and_falls_back(bumpy2562, monkeypatch):
    import geofmap._eigsolve as fast

    def broken(*args, **kwargs):
        raise RuntimeError("inertia counts do not reconcile")

    monkeypatch.setattr(fast, "fast_eigenpairs", broken)
    L = cotan_laplacian(bumpy2562.vertices, bumpy2562.faces)
    M = mass_matrix(bumpy2562.vertices, bumpy2562.faces)
    with pytest.warns(RuntimeWarning, match="slicing eigensolver failed.*using ARPACK"):
        ev, _ = eigenpairs(L, M, 10, solver="slicing")
    ref, _ = _dense(bumpy2562, 10)
    assert np.max(np.abs(ev - ref)) / ref.max() < 1e-8


def test_solver_argument_is_checked(bumpy):
    L = cotan_laplacian(bumpy.vertices, bumpy.faces)
    with pytest.raises(ValueError, match="solver.*'auto'"):
        eigenpairs(L, mass_matrix(bumpy.vertices, bumpy.faces), 3, solver="lobpcg")
    with pytest.raises(ValueError, match="slicing.*diagonal"):
        eigenpairs(L, mass_matrix(bumpy.vertices, bumpy.faces, kind="full"), 3, solver="slicing")


def test_arpack_misses_on_identical_components_are_caught_by_inertia():
    """Three coincident copies of an icosphere, full mass (ARPACK's path): single-vector Lanczos
    skipped copies of a repeated eigenvalue, and the basis was not the k smallest (two
    eigenvalues off by up to 0.15). The inertia count sees it and the dense solver redoes it."""
    from geofmap.laplacian import laplacian_and_mass
    from geofmap.spectral import _arpack_missed

    m = icosphere(3)
    mesh = Mesh(np.vstack([m.vertices] * 3), np.vstack([m.faces + i * m.n_vertices for i in range(3)]))
    L, M = laplacian_and_mass(mesh, mass="full")
    ref = sla.eigh(L.toarray(), M.toarray(), eigvals_only=True, subset_by_index=[0, 99])
    # whether ARPACK itself misses copies here depends on its build (it does with the scipy of
    # .ci/run, not with scipy 1.13): the warning and the dense redo follow exactly when it does
    from geofmap.spectral import _arpack

    raw = np.sort(_arpack(L, M, 100, L.shape[0], False, 0)[0])
    if np.abs(raw - ref).max() > 1e-6 * ref.max():
        with pytest.warns(RuntimeWarning, match=r"ARPACK skipped at least 1 eigenpair.*using the dense solver"):
            evals, evecs = eigenpairs(L, M, 100, solver="arpack")
    else:
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            evals, evecs = eigenpairs(L, M, 100, solver="arpack")
    np.testing.assert_allclose(evals, ref, atol=1e-9 * ref.max())
    np.testing.assert_allclose(evecs.T @ (M @ evecs), np.eye(100), atol=1e-8)
    # the count itself: a right result misses nothing, one with a copy dropped misses it
    assert _arpack_missed(L, M, ref) == 0
    top = ref[-1]
    clipped = np.concatenate([ref[ref < top * 0.999][:-1], [top]])  # one eigenvalue below the top left out
    assert _arpack_missed(L, M, clipped) >= 1
    # a spectrum without repeats is not checked (no factorisation)
    assert _arpack_missed(L, M, np.array([0.0, 1.0, 2.0])) == 0


def test_slicing_residual_check_is_relative_to_the_eigenvalues(monkeypatch, bumpy2562):
    """The final residual check scales with the spectrum: on a shape in other units
    (eigenvalues x 1e-4) a wrong pair with residual 1e-4 lambda_i is refused; the old absolute
    floor of 1e-6 let it through (1e-4 * lambda_k is about 1e-7 here)."""
    import geofmap._eigsolve as fast

    L = cotan_laplacian(bumpy2562.vertices * 100.0, bumpy2562.faces)  # lambda x 1e-4
    M = mass_matrix(bumpy2562.vertices * 100.0, bumpy2562.faces)
    lam, vec = fast.fast_eigenpairs(L, M, 40)
    assert lam.max() < 1e-2
    real = fast._solve_slices

    def off(A, k, seed):  # each eigenvalue 1e-4 too large, the vectors right
        lam, Y = real(A, k, seed)
        return lam * (1 + 1e-4), Y

    monkeypatch.setattr(fast, "_solve_slices", off)
    monkeypatch.setattr(fast, "_refine", lambda A, Y, scale: (off_lam, Y))
    off_lam = lam * (1 + 1e-4)
    with pytest.raises(RuntimeError, match="has residual"):
        fast.fast_eigenpairs(L, M, 40)


def test_slicing_with_narrow_slices_cut_at_clusters(monkeypatch):
    import geofmap._eigsolve as fast

    monkeypatch.setattr(fast, "_SLICE_TARGET", 20)  # planned cuts land inside sphere clusters
    m = icosphere(4)
    L = cotan_laplacian(m.vertices, m.faces)
    M = mass_matrix(m.vertices, m.faces)
    ev, vec = fast.fast_eigenpairs(L, M, 64)
    ref = sla.eigh(L.toarray(), M.toarray(), subset_by_index=[0, 63], eigvals_only=True)
    assert np.max(np.abs(ev - ref)) / ref.max() < 1e-8
    np.testing.assert_allclose(vec.T @ (M @ vec), np.eye(64), atol=1e-8)


def test_slicing_narrows_slices_under_the_krylov_memory_bound(monkeypatch):
    import geofmap._eigsolve as fast

    m = icosphere(4)
    L = cotan_laplacian(m.vertices, m.faces)
    M = mass_matrix(m.vertices, m.faces)
    n = m.n_vertices
    # a bound that holds a basis of 30-wide slices only: k = 90 needs 3 slices, not 1
    monkeypatch.setattr(fast, "_KRYLOV_BYTES", int(2.6 * 8 * n * 30))
    widths = []
    real_goal = fast._Goal

    def spy(x_lo, lam_below, need, *args):
        widths.append(need)
        return real_goal(x_lo, lam_below, need, *args)

    monkeypatch.setattr(fast, "_Goal", spy)
    ev, vec = fast.fast_eigenpairs(L, M, 90)
    assert len(widths) >= 3 and max(widths) <= 30
    ref = sla.eigh(L.toarray(), M.toarray(), subset_by_index=[0, 89], eigvals_only=True)
    assert np.max(np.abs(ev - ref)) / ref.max() < 1e-8
    np.testing.assert_allclose(vec.T @ (M @ vec), np.eye(90), atol=1e-8)


def test_slice_count_follows_the_target_and_the_krylov_bound(monkeypatch):
    import geofmap._eigsolve as fast

    monkeypatch.setattr(fast, "_SLICE_TARGET", 100)
    monkeypatch.setattr(fast, "_KRYLOV_BYTES", 256 * 2**20)
    assert fast._n_slices(5000, 30) == 1
    assert fast._n_slices(5000, 128) == 1
    assert fast._n_slices(5000, 200) == 2
    assert fast._n_slices(5000, 260) == 3
    # 500k vertices: 256 MiB holds a basis for 25 pairs (2.6 vectors each), so 128 -> 6 slices
    assert fast._n_slices(500_000, 128) == 6
    # 2M vertices: the bound allows only 6 pairs, slices never go below 16: 128 / 16 = 8
    assert fast._n_slices(2_000_000, 128) == 8


def test_slicing_recovers_multiplicities_above_the_block_size():
    import geofmap._eigsolve as fast

    # two disjoint spheres: every eigenvalue doubles (multiplicities up to 2 * 9 = 18 > block 8)
    a = icosphere(3)
    v = np.vstack([a.vertices, a.vertices + 3.0])
    f = np.vstack([a.faces, a.faces + a.n_vertices])
    L = cotan_laplacian(v, f)
    M = mass_matrix(v, f)
    ev, vec = fast.fast_eigenpairs(L, M, 60)
    ref = sla.eigh(L.toarray(), M.toarray(), subset_by_index=[0, 59], eigvals_only=True)
    assert np.max(np.abs(ev - ref)) / ref.max() < 1e-8
    np.testing.assert_allclose(vec.T @ (M @ vec), np.eye(60), atol=1e-8)


@pytest.mark.parametrize("solver", ["slicing", "arpack"])
def test_superlu_fallback_without_cholespy(bumpy2562, monkeypatch, solver):
    import sys

    monkeypatch.setitem(sys.modules, "cholespy", None)  # `import cholespy` now raises ImportError
    L = cotan_laplacian(bumpy2562.vertices, bumpy2562.faces)
    M = mass_matrix(bumpy2562.vertices, bumpy2562.faces)
    ev, _ = eigenpairs(L, M, 70, solver=solver)
    ref, _ = _dense(bumpy2562, 70)
    assert np.max(np.abs(ev - ref)) / ref.max() < 1e-8


def _sliver_sphere(eps: float, frac: float = 0.05, seed: int = 0) -> Mesh:
    """icosphere(4) with 5 % of its faces split 1-to-3 at a point ``eps`` off an edge's
    midpoint: sliver triangles whose cotan weights reach ~1e10 (a raw scan has such)."""
    m = icosphere(4)
    v, f = np.array(m.vertices), np.array(m.faces)
    rng = np.random.default_rng(seed)
    pick = set(rng.choice(len(f), int(frac * len(f)), replace=False).tolist())
    faces = [fi for i, fi in enumerate(f) if i not in pick]
    for i in sorted(pick):
        a, b, c = f[i]
        mid = 0.5 * (v[a] + v[b])
        v = np.vstack([v, mid + eps * (v[c] - mid)])
        q = len(v) - 1
        faces += [[a, b, q], [b, c, q], [c, a, q]]
    return Mesh(v, np.array(faces))


def test_slicing_on_sliver_triangles_equals_dense():
    import geofmap._eigsolve as fast

    m = _sliver_sphere(1e-7)
    L = cotan_laplacian(m.vertices, m.faces)
    M = mass_matrix(m.vertices, m.faces)
    s = 1.0 / np.sqrt(M.diagonal())
    A = (sp.diags(s) @ L @ sp.diags(s)).tocsc()
    A = (0.5 * (A + A.T)).tocsc()
    assert A.diagonal().max() > 1e9  # lambda_max ~ 1e10: the case this test is about
    # the Lanczos slices alone leave residuals above the final check (x ~200 here) ...
    lam, Y = fast._solve_slices(A, 128, 0)
    assert fast._residuals(A, lam, Y).max() > 1e-6 * lam.max()
    # ... which the refinement step removes: no fallback, the dense solver's eigenpairs
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ev, vec = fast.fast_eigenpairs(L, M, 128)
    ref_vals, ref_vecs = sla.eigh(L.toarray(), M.toarray(), subset_by_index=[0, 127])
    # the dense solver is itself only accurate to ~eps * lambda_max ~ 1e-6 here
    assert np.max(np.abs(ev - ref_vals)) / ref_vals.max() < 1e-7
    np.testing.assert_allclose(vec.T @ (M @ vec), np.eye(128), atol=1e-10)
    res = np.linalg.norm(L @ vec - (M @ vec) * ev, axis=0) / np.linalg.norm(M @ vec, axis=0)
    assert res.max() < 1e-6 * ev.max()
    _assert_same_subspaces(ev, vec, ref_vals, ref_vecs, M.toarray(), rel_gap=1e-4)


def test_slicing_on_the_smal_r_lion_needs_no_fallback():
    """The real mesh behind the sliver refinement (docs/conventions.md): lambda_max ~ 3.5e8."""
    import geofmap._eigsolve as fast
    from geofmap.io import load_mesh
    from tests.conftest import data_path

    m = load_mesh(data_path("SMAL_r", "shapes_train", "450-122410176-lions-natural-habitat.off"))
    L = cotan_laplacian(m.vertices, m.faces)
    M = mass_matrix(m.vertices, m.faces)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ev, vec = fast.fast_eigenpairs(L, M, 128)
    ref, _ = eigenpairs(L, M, 128, solver="arpack")
    assert np.max(np.abs(ev - ref)) / ref.max() < 1e-10
    np.testing.assert_allclose(vec.T @ (M @ vec), np.eye(128), atol=1e-10)


def test_clamp_roundoff_zeroes_only_round_off_negatives():
    from geofmap.spectral import _clamp_roundoff

    got = _clamp_roundoff(np.array([-3e-13, -0.0, 2.0, 2.0 + 1e-9, 6.0]))
    assert got.tolist() == [0.0, 0.0, 2.0, 2.0 + 1e-9, 6.0]
    assert not np.signbit(got[:2]).any()  # exactly +0.0: prints as 0., not -0.
    genuine = np.array([-0.5, 1.0, 3.0])  # an operator that is not PSD: kept as it is
    assert _clamp_roundoff(genuine).tolist() == genuine.tolist()
    assert _clamp_roundoff(np.array([-1e-7, 1e4])).tolist() == [0.0, 1e4]  # tolerance relative to the spectrum
    assert _clamp_roundoff(np.array([-1e-5, 1e4])).tolist() == [-1e-5, 1e4]


@pytest.mark.parametrize("solver", ["dense", "arpack"])
def test_eigenpairs_spectrum_of_a_closed_mesh_is_never_negative(solver):
    from geofmap.shapes import icosphere

    basis = laplacian_basis(icosphere(2), 6, solver=solver)
    assert not np.signbit(basis.evals).any()  # never negative, never -0.0
    assert basis.evals[0] < 1e-10 and basis.evals[1] == pytest.approx(2.0, rel=0.05)
