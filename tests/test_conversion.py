import numpy as np
import pytest

from geofmap import conversion, fmap
from geofmap.conversion import (
    adjoint_embeddings,
    features_to_p2p,
    fmap_to_p2p,
    icp,
    nearest_neighbors,
    p2p_to_fmap,
    proper_fmap,
    soft_p2p,
    soft_proper_fmap,
    soft_transfer,
    zoomout,
)
from geofmap.mesh import farthest_point_sampling
from geofmap.spectral import laplacian_basis


@pytest.fixture(scope="module")
def pair():
    from geofmap.shapes import demo_pair

    mesh1, mesh2, gt = demo_pair(3, bend=0.0, seed=3)
    return mesh1, mesh2, gt, laplacian_basis(mesh1, 60), laplacian_basis(mesh2, 60)


@pytest.fixture(scope="module")
def bent_pair():
    from geofmap.shapes import demo_pair

    mesh1, mesh2, gt = demo_pair(3, bend=0.2, seed=0)
    return mesh1, mesh2, gt, laplacian_basis(mesh1, 60), laplacian_basis(mesh2, 60)


def _brute_nn(ref, qry):
    return np.array([np.argmin(np.sum((ref - q) ** 2, axis=1)) for q in qry])


@pytest.mark.parametrize("d", [2, 8, 9, 30, 100])
def test_nearest_neighbors_against_brute_force(d, rng):
    ref = rng.standard_normal((700, d))
    qry = rng.standard_normal((300, d))
    qry[:40] = ref[rng.integers(0, 700, 40)] + 1e-10 * rng.standard_normal((40, d))  # near-ties
    np.testing.assert_array_equal(nearest_neighbors(ref, qry), _brute_nn(ref, qry))
    # block size does not change the result
    np.testing.assert_array_equal(nearest_neighbors(ref, qry, block_size=7), _brute_nn(ref, qry))


def test_nearest_neighbors_ties_and_degenerate_rows(rng):
    ref = rng.standard_normal((50, 20))
    ref[7] = ref[3]  # duplicated reference row: the lowest index wins
    qry = np.vstack([ref[3], np.zeros((5, 20))])
    ref_zero = np.zeros((10, 20))  # every distance equal
    assert nearest_neighbors(ref, qry)[0] == 3
    np.testing.assert_array_equal(nearest_neighbors(ref_zero, qry), 0)
    # large offsets (bad float32 conditioning) are still exact
    ref_far = rng.standard_normal((300, 12)) * 1e-3 + 1e3
    qry_far = ref_far[::3] + 1e-7
    np.testing.assert_array_equal(nearest_neighbors(ref_far, qry_far), np.arange(0, 300, 3))


def test_nearest_neighbors_bad_input():
    with pytest.raises(ValueError, match="same number of columns"):
        nearest_neighbors(np.zeros((3, 2)), np.zeros((3, 3)))
    with pytest.raises(ValueError, match="reference.*at least one row"):
        nearest_neighbors(np.zeros((0, 3)), np.zeros((3, 3)))
    with pytest.raises(ValueError, match="query.*2-D"):
        nearest_neighbors(np.zeros((3, 3)), np.zeros(3))


def test_identity_round_trip(pair):
    mesh1, _, _, b1, _ = pair
    n = mesh1.n_vertices
    C = p2p_to_fmap(np.arange(n), b1, b1)
    np.testing.assert_allclose(C, np.eye(b1.k), atol=1e-10)  # evecs are M-orthonormal
    np.testing.assert_array_equal(fmap_to_p2p(C, b1, b1), np.arange(n))
    np.testing.assert_array_equal(fmap_to_p2p(C, b1, b1, method="pullback"), np.arange(n))


def test_ground_truth_round_trip_on_exact_copy(pair):
    _, _, gt, b1, b2 = pair
    C = p2p_to_fmap(gt, b1, b2)
    # shape (k2, k1), and the p2p of the exact map is the ground truth
    assert C.shape == (b2.k, b1.k)
    np.testing.assert_array_equal(fmap_to_p2p(C, b1, b2), gt)
    np.testing.assert_array_equal(fmap_to_p2p(C, b1, b2, method="pullback"), gt)
    # an orthogonal C transports the basis exactly: Phi2 C = Phi1[gt]
    np.testing.assert_allclose(b2.evecs @ C, b1.evecs[gt], atol=1e-6)


def test_p2p_to_fmap_against_formula(bent_pair, rng):
    _, _, _, b1, b2 = bent_pair
    p2p = rng.integers(0, b1.n_vertices, b2.n_vertices)
    ref = b2.evecs.T @ b2.mass.toarray() @ b1.evecs[p2p]
    np.testing.assert_allclose(p2p_to_fmap(p2p, b1, b2), ref, atol=1e-12)
    # rectangular bases: (k2, k1)
    assert p2p_to_fmap(p2p, b1.truncate(10), b2.truncate(20)).shape == (20, 10)


def test_fmap_to_p2p_against_brute_force(bent_pair, rng):
    _, _, _, b1, b2 = bent_pair
    C = rng.standard_normal((15, 12))
    emb1, emb2 = adjoint_embeddings(C, b1, b2)
    np.testing.assert_array_equal(emb1, b1.evecs[:, :12])
    np.testing.assert_allclose(emb2, b2.evecs[:, :15] @ C)
    np.testing.assert_array_equal(fmap_to_p2p(C, b1, b2), _brute_nn(emb1, emb2))
    np.testing.assert_array_equal(fmap_to_p2p(C, b1, b2, method="pullback"),
                                  _brute_nn(b1.evecs[:, :12] @ C.T, b2.evecs[:, :15]))


def test_features_to_p2p(rng):
    f1 = rng.standard_normal((80, 10))
    perm = rng.permutation(80)
    np.testing.assert_array_equal(features_to_p2p(f1, f1[perm]), perm)
    with pytest.raises(ValueError, match="same number of columns"):
        features_to_p2p(f1, f1[:, :3])


def test_soft_map_rows_and_transfer(bent_pair, rng):
    _, _, _, b1, b2 = bent_pair
    C = p2p_to_fmap(rng.integers(0, b1.n_vertices, b2.n_vertices), b1.truncate(20), b2.truncate(20))
    g1, g2 = adjoint_embeddings(C, b1, b2)
    pi = soft_p2p(g1, g2, temperature=0.07)
    assert pi.shape == (b2.n_vertices, b1.n_vertices)
    np.testing.assert_allclose(pi.sum(axis=1), 1.0, rtol=1e-12)
    assert np.all(pi >= 0)
    # row i, entry j from the formula
    s = g2[5] @ g1.T / 0.07
    ref = np.exp(s - s.max()) / np.exp(s - s.max()).sum()
    np.testing.assert_allclose(pi[5], ref, rtol=1e-10, atol=1e-300)
    vals = rng.standard_normal((b1.n_vertices, 3))
    for bs in (None, 13):
        np.testing.assert_allclose(soft_transfer(vals, g1, g2, block_size=bs), pi @ vals, rtol=1e-10, atol=1e-12)


def test_soft_map_euclidean_formula(bent_pair, rng):
    _, _, _, b1, b2 = bent_pair
    C = p2p_to_fmap(rng.integers(0, b1.n_vertices, b2.n_vertices), b1.truncate(10), b2.truncate(10))
    g1, g2 = adjoint_embeddings(C, b1, b2)
    pi = soft_p2p(g1, g2, temperature=0.5, similarity="euclidean")
    for i in (0, 7):  # brute force: exp(-|g2_i - g1_j|^2 / 2 / tau), normalised
        s = -0.5 * np.sum((g2[i] - g1) ** 2, axis=1) / 0.5
        ref = np.exp(s - s.max()) / np.exp(s - s.max()).sum()
        np.testing.assert_allclose(pi[i], ref, rtol=1e-9, atol=1e-300)


@pytest.mark.parametrize("similarity", ["euclidean", "dot"])
def test_soft_map_tends_to_hard_map(bent_pair, rng, similarity):
    _, _, gt, b1, b2 = bent_pair
    C = p2p_to_fmap(gt, b1.truncate(20), b2.truncate(20))
    g1, g2 = adjoint_embeddings(C, b1, b2)
    if similarity == "euclidean":
        hard = nearest_neighbors(g1, g2)
    else:
        hard = np.argmax(g2 @ g1.T, axis=1)  # the zero-temperature limit of the dot softmax
    errs = []
    for tau in (1e-1, 1e-2, 1e-3, 1e-5):
        pi = soft_p2p(g1, g2, temperature=tau, similarity=similarity)
        errs.append(1.0 - np.mean(pi[np.arange(len(hard)), hard]))
    assert errs[-1] < 1e-3 and errs == sorted(errs, reverse=True)
    np.testing.assert_array_equal(np.argmax(pi, axis=1), hard)


def test_proper_fmap_is_projection(bent_pair, rng):
    _, _, gt, b1, b2 = bent_pair
    b1, b2 = b1.truncate(20), b2.truncate(20)
    C_gt = p2p_to_fmap(gt, b1, b2)
    noisy = C_gt + 0.05 * rng.standard_normal(C_gt.shape)
    P = proper_fmap(noisy, b1, b2)
    np.testing.assert_allclose(P, p2p_to_fmap(fmap_to_p2p(noisy, b1, b2), b1, b2))
    # C_proper is a fixed point when its own adjoint map reproduces it (idempotent here)
    P2 = proper_fmap(P, b1, b2)
    assert np.linalg.norm(P2 - P) <= np.linalg.norm(P - noisy)


def test_soft_proper_fmap_tends_to_proper_fmap(bent_pair):
    _, _, gt, b1, b2 = bent_pair
    b1, b2 = b1.truncate(20), b2.truncate(20)
    C = p2p_to_fmap(gt, b1, b2)
    g1, g2 = adjoint_embeddings(C, b1, b2)
    hard = proper_fmap(C, b1, b2)
    soft = soft_proper_fmap(g1, g2, b1, b2, temperature=5e-7, similarity="euclidean")
    np.testing.assert_allclose(soft, hard, atol=1e-8)
    with pytest.raises(ValueError, match="features2.*rows"):
        soft_proper_fmap(g1, g2[:-1], b1, b2)


def test_zoomout_exact_pair_stays_exact(pair):
    _, _, gt, b1, b2 = pair
    C20 = p2p_to_fmap(gt, b1.truncate(20), b2.truncate(20))
    C = zoomout(C20, b1, b2, k_final=60)
    assert C.shape == (60, 60)
    np.testing.assert_allclose(C, p2p_to_fmap(gt, b1, b2), atol=1e-12)
    np.testing.assert_array_equal(fmap_to_p2p(C, b1, b2), gt)
    np.testing.assert_array_equal(fmap_to_p2p(zoomout(C20, b1, b2, k_final=60, method="adjoint"), b1, b2), gt)


def test_zoomout_against_reference_loop(bent_pair, rng):
    _, _, gt, b1, b2 = bent_pair
    C0 = p2p_to_fmap(gt, b1.truncate(10), b2.truncate(10)) + 0.1 * rng.standard_normal((10, 10))
    got = zoomout(C0, b1, b2, k_final=40, step=3)
    C, k = C0, 10
    M2 = b2.mass.toarray()
    while k < 40:
        p2p = _brute_nn(b1.evecs[:, :k] @ C.T, b2.evecs[:, :k])
        k = min(k + 3, 40)
        C = b2.evecs[:, :k].T @ M2 @ b1.evecs[p2p, :k]
    np.testing.assert_allclose(got, C, atol=1e-10)


def test_zoomout_improves_a_noisy_map(bent_pair, rng):
    mesh1, _, gt, b1, b2 = bent_pair
    C0 = p2p_to_fmap(gt, b1.truncate(15), b2.truncate(15)) + 0.15 * rng.standard_normal((15, 15))
    def err(C, k):
        p = fmap_to_p2p(C, b1.truncate(k), b2.truncate(k))
        return np.linalg.norm(mesh1.vertices[p] - mesh1.vertices[gt], axis=1).mean()
    assert err(zoomout(C0, b1, b2, k_final=50), 50) < 0.7 * err(C0, 15)
    s1 = farthest_point_sampling(mesh1.vertices, 400)
    s2 = farthest_point_sampling(bent_pair[1].vertices, 400)
    # subsampled iterations on 400 of 642 vertices: a smaller but clear gain
    assert err(zoomout(C0, b1, b2, k_final=50, samples1=s1, samples2=s2), 50) < 0.8 * err(C0, 15)


def test_zoomout_bad_input(pair):
    _, _, _, b1, b2 = pair
    C = np.eye(10)
    with pytest.raises(ValueError, match="k_final.*<= 60"):
        zoomout(C, b1, b2, k_final=61)
    with pytest.raises(ValueError, match="fmap_12.*shape"):
        zoomout(np.eye(30), b1, b2, k_final=20)
    with pytest.raises(ValueError, match="samples1.*samples2.*together"):
        zoomout(C, b1, b2, k_final=20, samples1=np.arange(30))
    with pytest.raises(ValueError, match="samples2.*at least"):
        zoomout(C, b1, b2, k_final=20, samples1=np.arange(10), samples2=np.arange(10))
    with pytest.raises(ValueError, match="method.*'adjoint', 'pullback'"):
        zoomout(C, b1, b2, k_final=20, method="sinkhorn")
    with pytest.raises(ValueError, match="step"):
        zoomout(C, b1, b2, k_final=20, step=0)


def test_icp_returns_orthogonal_map_and_fixes_rotation(pair, rng):
    _, _, gt, b1, b2 = pair
    k = 20
    C_gt = p2p_to_fmap(gt, b1.truncate(k), b2.truncate(k))
    q, _ = np.linalg.qr(np.eye(k) + 0.05 * rng.standard_normal((k, k)))
    q *= np.sign(np.diag(q))  # a small rotation, not a sign flip
    assert not np.array_equal(fmap_to_p2p(C_gt @ q, b1.truncate(k), b2.truncate(k)), gt)
    C = icp(C_gt @ q, b1, b2, n_iter=20)
    np.testing.assert_allclose(C.T @ C, np.eye(k), atol=1e-10)
    np.testing.assert_array_equal(fmap_to_p2p(C, b1.truncate(k), b2.truncate(k)), gt)
    with pytest.raises(ValueError, match="square"):
        icp(np.ones((3, 4)), b1, b2)


def test_bad_maps_and_bases(pair):
    _, _, gt, b1, b2 = pair
    with pytest.raises(ValueError, match=r"p2p_21.*index \[0, "):
        p2p_to_fmap(np.full(b2.n_vertices, b1.n_vertices), b1, b2)
    with pytest.raises(ValueError, match=r"p2p_21.*must have shape"):
        p2p_to_fmap(gt[:-1], b1, b2)
    with pytest.raises(TypeError, match="p2p_21.*integer"):
        p2p_to_fmap(gt + 0.5, b1, b2)
    with pytest.raises(ValueError, match="fmap_12.*k2, k1"):
        fmap_to_p2p(np.eye(61), b1, b2)
    with pytest.raises(ValueError, match="fmap_12.*2-D"):
        fmap_to_p2p(np.ones(3), b1, b2)
    with pytest.raises(ValueError, match="fmap_12.*NaN"):
        fmap_to_p2p(np.full((3, 3), np.nan), b1, b2)
    with pytest.raises(TypeError, match="basis1"):
        fmap_to_p2p(np.eye(3), np.eye(3), b2)
    with pytest.raises(ValueError, match="method"):
        fmap_to_p2p(np.eye(3), b1, b2, method="magic")
    with pytest.raises(ValueError, match="temperature"):
        soft_p2p(b1.evecs, b2.evecs, temperature=0.0)
    with pytest.raises(ValueError, match="similarity"):
        soft_p2p(b1.evecs, b2.evecs, similarity="cosine")
    with pytest.raises(ValueError, match="values1.*rows"):
        soft_transfer(np.zeros(3), b1.evecs, b2.evecs)


def test_fit_then_convert_on_exact_copy_recovers_ground_truth(pair, rng):
    # a quick end-to-end check through fmap.fit: complete descriptors, exact copy
    _, _, gt, b1, b2 = pair
    b1, b2 = b1.truncate(20), b2.truncate(20)
    F1 = b1.evecs @ rng.standard_normal((20, 40))
    C = fmap.fit(F1, F1[gt], b1, b2)
    np.testing.assert_array_equal(conversion.fmap_to_p2p(C, b1, b2), gt)


def test_zoomout_coarse_to_fine(bent_pair, rng):
    mesh1, mesh2, gt, b1, b2 = bent_pair
    C0 = p2p_to_fmap(gt, b1.truncate(15), b2.truncate(15)) + 0.1 * rng.standard_normal((15, 15))
    s1 = farthest_point_sampling(mesh1.vertices, 300)
    s2 = farthest_point_sampling(mesh2.vertices, 300)
    # k_full = k_final: sampled all the way, as without k_full
    np.testing.assert_array_equal(zoomout(C0, b1, b2, k_final=50, samples1=s1, samples2=s2, k_full=50),
                                  zoomout(C0, b1, b2, k_final=50, samples1=s1, samples2=s2))
    # switching at 40: the last iterations are the exact full-resolution ones from the sampled map at 40
    C40 = zoomout(C0, b1, b2, k_final=40, samples1=s1, samples2=s2)
    np.testing.assert_allclose(zoomout(C0, b1, b2, k_final=50, samples1=s1, samples2=s2, k_full=40),
                               zoomout(C40, b1, b2, k_final=50), atol=1e-12)
    with pytest.raises(ValueError, match="k_full.*only applies"):
        zoomout(C0, b1, b2, k_final=50, k_full=40)
    with pytest.raises(ValueError, match="k_full"):
        zoomout(C0, b1, b2, k_final=50, samples1=s1, samples2=s2, k_full=51)


def test_p2p_12_to_fmap_12_is_the_adjoint_direction(pair, bent_pair, rng):
    from geofmap.conversion import p2p_12_to_fmap_12

    _, _, gt, b1, b2 = pair
    inv = np.argsort(gt)  # p2p_12: vertex i of shape 1 is vertex inv[i] of shape 2
    # a bijection between equal-area vertices (a rigid copy): both directions give one map
    np.testing.assert_allclose(p2p_12_to_fmap_12(inv, b1, b2), p2p_to_fmap(gt, b1, b2), atol=1e-10)
    # against the formula, on a bent pair with a random (non-bijective) map
    _, _, _, c1, c2 = bent_pair
    p12 = rng.integers(0, c2.n_vertices, c1.n_vertices)
    ref = c2.evecs[p12].T @ c1.mass.toarray() @ c1.evecs
    np.testing.assert_allclose(p2p_12_to_fmap_12(p12, c1, c2), ref, atol=1e-12)
    assert p2p_12_to_fmap_12(p12, c1.truncate(7), c2.truncate(11)).shape == (11, 7)
    with pytest.raises(ValueError, match=r"p2p_12.*must have shape"):
        p2p_12_to_fmap_12(p12[:-1], c1, c2)
    with pytest.raises(ValueError, match=r"p2p_12.*index"):
        p2p_12_to_fmap_12(np.full(c1.n_vertices, c2.n_vertices), c1, c2)


def test_zoomout_bijective_without_coupling_is_two_zoomouts(bent_pair, rng):
    _, _, gt, b1, b2 = bent_pair
    inv = np.argsort(gt)
    C12 = p2p_to_fmap(gt, b1.truncate(12), b2.truncate(12)) + 0.1 * rng.standard_normal((12, 12))
    C21 = p2p_to_fmap(inv, b2.truncate(12), b1.truncate(12)) + 0.1 * rng.standard_normal((12, 12))
    got12, got21 = conversion.zoomout_bijective(C12, C21, b1, b2, k_final=40, step=2, bijectivity_weight=0.0)
    np.testing.assert_array_equal(got12, zoomout(C12, b1, b2, k_final=40, step=2))
    np.testing.assert_array_equal(got21, zoomout(C21, b2, b1, k_final=40, step=2))


def test_zoomout_bijective_exact_pair_stays_exact(pair):
    _, _, gt, b1, b2 = pair
    inv = np.argsort(gt)
    assert np.array_equal(gt[inv], np.arange(gt.size))  # the demo pair's truth is a permutation
    C12 = p2p_to_fmap(gt, b1.truncate(20), b2.truncate(20))
    C21 = p2p_to_fmap(inv, b2.truncate(20), b1.truncate(20))
    c12, c21 = conversion.zoomout_bijective(C12, C21, b1, b2, k_final=60)
    assert c12.shape == c21.shape == (60, 60)
    np.testing.assert_allclose(c12, p2p_to_fmap(gt, b1, b2), atol=1e-12)
    np.testing.assert_array_equal(fmap_to_p2p(c12, b1, b2, method="pullback"), gt)
    np.testing.assert_array_equal(fmap_to_p2p(c21, b2, b1, method="pullback"), inv)


def test_zoomout_bijective_against_reference_loop(bent_pair, rng):
    _, _, gt, b1, b2 = bent_pair
    C12 = p2p_to_fmap(gt, b1.truncate(10), b2.truncate(10)) + 0.1 * rng.standard_normal((10, 10))
    C21 = p2p_to_fmap(np.argsort(gt), b2.truncate(10), b1.truncate(10)) + 0.1 * rng.standard_normal((10, 10))
    w = 0.5
    got12, got21 = conversion.zoomout_bijective(C12, C21, b1, b2, k_final=30, step=4, bijectivity_weight=w)
    M1, M2 = b1.mass.toarray(), b2.mass.toarray()
    P1, P2 = b1.evecs, b2.evecs
    c12, c21, k = C12, C21, 10
    while k < 30:
        p21 = np.array([np.argmin(np.sum((P1[:, :k] @ c12.T - P2[i, :k]) ** 2, 1)
                                  + w * np.sum((P1[:, :k] @ c21 - P2[i, :k]) ** 2, 1)) for i in range(P2.shape[0])])
        p12 = np.array([np.argmin(np.sum((P2[:, :k] @ c21.T - P1[j, :k]) ** 2, 1)
                                  + w * np.sum((P2[:, :k] @ c12 - P1[j, :k]) ** 2, 1)) for j in range(P1.shape[0])])
        k = min(k + 4, 30)
        c12 = P2[:, :k].T @ M2 @ P1[p21, :k]
        c21 = P1[:, :k].T @ M1 @ P2[p12, :k]
    np.testing.assert_allclose(got12, c12, atol=1e-10)
    np.testing.assert_allclose(got21, c21, atol=1e-10)


def test_zoomout_bijective_makes_the_two_maps_more_consistent(bent_pair):
    mesh1, _, gt, b1, b2 = bent_pair

    def measures(c12, c21):
        p21, p12 = fmap_to_p2p(c12, b1, b2, method="pullback"), fmap_to_p2p(c21, b2, b1, method="pullback")
        round_trip = np.mean(p12[p21] == np.arange(p21.size))  # vertex of shape 2 -> 1 -> back to itself
        return round_trip, np.linalg.norm(mesh1.vertices[p21] - mesh1.vertices[gt], axis=1).mean()

    for seed in range(3):
        rng = np.random.default_rng(seed)
        C12 = p2p_to_fmap(gt, b1.truncate(15), b2.truncate(15)) + 0.15 * rng.standard_normal((15, 15))
        C21 = p2p_to_fmap(np.argsort(gt), b2.truncate(15), b1.truncate(15)) + 0.15 * rng.standard_normal((15, 15))
        trip0, err0 = measures(*conversion.zoomout_bijective(C12, C21, b1, b2, k_final=50, bijectivity_weight=0))
        trip1, err1 = measures(*conversion.zoomout_bijective(C12, C21, b1, b2, k_final=50))
        # measured: round trips 0.79 / 0.93 / 0.86 -> 0.94 / 0.96 / 0.94; errors within 0.9x-1.25x
        assert trip1 > trip0 + 0.02
        assert err1 < 1.4 * err0


def test_zoomout_bijective_bad_input(pair):
    _, _, _, b1, b2 = pair
    C = np.eye(10)
    with pytest.raises(ValueError, match="`fmap_21` must have shape \\(10, 12\\)"):
        conversion.zoomout_bijective(np.eye(12, 10), np.eye(12, 10), b1, b2, k_final=20)
    with pytest.raises(ValueError, match="bijectivity_weight"):
        conversion.zoomout_bijective(C, C, b1, b2, k_final=20, bijectivity_weight=-1.0)
    with pytest.raises(ValueError, match="bijectivity_weight"):
        conversion.zoomout_bijective(C, C, b1, b2, k_final=20, bijectivity_weight=float("nan"))
    with pytest.raises(ValueError, match="k_final.*<= 60"):
        conversion.zoomout_bijective(C, C, b1, b2, k_final=61)
    with pytest.raises(ValueError, match="fmap_21"):
        conversion.zoomout_bijective(C, np.eye(70), b1, b2, k_final=60)
    with pytest.raises(TypeError, match="basis2"):
        conversion.zoomout_bijective(C, C, b1, "b2", k_final=20)


def test_nearest_neighbors_far_from_origin_against_brute_force(rng):
    """Points offset far beyond their spread (1e7 against 1): the BLAS path centres on the
    reference mean, where expanding ``|q - r|^2`` at the raw coordinates cancels (183 of 500
    rows were wrong before it did)."""
    ref = rng.standard_normal((2000, 16)) + 1e7
    qry = rng.standard_normal((500, 16)) + 1e7
    np.testing.assert_array_equal(nearest_neighbors(ref, qry), _brute_nn(ref, qry))
    np.testing.assert_array_equal(nearest_neighbors(ref, qry, block_size=33), _brute_nn(ref, qry))


def test_nearest_neighbors_rejects_zero_columns():
    for d in (0,):
        with pytest.raises(ValueError, match="reference.*query.*at least one column"):
            nearest_neighbors(np.zeros((3, d)), np.zeros((2, d)))


def test_soft_map_stays_finite_at_a_tiny_temperature(bent_pair, rng):
    """``scores / tau`` would overflow at tau = 1e-310 (inf - inf = NaN rows): the row maximum
    goes first, so the map is the hard map, every row summing to 1."""
    _, _, gt, b1, b2 = bent_pair
    g1, g2 = adjoint_embeddings(p2p_to_fmap(gt, b1.truncate(20), b2.truncate(20)), b1, b2)
    for similarity, hard in (("dot", np.argmax(g2 @ g1.T, axis=1)), ("euclidean", nearest_neighbors(g1, g2))):
        pi = soft_p2p(g1, g2, temperature=1e-310, similarity=similarity)
        assert np.all(np.isfinite(pi)), similarity
        np.testing.assert_allclose(pi.sum(axis=1), 1.0, rtol=1e-12)
        np.testing.assert_array_equal(np.argmax(pi, axis=1), hard)
        vals = rng.standard_normal((b1.n_vertices, 2))
        np.testing.assert_allclose(soft_transfer(vals, g1, g2, temperature=1e-310, similarity=similarity),
                                   pi @ vals, rtol=1e-12)


def test_zoomout_of_a_non_square_map_already_at_k_final_is_square(bent_pair):
    """A (20, 10) map with k_final = 20 gets one iteration at 20 (it came back (20, 10) before):
    the result is the reference loop's single step, and zoomout_bijective likewise."""
    from geofmap.conversion import zoomout_bijective

    _, _, gt, b1, b2 = bent_pair
    C0 = p2p_to_fmap(gt, b1.truncate(10), b2.truncate(20))
    assert C0.shape == (20, 10)
    M2 = b2.mass.toarray()
    p2p = _brute_nn(b1.evecs[:, :10] @ C0.T, b2.evecs[:, :20])
    ref = b2.evecs[:, :20].T @ M2 @ b1.evecs[p2p, :20]
    got = zoomout(C0, b1, b2, k_final=20)
    assert got.shape == (20, 20)
    np.testing.assert_allclose(got, ref, atol=1e-10)
    c12, c21 = zoomout_bijective(C0, C0.T, b1, b2, k_final=20)
    assert c12.shape == c21.shape == (20, 20)
    # square and already at k_final: nothing to do, the map comes back as given
    np.testing.assert_array_equal(zoomout(got, b1, b2, k_final=20), got)


@pytest.mark.parametrize("shape", [(0, 5), (5, 0), (0, 0)])
def test_empty_fmaps_are_refused_by_name(pair, shape):
    from geofmap import diagnostics
    from geofmap.conversion import zoomout_bijective

    _, _, _, b1, b2 = pair
    c = np.zeros(shape)
    msg = "must have at least one row and one column"
    with pytest.raises(ValueError, match=f"`fmap_12` {msg}"):
        fmap_to_p2p(c, b1, b2)
    with pytest.raises(ValueError, match=f"`fmap_12` {msg}"):
        zoomout(c, b1, b2, k_final=10)
    with pytest.raises(ValueError, match=f"`fmap_12` {msg}"):
        zoomout_bijective(c, c.T, b1, b2, k_final=10)
    with pytest.raises(ValueError, match=f"`fmap_12` {msg}"):
        diagnostics.properness(c, b1, b2)
    with pytest.raises(ValueError, match=f"`fmap_12` {msg}"):
        diagnostics.orthogonality(c)


def test_feature_pairs_without_columns_are_named_in_every_caller():
    """Features of shape (n, 0) were reported by the nearest-neighbour search as its `reference`
    and `query`; the shared check of a feature pair names `features1` and `features2` for every
    caller (conversion as well as diagnostics)."""
    with pytest.raises(ValueError, match="`features1` and `features2` must have at least one column"):
        conversion.features_to_p2p(np.zeros((5, 0)), np.zeros((4, 0)))
