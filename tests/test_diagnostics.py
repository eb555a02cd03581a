"""Tests of :mod:`geofmap.diagnostics`.

- Theorem 3.1 of Attaiki & Ovsjanikov (2023) as property tests: part (1) with hypothesis
  over shapes, sizes and features; part (2) with features that are *not* a permutation of
  each other but whose least-squares map is still basis-aligning.
- Each metric against its formula written out in the test (brute-force nearest neighbours,
  explicit projections, hand-computed values).
- :func:`diagnose` and :class:`DiagnosticReport` against the individual functions.
- Every error path, with ``match=``.
"""

from __future__ import annotations

import json
from functools import lru_cache

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from geofmap import Mesh, conversion, fmap
from geofmap.diagnostics import (
    DiagnosticReport,
    basis_alignment,
    bijectivity,
    completeness,
    coverage,
    diagnose,
    fm_nn_agreement,
    laplacian_commutativity,
    orthogonality,
    properness,
)
from geofmap.shapes import demo_pair, icosphere, random_rotation
from geofmap.spectral import laplacian_basis

# --------------------------------------------------------------------------- helpers

K_MAX = 30


@lru_cache(maxsize=None)
def _copy_pair(subdivisions, seed):
    """A bumpy shape and its permuted, rigidly moved copy, with ``K_MAX`` eigenpairs each.

    Cached: hypothesis draws the same few pairs many times (~0.02 s a basis)."""
    mesh1, mesh2, gt = demo_pair(subdivisions, bend=0.0, seed=seed)
    return mesh1, mesh2, gt, laplacian_basis(mesh1, K_MAX), laplacian_basis(mesh2, K_MAX)


def _rigid_copy(mesh, seed):
    """A rotated, translated copy of ``mesh`` with shuffled vertices, and its ``p2p_21``."""
    rng = np.random.default_rng(seed)
    v = mesh.vertices @ random_rotation(rng).T + rng.standard_normal(3)
    perm = rng.permutation(mesh.n_vertices)
    inv = np.empty_like(perm)
    inv[perm] = np.arange(perm.size)
    return Mesh(v[perm], inv[mesh.faces]), perm


def _brute_nn(ref, qry):
    """Index of the nearest row of ``ref`` for each row of ``qry``, one row at a time."""
    return np.array([int(np.argmin(np.sum((ref - q) ** 2, axis=1))) for q in qry])


@pytest.fixture(scope="module")
def pair():
    """A 162-vertex shape, its permuted rigid copy, the truth and 16 eigenpairs each."""
    return _copy_pair(2, 0)[:3] + tuple(b.truncate(16) for b in _copy_pair(2, 0)[3:])


@pytest.fixture(scope="module")
def noisy_map(pair):
    """A (10, 8) map far from proper: the ground truth plus noise."""
    _, _, gt, B1, B2 = pair
    b1, b2 = B1.truncate(8), B2.truncate(10)
    rng = np.random.default_rng(1)
    return conversion.p2p_to_fmap(gt, b1, b2) + 0.3 * rng.standard_normal((10, 8)), b1, b2


# --------------------------------------------------------------------------- Theorem 3.1


def _check_theorem_part_1(gt, b1, b2, F1, F2):
    C = fmap.fit(F1, F2, b1, b2)
    C_gt = conversion.p2p_to_fmap(gt, b1, b2)
    # C_opt = C_gt: C_gt A1 = A2 exactly, so the only error is rounding times cond(A1) (~1e-13)
    np.testing.assert_allclose(C, C_gt, atol=1e-8)
    # proper: C_proper = C_gt, so ||C - C_proper||^2 ~ (1e-13)^2 * k^2; 1e-16 is far above
    # that and far below a wrong adjoint map (one wrong vertex changes C_proper by ~1e-2)
    assert properness(C, b1, b2) < 1e-16
    # basis-aligning: Phi2 C = Pi Phi1 up to the eigenbases' agreement (~1e-13 per entry,
    # relative eigenvalue gaps >= 4e-4 for k <= 30 on these shapes); Phi1 entries are ~0.1
    assert basis_alignment(C, b1, b2) < 1e-8
    # both conversions recover the truth exactly: the nearest other row of Phi1 (k >= 3) or of
    # F1 is >= 1e-4 away, the query's error ~1e-13
    np.testing.assert_array_equal(conversion.fmap_to_p2p(C, b1, b2), gt)
    np.testing.assert_array_equal(conversion.features_to_p2p(F1, F2), gt)
    assert fm_nn_agreement(C, b1, b2, F1, F2) == 1.0
    # complete: the share outside the span is rounding of the M-orthonormality (~1e-15)
    assert completeness(F1, b1) == pytest.approx(1.0, abs=1e-12)
    assert completeness(F2, b2) == pytest.approx(1.0, abs=1e-12)


@settings(max_examples=30, deadline=None, derandomize=True, database=None)
@given(
    subdivisions=st.sampled_from([2, 3]),
    shape_seed=st.integers(0, 3),
    k1=st.integers(3, 24),
    extra_k2=st.integers(0, 6),
    extra_p=st.integers(0, 12),
    feature_seed=st.integers(0, 2**32 - 1),
)
@example(subdivisions=3, shape_seed=1, k1=24, extra_k2=6, extra_p=0, feature_seed=0)  # largest k, square A
@example(subdivisions=2, shape_seed=3, k1=20, extra_k2=0, extra_p=12, feature_seed=1)
def test_theorem_3_1_part_1_property(subdivisions, shape_seed, k1, extra_k2, extra_p, feature_seed):
    """Complete features with F2 = Pi F1 give C_opt = C_gt, proper and basis-aligning, and the
    adjoint and feature nearest-neighbour maps both equal the truth."""
    _, _, gt, B1, B2 = _copy_pair(subdivisions, shape_seed)
    b1, b2 = B1.truncate(k1), B2.truncate(k1 + extra_k2)  # k2 >= k1: Pi Phi1 lies in span(Phi2)
    A = np.random.default_rng(feature_seed).standard_normal((k1, k1 + extra_p))  # full row rank a.s.
    F1 = b1.evecs @ A
    _check_theorem_part_1(gt, b1, b2, F1, F1[gt])


@pytest.mark.parametrize("k", [4, 9, 16])  # ends of the icosphere's eigenvalue clusters
def test_theorem_3_1_part_1_with_repeated_eigenvalues(k):
    """Inside an eigenvalue cluster the two bases differ by an arbitrary rotation (C_gt
    block-diagonal); the theorem still holds when k does not split a cluster."""
    mesh1 = icosphere(2)
    mesh2, gt = _rigid_copy(mesh1, seed=11)
    b1, b2 = laplacian_basis(mesh1, k), laplacian_basis(mesh2, k)
    C_gt = conversion.p2p_to_fmap(gt, b1, b2)
    assert np.abs(C_gt - np.diag(np.diag(C_gt))).max() > 0.1  # genuinely non-diagonal
    F1 = b1.evecs @ np.random.default_rng(k).standard_normal((k, k + 5))
    _check_theorem_part_1(gt, b1, b2, F1, F1[gt])


@pytest.mark.parametrize("residual_scale", [0.0, 1.0, 5.0])
def test_theorem_3_1_part_2_basis_aligning_map_and_complete_features(pair, residual_scale):
    """Part (2): if C_opt is basis-aligning and F1, F2 are complete, the feature NN map equals
    the adjoint map. F2 = Phi2 (C_gt A1 + R) with R A1^T = 0 keeps C_opt = C_gt (basis-aligning
    on an exact copy) while F2 != Pi F1: the theorem is then not a restatement of part (1)."""
    _, _, gt, B1, B2 = pair
    b1, b2 = B1.truncate(10), B2.truncate(10)
    rng = np.random.default_rng(2)
    A1 = rng.standard_normal((10, 16))
    R = residual_scale * rng.standard_normal((10, 16))
    R -= R @ np.linalg.pinv(A1) @ A1  # rows of R orthogonal to the row space of A1
    C_gt = conversion.p2p_to_fmap(gt, b1, b2)
    F1, F2 = b1.evecs @ A1, b2.evecs @ (C_gt @ A1 + R)
    if residual_scale:
        assert np.abs(F2 - F1[gt]).max() > 0.1 * residual_scale  # the features really differ
    # C_opt: least squares with A1 of full row rank; R A1^+ = 0 (rounding ~1e-14 * |R|)
    C_opt = fmap.fit(F1, F2, b1, b2)
    np.testing.assert_allclose(C_opt, C_gt, atol=1e-8 * max(1.0, residual_scale))
    assert basis_alignment(C_opt, b1, b2) < 1e-8  # basis-aligning, see part (1) for the bound
    p2p_adjoint = conversion.fmap_to_p2p(C_opt, b1, b2)
    p2p_features = conversion.features_to_p2p(F1, F2)
    # ||F1[j] - F2[i]||^2 = ||F1[j] - F1[gt_i]||^2 + ||(Phi2 R)_i||^2 (cross term A1 R^T = 0):
    # the nearest row is gt_i, with a margin of the spread of F1's rows (>= 1e-4)
    np.testing.assert_array_equal(p2p_features, p2p_adjoint)
    np.testing.assert_array_equal(p2p_adjoint, gt)
    assert fm_nn_agreement(C_opt, b1, b2, F1, F2) == 1.0


def test_theorem_3_1_hypotheses_matter(pair):
    """Control: a residual *not* orthogonal to A1 makes C_opt non-basis-aligning, and the
    two maps then disagree; the diagnostics see it."""
    _, _, gt, B1, B2 = pair
    b1, b2 = B1.truncate(10), B2.truncate(10)
    rng = np.random.default_rng(2)
    A1 = rng.standard_normal((10, 16))
    F1 = b1.evecs @ A1
    F2 = b2.evecs @ (conversion.p2p_to_fmap(gt, b1, b2) @ A1 + rng.standard_normal((10, 16)))
    C_opt = fmap.fit(F1, F2, b1, b2)
    # measured: basis alignment ~9, properness ~9, agreement ~0.24 (thresholds leave wide margins)
    assert basis_alignment(C_opt, b1, b2) > 1.0
    assert properness(C_opt, b1, b2) > 1.0
    assert fm_nn_agreement(C_opt, b1, b2, F1, F2) < 0.9


# --------------------------------------------------------------------------- metrics vs formulas


@pytest.mark.parametrize("k1,k2", [(6, 6), (8, 10)])  # k-d tree (dim <= 8) and BLAS (dim > 8) searches
def test_properness_and_basis_alignment_against_brute_force(pair, k1, k2):
    _, _, gt, B1, B2 = pair
    b1, b2 = B1.truncate(k1), B2.truncate(k2)
    C = conversion.p2p_to_fmap(gt, b1, b2) + 0.3 * np.random.default_rng(k1).standard_normal((k2, k1))
    emb2 = b2.evecs @ C
    p2p = _brute_nn(b1.evecs, emb2)
    assert np.mean(p2p == gt) < 0.9  # far from proper: a non-trivial nearest-neighbour problem
    C_proper = b2.evecs.T @ (b2.mass.toarray() @ b1.evecs[p2p])  # Phi2^T M2 Pi21 Phi1
    # same sums in another order: rounding only (~1e-15 relative)
    assert properness(C, b1, b2) == pytest.approx(np.sum((C - C_proper) ** 2), rel=1e-10)
    value = np.sum((emb2 - b1.evecs[p2p]) ** 2)
    assert basis_alignment(C, b1, b2, squared=True) == pytest.approx(value, rel=1e-10)
    assert basis_alignment(C, b1, b2) == pytest.approx(np.sqrt(value), rel=1e-10)
    # a map smaller than the bases uses their leading functions
    assert properness(C, B1, B2) == pytest.approx(properness(C, b1, b2), rel=1e-12)


@pytest.mark.parametrize("mass", ["lumped", "full"])
def test_completeness_against_explicit_projection(pair, mass):
    mesh1 = pair[0]
    basis = laplacian_basis(mesh1, 12, mass=mass)  # full mass: a non-diagonal M-norm
    M = basis.mass.toarray()
    rng = np.random.default_rng(3)
    for _ in range(4):
        F = rng.standard_normal((mesh1.n_vertices, 5)) + basis.evecs @ rng.standard_normal((12, 5))
        P_F = basis.evecs @ (basis.evecs.T @ (M @ F))  # Phi Phi^+ F
        R = F - P_F
        expected = 1 - np.trace(R.T @ M @ R) / np.trace(F.T @ M @ F)
        value = completeness(F, basis)
        assert 0.0 <= value <= 1.0
        assert 0.05 < value < 0.95  # a mixed case, neither end of the range
        # Pythagoras in the M-norm holds to the basis' orthonormality (~1e-14)
        assert value == pytest.approx(expected, abs=1e-10)
    # a single column (1-D) is accepted
    assert completeness(F[:, 0], basis) == pytest.approx(completeness(F[:, :1], basis), abs=1e-15)


def test_completeness_span_and_high_frequency(pair):
    mesh1, _, _, B1, _ = pair
    basis = B1.truncate(10)
    rng = np.random.default_rng(4)
    a = rng.standard_normal((10, 3))
    F = B1.evecs[:, :10] @ a
    assert completeness(F, basis) == pytest.approx(1.0, abs=1e-12)  # in the span, rounding only
    # add eps * phi_14 (an eigenfunction outside the basis, M-orthogonal to it): the share in
    # the basis is |a|^2 / (|a|^2 + eps^2 * 3) exactly
    for eps in (0.1, 1.0, 10.0):
        G = F + eps * B1.evecs[:, [14]]
        expected = np.sum(a**2) / (np.sum(a**2) + 3 * eps**2)
        value = completeness(G, basis)
        assert value < 1.0
        assert value == pytest.approx(expected, abs=1e-12)  # orthonormality rounding ~1e-14
    # a purely high-frequency function has (almost) nothing in the basis
    assert completeness(B1.evecs[:, 15], basis) < 1e-20
    # the constant function is phi_0 (up to scale): complete
    assert completeness(np.full(mesh1.n_vertices, -2.0), basis) == pytest.approx(1.0, abs=1e-12)


def test_orthogonality_values():
    rng = np.random.default_rng(5)
    assert orthogonality(np.eye(7)) == 0.0
    Q, _ = np.linalg.qr(rng.standard_normal((7, 7)))
    assert orthogonality(Q) < 1e-26  # Q^T Q = I to ~1e-15 per entry
    Q_tall, _ = np.linalg.qr(rng.standard_normal((9, 5)))  # (k2, k1) with orthonormal columns
    assert orthogonality(Q_tall) < 1e-26
    assert orthogonality(2 * np.eye(4)) == pytest.approx(4 * 3.0**2)  # ||4I - I||^2, exact in floats
    C = rng.standard_normal((6, 4))
    assert orthogonality(C) == pytest.approx(np.sum((C.T @ C - np.eye(4)) ** 2), rel=1e-12)


def test_bijectivity_values():
    rng = np.random.default_rng(6)
    Q, _ = np.linalg.qr(rng.standard_normal((6, 6)))
    assert bijectivity(Q, Q.T) < 1e-26  # Q^T Q = I to rounding
    assert bijectivity(2 * np.eye(5), np.eye(5)) == 5.0  # ||2I - I||^2
    C12 = rng.standard_normal((8, 5))
    assert bijectivity(C12, np.linalg.pinv(C12)) < 1e-24  # left inverse: C21 C12 = I_5
    C21 = rng.standard_normal((5, 8))
    assert bijectivity(C12, C21) == pytest.approx(np.sum((C21 @ C12 - np.eye(5)) ** 2), rel=1e-12)


def test_laplacian_commutativity_values(pair):
    _, _, gt, B1, B2 = pair
    b1, b2 = B1.truncate(8), B2.truncate(10)
    assert laplacian_commutativity(np.eye(8), b1, b1) == 0.0
    assert laplacian_commutativity(np.eye(8), b1, b1, relative=False) == 0.0
    # one entry C[i, j] = 1: residual (l1_j - l2_i)^2, relative scale 1 * max(l)^2
    i, j = 7, 3
    C = np.zeros((10, 8))
    C[i, j] = 1.0
    raw = (b1.evals[j] - b2.evals[i]) ** 2
    assert laplacian_commutativity(C, b1, b2, relative=False) == pytest.approx(raw, rel=1e-14)
    scale = max(b1.evals.max(), b2.evals.max()) ** 2
    assert laplacian_commutativity(C, b1, b2) == pytest.approx(raw / scale, rel=1e-14)
    assert laplacian_commutativity(np.zeros((10, 8)), b1, b2) == 0.0  # no division by zero
    # an isometry commutes with the Laplacian: eigenvalues agree to ~1e-14 on an exact copy
    assert laplacian_commutativity(conversion.p2p_to_fmap(gt, b1, b2), b1, b2) < 1e-20


def test_coverage_values():
    assert coverage(np.array([0, 0, 2]), 4) == 0.5
    assert coverage(np.array([3, 1, 0, 2]), 4) == 1.0
    assert coverage(np.array([1, 1, 1]), 3) == pytest.approx(1 / 3)
    assert coverage(np.array([], dtype=int), 5) == 0.0


def test_fm_nn_agreement_against_direct_formula(pair):
    _, _, gt, B1, B2 = pair
    b1, b2 = B1.truncate(6), B2.truncate(6)
    rng = np.random.default_rng(7)
    C = conversion.p2p_to_fmap(gt, b1, b2) + 0.05 * rng.standard_normal((6, 6))
    F1 = rng.standard_normal((b1.n_vertices, 4))
    F2 = F1[gt] + 0.2 * rng.standard_normal((b2.n_vertices, 4))
    expected = np.mean(_brute_nn(b1.evecs, b2.evecs @ C) == _brute_nn(F1, F2))
    assert 0.0 < expected < 1.0  # a partial agreement, so the test can tell the rule apart
    assert fm_nn_agreement(C, b1, b2, F1, F2) == expected


# --------------------------------------------------------------------------- diagnose / report


@pytest.fixture(scope="module")
def report_inputs(noisy_map, pair):
    C, b1, b2 = noisy_map
    _, _, gt = pair[:3]
    rng = np.random.default_rng(8)
    F1 = rng.standard_normal((b1.n_vertices, 5))
    F2 = F1[gt] + 0.1 * rng.standard_normal((b2.n_vertices, 5))
    C21 = rng.standard_normal((8, 10))
    return C, b1, b2, F1, F2, C21


def test_diagnose_matches_the_individual_functions(report_inputs, pair):
    C, b1, b2, F1, F2, C21 = report_inputs
    report = diagnose(C, b1, b2, features1=F1, features2=F2, fmap_21=C21)
    p2p = conversion.fmap_to_p2p(C, b1, b2)
    # the same formulas, possibly through different code: rounding only
    expected = dict(
        k1=8, k2=10,
        properness=properness(C, b1, b2),
        basis_alignment=basis_alignment(C, b1, b2),
        orthogonality=orthogonality(C),
        laplacian_commutativity=laplacian_commutativity(C, b1, b2),
        coverage=coverage(p2p, b1.n_vertices),
        bijectivity=bijectivity(C, C21),
        completeness1=completeness(F1, b1),
        completeness2=completeness(F2, b2),
        fm_nn_agreement=fm_nn_agreement(C, b1, b2, F1, F2),
    )
    got = report.to_dict()
    assert set(got) == set(expected)
    for name, value in expected.items():
        assert got[name] == pytest.approx(value, rel=1e-12), name
    assert 0.0 < got["fm_nn_agreement"] < 1.0 and 0.0 < got["coverage"] < 1.0  # non-trivial values
    # bases larger than the map give the same report (their leading functions are used)
    report_big = diagnose(C, pair[3], pair[4], features1=F1, features2=F2, fmap_21=C21)
    for name, value in got.items():
        assert report_big.to_dict()[name] == pytest.approx(value, rel=1e-12), name


def test_diagnose_without_optional_inputs(report_inputs):
    C, b1, b2, F1, F2, C21 = report_inputs
    report = diagnose(C, b1, b2)
    assert report.bijectivity is None
    assert report.completeness1 is None and report.completeness2 is None
    assert report.fm_nn_agreement is None
    text = str(report)
    assert text.count("not run") == 4
    full = str(diagnose(C, b1, b2, features1=F1, features2=F2, fmap_21=C21))
    assert "not run" not in full
    only_bij = diagnose(C, b1, b2, fmap_21=C21)
    assert str(only_bij).count("not run") == 3
    assert only_bij.bijectivity == pytest.approx(bijectivity(C, C21), rel=1e-12)


def test_report_str_shows_every_value(report_inputs):
    C, b1, b2, F1, F2, C21 = report_inputs
    report = diagnose(C, b1, b2, features1=F1, features2=F2, fmap_21=C21)
    text = str(report)
    assert "10 x 8" in text  # k2 x k1
    for name, value in report.to_dict().items():
        if name not in ("k1", "k2"):
            assert f"{value:.6g}" in text, name
    for label in ("properness", "basis alignment", "orthogonality", "Laplacian commutativity", "coverage",
                  "bijectivity", "completeness of features1", "completeness of features2", "FM / NN agreement"):
        assert label in text


def test_report_to_dict_is_json_serialisable(report_inputs):
    C, b1, b2, F1, F2, C21 = report_inputs
    for report in (diagnose(C, b1, b2), diagnose(C, b1, b2, features1=F1, features2=F2, fmap_21=C21)):
        d = report.to_dict()
        assert json.loads(json.dumps(d, allow_nan=False)) == d  # plain floats / ints / None
        assert DiagnosticReport(**d) == report


# --------------------------------------------------------------------------- bad input


def test_bad_basis_types(noisy_map):
    C, b1, b2 = noisy_map
    F = np.ones((b1.n_vertices, 2))
    calls = [
        lambda: properness(C, "basis", b2),
        lambda: basis_alignment(C, b1, np.eye(3)),
        lambda: laplacian_commutativity(C, None, b2),
        lambda: fm_nn_agreement(C, b1, 3, F, F),
        lambda: diagnose(C, b1.evecs, b2),
    ]
    names = ["basis1", "basis2", "basis1", "basis2", "basis1"]
    for call, name in zip(calls, names):
        with pytest.raises(TypeError, match=f"`{name}` must be a geofmap.spectral.SpectralBasis"):
            call()
    with pytest.raises(TypeError, match="`basis` must be a geofmap.spectral.SpectralBasis"):
        completeness(F, "basis")


def test_bad_fmap(noisy_map):
    C, b1, b2 = noisy_map
    for func in (properness, basis_alignment, laplacian_commutativity, diagnose):
        with pytest.raises(ValueError, match=r"`fmap_12` has shape \(10, 9\) but the bases hold"):
            func(np.zeros((10, 9)), b1, b2)  # k1 = 9 > basis1.k = 8
        with pytest.raises(ValueError, match=r"`fmap_12` has shape \(11, 8\)"):
            func(np.zeros((11, 8)), b1, b2)
        with pytest.raises(ValueError, match="`fmap_12` must be 2-D"):
            func(np.zeros(8), b1, b2)
        with pytest.raises(TypeError, match="`fmap_12` must be an array"):
            func("C", b1, b2)
    with pytest.raises(ValueError, match="`fmap_12` contains 1 NaN"):
        orthogonality(np.array([[1.0, np.nan]]))
    with pytest.raises(ValueError, match="`fmap_12` must be 2-D"):
        orthogonality(np.ones(3))


def test_bad_features(noisy_map):
    C, b1, b2 = noisy_map
    n1, n2 = b1.n_vertices, b2.n_vertices
    F1, F2 = np.ones((n1, 3)), np.ones((n2, 3))
    for kwargs in (dict(features1=F1), dict(features2=F2)):
        with pytest.raises(ValueError, match="`features1` and `features2` must be given together"):
            diagnose(C, b1, b2, **kwargs)
    for func in (lambda a, b: diagnose(C, b1, b2, features1=a, features2=b),
                 lambda a, b: fm_nn_agreement(C, b1, b2, a, b)):
        with pytest.raises(ValueError, match=f"`features1` must have {n1} rows"):
            func(F1[:-1], F2)
        with pytest.raises(ValueError, match=f"`features2` must have {n2} rows"):
            func(F1, F2[:-2])
        with pytest.raises(ValueError, match="`features1` and `features2` must have the same number of columns"):
            func(F1, F2[:, :2])
    with pytest.raises(ValueError, match=f"`features` must have {n1} rows"):
        completeness(F1[:-1], b1)
    with pytest.raises(ValueError, match="`features` is identically zero"):
        completeness(np.zeros((n1, 2)), b1)
    F_nan = F1.copy()
    F_nan[5, 1] = np.nan
    with pytest.raises(ValueError, match="`features` contains 1 NaN"):
        completeness(F_nan, b1)
    with pytest.raises(ValueError, match="`features` must be 1-D or 2-D"):
        completeness(np.ones((n1, 2, 2)), b1)


def test_bad_fmap_21(noisy_map):
    C, b1, b2 = noisy_map  # C is (10, 8): fmap_21 must be (8, 10)
    for bad in (np.zeros((10, 8)), np.zeros((8, 9))):
        with pytest.raises(ValueError, match=r"`fmap_21` must have shape \(8, 10\)"):
            bijectivity(C, bad)
        with pytest.raises(ValueError, match=r"`fmap_21` must have shape \(8, 10\)"):
            diagnose(C, b1, b2, fmap_21=bad)
    with pytest.raises(ValueError, match="`fmap_21` must be 2-D"):
        bijectivity(C, np.zeros(80))
    with pytest.raises(ValueError, match="`fmap_12` must be 2-D"):
        bijectivity(np.zeros(80), np.zeros((8, 10)))


def test_bad_p2p_for_coverage():
    with pytest.raises(ValueError, match=r"`p2p_21` must index \[0, 3\)"):
        coverage(np.array([0, 3]), 3)
    with pytest.raises(ValueError, match=r"`p2p_21` must index \[0, 3\)"):
        coverage(np.array([-1, 0]), 3)
    with pytest.raises(TypeError, match="`p2p_21` must be an integer array"):
        coverage(np.array([0.5, 1.0]), 3)
    with pytest.raises(ValueError, match="`p2p_21` must be 1-D"):
        coverage(np.zeros((2, 2), dtype=int), 3)


@pytest.mark.parametrize("n1", [0, -1, 2.5, True])
def test_coverage_validates_n1(n1):
    with pytest.raises((ValueError, TypeError), match="n1"):
        coverage(np.array([], dtype=int), n1)



def test_theorem_3_1_on_a_real_faust_shape(faust_mesh):
    """Part (1) of Theorem 3.1 on FAUST_r tr_reg_000 and a permuted, rigidly moved copy."""
    from geofmap import Mesh
    from geofmap.conversion import features_to_p2p, fmap_to_p2p, p2p_to_fmap
    from geofmap.fmap import fit
    from geofmap.shapes import random_rotation
    from geofmap.spectral import laplacian_basis

    rng = np.random.default_rng(7)
    perm = rng.permutation(faust_mesh.n_vertices)  # vertex i of shape 2 is vertex perm[i] of shape 1
    inv = np.empty_like(perm)
    inv[perm] = np.arange(perm.size)
    moved = faust_mesh.vertices @ random_rotation(rng).T + np.array([0.3, -1.0, 2.0])
    mesh2 = Mesh(moved[perm], inv[faust_mesh.faces])
    b1, b2 = laplacian_basis(faust_mesh, 30), laplacian_basis(mesh2, 30)
    F1 = b1.evecs @ rng.standard_normal((30, 60))
    F2 = F1[perm]
    C = fit(F1, F2, b1, b2)
    np.testing.assert_allclose(C, p2p_to_fmap(perm, b1, b2), atol=1e-8)  # exact input, exact map
    assert properness(C, b1, b2) < 1e-16
    assert basis_alignment(C, b1, b2) < 1e-6
    np.testing.assert_array_equal(fmap_to_p2p(C, b1, b2), perm)
    np.testing.assert_array_equal(features_to_p2p(F1, F2), perm)


def test_bad_features_are_named(noisy_map):
    """An empty 1-D feature reached numpy's reshape (no argument named); in `diagnose` a zero
    feature was reported as `features` whichever of the two it was; feature arrays without
    columns were reported as the nearest-neighbour search's `reference` and `query`."""
    C, b1, b2 = noisy_map
    n1, n2 = b1.n_vertices, b2.n_vertices
    with pytest.raises(ValueError, match=rf"`features` must have {n1} rows \(one per vertex\), got shape \(0,\)"):
        completeness(np.zeros(0), b1)
    F1, F2 = np.ones((n1, 3)), np.ones((n2, 3))
    with pytest.raises(ValueError, match="`features1` is identically zero"):
        diagnose(C, b1, b2, features1=np.zeros((n1, 3)), features2=F2)
    with pytest.raises(ValueError, match="`features2` is identically zero"):
        diagnose(C, b1, b2, features1=F1, features2=np.zeros((n2, 3)))
    for func in (lambda a, b: diagnose(C, b1, b2, features1=a, features2=b),
                 lambda a, b: fm_nn_agreement(C, b1, b2, a, b)):
        with pytest.raises(ValueError, match="`features1` and `features2` must have at least one column"):
            func(np.zeros((n1, 0)), np.zeros((n2, 0)))


def test_empty_one_dimensional_features_are_named(noisy_map):
    """An empty 1-D feature array reached numpy's reshape ("cannot reshape array of size 0")
    in every function that takes a feature pair; now the error names the argument."""
    from geofmap.conversion import features_to_p2p

    C, b1, b2 = noisy_map
    n1, n2 = b1.n_vertices, b2.n_vertices
    for name, a, b in (("features1", np.zeros(0), np.ones(n2)), ("features2", np.ones(n1), np.zeros(0))):
        for func in (lambda a, b: fm_nn_agreement(C, b1, b2, a, b),
                     lambda a, b: diagnose(C, b1, b2, features1=a, features2=b),
                     features_to_p2p):
            with pytest.raises(ValueError, match=rf"`{name}` must have at least one row, got"):
                func(a, b)
