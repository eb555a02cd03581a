"""geofmap_learn.functional (and its nn.Module wrappers) against the NumPy core.

Conventions: ``fmap_12`` is ``(k2, k1)``, ``p2p_21`` is ``(n2,)`` (indices into shape 1),
``fmap_12 = Phi2^T M2 Phi1[p2p_21]``, a soft map ``pi_21`` is ``(n2, n1)`` row-stochastic.
Everything runs in float64 on small shapes.
"""

import numpy as np
import pytest

torch = pytest.importorskip("torch")

import scipy.linalg as sla  # noqa: E402

from geofmap import conversion, fmap  # noqa: E402
from geofmap.laplacian import laplacian_and_mass  # noqa: E402
from geofmap.shapes import bumpy_shape, icosphere  # noqa: E402
from geofmap.spectral import SpectralBasis, laplacian_basis, wks  # noqa: E402
from geofmap_learn import functional as F  # noqa: E402
from geofmap_learn import modules  # noqa: E402

DT = torch.float64


pytestmark = pytest.mark.usefixtures("one_torch_thread")


def T(a):
    return torch.tensor(np.asarray(a), dtype=DT)


def rand(gen, *shape):
    return torch.randn(*shape, dtype=DT, generator=gen)


@pytest.fixture
def gen():
    return torch.Generator().manual_seed(0)


@pytest.fixture(scope="module")
def pair():
    """Two different small shapes, bases (k1 = 12, k2 = 10) and descriptors.

    The descriptors are WKS (from a 40-eigenpair basis) plus random columns: WKS alone is so
    smooth that ``A1 = Phi1^T M1 F1`` is numerically rank-deficient (condition ~1e12), and
    the unregularised normal equations of the torch layer would not match the core's least
    squares to 1e-8 for a reason that has nothing to do with the code.
    """
    rng = np.random.default_rng(7)
    m1, m2 = bumpy_shape(2, seed=0), bumpy_shape(2, seed=1)
    B1, B2 = laplacian_basis(m1, 40), laplacian_basis(m2, 40)
    d1 = np.hstack([wks(B1, n_energies=32), rng.standard_normal((m1.n_vertices, 16))])
    d2 = np.hstack([wks(B2, n_energies=32), rng.standard_normal((m2.n_vertices, 16))])
    return {"b1": B1.truncate(12), "b2": B2.truncate(10), "B1": B1, "B2": B2, "d1": d1, "d2": d2}


def _torch_basis(b):
    return T(b.evecs), T(b.mass.diagonal()), T(b.evals)


# ---------------------------------------------------------------- fmap layer vs the core


@pytest.mark.parametrize("lap_weight, resolvent_weight", [(0.0, 0.0), (1e-2, 0.0), (0.0, 0.5), (1e-2, 0.5)],
                         ids=["none", "laplacian", "resolvent", "both"])
def test_fmap_solve_equals_core_fit(pair, lap_weight, resolvent_weight):
    b1, b2, d1, d2 = pair["b1"], pair["b2"], pair["d1"], pair["d2"]
    expected = fmap.fit(d1, d2, b1, b2, normalize_weights=False, lap_weight=lap_weight,
                        resolvent_weight=resolvent_weight)
    phi1, m1, ev1 = _torch_basis(b1)
    phi2, m2, ev2 = _torch_basis(b2)
    a1, a2 = F.spectral_project(T(d1), phi1, m1), F.spectral_project(T(d2), phi2, m2)
    np.testing.assert_allclose(a1.numpy(), b1.project(d1), atol=1e-12)
    got = F.fmap_solve(a1, a2, ev1, ev2, lap_weight=lap_weight, resolvent_weight=resolvent_weight)
    assert got.shape == (10, 12) and got.dtype == DT
    np.testing.assert_allclose(got.numpy(), expected, atol=1e-8, rtol=0)


def test_fmap_solve_recovers_exact_map(gen):
    """Exact descriptors ``A2 = C A1`` give back ``C`` (no regularisation)."""
    a1 = rand(gen, 6, 20)
    c = rand(gen, 5, 6)
    torch.testing.assert_close(F.fmap_solve(a1, c @ a1), c, atol=1e-10, rtol=0)


def test_resolvent_and_laplacian_masks_equal_core(pair):
    e1, e2 = pair["b1"].evals, pair["b2"].evals
    torch.testing.assert_close(F.resolvent_mask(T(e1), T(e2), gamma=0.7),
                               T(fmap.resolvent_mask(e1, e2, gamma=0.7)), atol=1e-14, rtol=0)
    torch.testing.assert_close(F.laplacian_mask(T(e1), T(e2)), T((e2[:, None] - e1[None, :]) ** 2))


def test_fmap_solve_minimises_its_energy(gen):
    """The solution is a stationary point of the energy of the docstring (autograd)."""
    a1, a2 = rand(gen, 5, 9), rand(gen, 4, 9)
    e1, e2 = torch.rand(5, dtype=DT, generator=gen) * 3, torch.rand(4, dtype=DT, generator=gen) * 3
    c = F.fmap_solve(a1, a2, e1, e2, lap_weight=0.3, resolvent_weight=2.0).requires_grad_(True)
    energy = (((c @ a1 - a2) ** 2).sum() + 0.3 * (F.laplacian_mask(e1, e2) * c**2).sum()
              + 2.0 * (F.resolvent_mask(e1, e2) * c**2).sum())
    (grad,) = torch.autograd.grad(energy, c)
    assert grad.abs().max() < 1e-10


# ---------------------------------------------------------------- batches equal their items


def test_fmap_solve_batch_equals_items(gen):
    a1, a2 = rand(gen, 3, 5, 9), rand(gen, 3, 4, 9)
    e1 = torch.rand(3, 5, dtype=DT, generator=gen).cumsum(-1)
    e2 = torch.rand(3, 4, dtype=DT, generator=gen).cumsum(-1)
    for kw in ({}, {"lap_weight": 0.1}, {"resolvent_weight": 1.0}, {"lap_weight": 0.1, "resolvent_weight": 1.0}):
        batch = F.fmap_solve(a1, a2, e1, e2, **kw)
        assert batch.shape == (3, 4, 5)
        for b in range(3):
            torch.testing.assert_close(batch[b], F.fmap_solve(a1[b], a2[b], e1[b], e2[b], **kw), atol=1e-12, rtol=0)


@pytest.mark.parametrize("similarity", ["dot", "euclidean"])
def test_soft_maps_batch_equals_items(gen, similarity):
    g1, g2, v1 = rand(gen, 3, 9, 4), rand(gen, 3, 7, 4), rand(gen, 3, 9, 5)
    valid1 = torch.rand(3, 9, generator=gen) > 0.3
    valid1[:, 0] = True
    phi1, phi2 = rand(gen, 3, 9, 4), rand(gen, 3, 7, 3)
    m2 = torch.rand(3, 7, dtype=DT, generator=gen) + 0.1
    kw = {"temperature": 0.4, "similarity": similarity}
    pi = F.soft_p2p(g1, g2, valid1=valid1, **kw)
    st_dense = F.soft_transfer(v1, g1, g2, valid1=valid1, dense=True, **kw)
    st_chunk = F.soft_transfer(v1, g1, g2, valid1=valid1, dense=False, chunk_size=3, **kw)
    spf = F.soft_proper_fmap(g1, g2, phi1, phi2, m2, valid1=valid1, **kw)
    spf_chunk = F.soft_proper_fmap(g1, g2, phi1, phi2, m2, valid1=valid1, dense=False, chunk_size=2, **kw)
    assert pi.shape == (3, 7, 9) and st_dense.shape == (3, 7, 5) and spf.shape == (3, 3, 4)
    for b in range(3):
        close = dict(atol=1e-12, rtol=0)
        torch.testing.assert_close(pi[b], F.soft_p2p(g1[b], g2[b], valid1=valid1[b], **kw), **close)
        item = F.soft_transfer(v1[b], g1[b], g2[b], valid1=valid1[b], **kw)
        torch.testing.assert_close(st_dense[b], item, **close)
        torch.testing.assert_close(st_chunk[b], item, **close)
        item = F.soft_proper_fmap(g1[b], g2[b], phi1[b], phi2[b], m2[b], valid1=valid1[b], **kw)
        torch.testing.assert_close(spf[b], item, **close)
        torch.testing.assert_close(spf_chunk[b], item, **close)


def test_padded_batch_equals_unpadded_items(gen):
    """Shapes of different sizes, zero-padded: ``valid1`` hides padded vertices of shape 1, zero
    mass (and zero rows of ``Phi``) hide those of shape 2."""
    sizes = [(9, 7), (6, 5)]
    n1, n2, p, k1, k2 = 9, 7, 4, 4, 3
    items = []
    g1, g2 = torch.zeros(2, n1, p, dtype=DT), torch.zeros(2, n2, p, dtype=DT)
    phi1, phi2 = torch.zeros(2, n1, k1, dtype=DT), torch.zeros(2, n2, k2, dtype=DT)
    m2 = torch.zeros(2, n2, dtype=DT)
    valid1 = torch.zeros(2, n1, dtype=torch.bool)
    for b, (a, c) in enumerate(sizes):
        it = (rand(gen, a, p), rand(gen, c, p), rand(gen, a, k1), rand(gen, c, k2),
              torch.rand(c, dtype=DT, generator=gen) + 0.1)
        items.append(it)
        g1[b, :a], g2[b, :c], phi1[b, :a], phi2[b, :c], m2[b, :c] = it
        g1[b, a:] = 100.0  # garbage on padded vertices: must be masked out
        valid1[b, :a] = True
    for dense in (True, False):
        batch = F.soft_proper_fmap(g1, g2, phi1, phi2, m2, valid1=valid1, temperature=0.5, dense=dense, chunk_size=3)
        for b, it in enumerate(items):
            torch.testing.assert_close(batch[b], F.soft_proper_fmap(*it, temperature=0.5), atol=1e-12, rtol=0)


def _loss_cases(gen, B):
    c12, c21, cgt = rand(gen, B, 4, 5), rand(gen, B, 5, 4), rand(gen, B, 4, 5)
    e1 = torch.rand(B, 5, dtype=DT, generator=gen).cumsum(-1)
    e2 = torch.rand(B, 4, dtype=DT, generator=gen).cumsum(-1)
    return [
        (F.supervised_loss, (c12, cgt), {}),
        (F.properness_loss, (c12, cgt), {}),
        (F.bijectivity_loss, (c12, c21), {}),
        (F.orthogonality_loss, (c12,), {}),
        (F.orthogonality_loss, (c12, c21), {}),
        (F.unsupervised_loss, (c12, c21), {"bijectivity_weight": 0.3, "orthogonality_weight": 2.0}),
        (F.laplacian_commutativity_loss, (c12, e1, e2), {"normalize": True}),
        (F.laplacian_commutativity_loss, (c12, e1, e2), {"normalize": False}),
    ]


def test_losses_batch_is_mean_of_items(gen):
    for fn, args, kw in _loss_cases(gen, 3):
        batch = fn(*args, **kw)
        assert batch.ndim == 0
        items = torch.stack([fn(*(a[b] for a in args), **kw) for b in range(3)])
        torch.testing.assert_close(batch, items.mean(), atol=1e-12, rtol=1e-12, msg=f"{fn.__name__} {kw}")


# ---------------------------------------------------------------- soft maps vs the core


@pytest.mark.parametrize("similarity", ["dot", "euclidean"])
def test_soft_maps_equal_core(pair, gen, similarity):
    b1, b2 = pair["b1"], pair["b2"]
    n1, n2 = b1.n_vertices, b2.n_vertices
    f1, f2 = rand(gen, n1, 6), rand(gen, n2, 6)
    v1 = rand(gen, n1, 3)
    kw = {"temperature": 0.3, "similarity": similarity}
    pi = F.soft_p2p(f1, f2, **kw)
    np.testing.assert_allclose(pi.numpy(), conversion.soft_p2p(f1.numpy(), f2.numpy(), **kw), atol=1e-13)
    np.testing.assert_allclose(pi.sum(-1).numpy(), 1.0, atol=1e-13)
    expected = conversion.soft_transfer(v1.numpy(), f1.numpy(), f2.numpy(), **kw)
    for dense in (True, False):
        got = F.soft_transfer(v1, f1, f2, dense=dense, chunk_size=17, **kw)
        np.testing.assert_allclose(got.numpy(), expected, atol=1e-12)
    phi1, _, _ = _torch_basis(b1)
    phi2, m2, _ = _torch_basis(b2)
    expected = conversion.soft_proper_fmap(f1.numpy(), f2.numpy(), b1, b2, **kw)
    for dense in (True, False):
        got = F.soft_proper_fmap(f1, f2, phi1, phi2, m2, dense=dense, chunk_size=17, **kw)
        assert got.shape == (b2.k, b1.k)
        np.testing.assert_allclose(got.numpy(), expected, atol=1e-12)


def test_adjoint_embeddings_equal_core(pair, gen):
    b1, b2 = pair["B1"], pair["B2"]
    c = rand(gen, 7, 9)
    e1, e2 = F.adjoint_embeddings(c, T(b1.evecs), T(b2.evecs))
    r1, r2 = conversion.adjoint_embeddings(c.numpy(), b1, b2)
    np.testing.assert_allclose(e1.numpy(), r1, atol=1e-14)
    np.testing.assert_allclose(e2.numpy(), r2, atol=1e-12)


@pytest.mark.parametrize("similarity", ["dot", "euclidean"])
def test_soft_proper_fmaps_equals_two_calls(pair, gen, similarity):
    b1, b2 = pair["b1"], pair["b2"]
    phi1, m1, _ = _torch_basis(b1)
    phi2, m2, _ = _torch_basis(b2)
    f1, f2 = rand(gen, b1.n_vertices, 6), rand(gen, b2.n_vertices, 6)
    kw = {"temperature": 0.3, "similarity": similarity}
    ref12 = F.soft_proper_fmap(f1, f2, phi1, phi2, m2, dense=True, **kw)
    ref21 = F.soft_proper_fmap(f2, f1, phi2, phi1, m1, dense=True, **kw)
    np.testing.assert_allclose(ref21.numpy(), conversion.soft_proper_fmap(f2.numpy(), f1.numpy(), b2, b1, **kw),
                               atol=1e-12)
    for dense in (True, False):
        c12, c21 = F.soft_proper_fmaps(f1, f2, phi1, phi2, m1, m2, dense=dense, chunk_size=13, **kw)
        assert c12.shape == (10, 12) and c21.shape == (12, 10)
        torch.testing.assert_close(c12, ref12, atol=1e-12, rtol=0)
        torch.testing.assert_close(c21, ref21, atol=1e-12, rtol=0)


@pytest.mark.parametrize("block_entries", [None, 7 * 40])
def test_shared_exponential_path_equals_two_softmaxes(gen, monkeypatch, block_entries):
    """The fused dot-score path (one exp, fused backward) against the plain softmax path;
    in one block of rows, and in blocks of 7 rows (the last one short)."""
    n1, n2 = 40, 33
    if block_entries is not None:
        monkeypatch.setattr(F, "_SHARED_BLOCK_ENTRIES", block_entries)
    f1, f2 = rand(gen, n1, 6), rand(gen, n2, 6)
    f1, f2 = f1 / f1.norm(dim=1, keepdim=True), f2 / f2.norm(dim=1, keepdim=True)  # unit rows
    phi1, phi2 = rand(gen, n1, 5), rand(gen, n2, 4)
    m1, m2 = torch.rand(n1, dtype=DT, generator=gen) + 0.1, torch.rand(n2, dtype=DT, generator=gen) + 0.1
    calls = []
    orig = F._SharedSoftPull.apply
    monkeypatch.setattr(F._SharedSoftPull, "apply", lambda *a: calls.append(1) or orig(*a))

    def maps(*x):
        return F.soft_proper_fmaps(*x, temperature=0.07, dense=True)

    out_f, grad_f = _grads(maps, [f1, f2, phi1, phi2, m1, m2])
    assert calls, "unit features at tau = 0.07 must take the shared-exponential path"
    monkeypatch.setattr(F, "_SHARED_EXP_RANGE", {})  # force the two-softmax path
    calls.clear()
    out_s, grad_s = _grads(maps, [f1, f2, phi1, phi2, m1, m2])
    assert not calls
    for a, b in zip(out_f + list(grad_f), out_s + list(grad_s)):
        torch.testing.assert_close(a, b, atol=1e-12, rtol=1e-10)
    # float32 (training's dtype) stays close to the float64 result
    out32, grad32 = _grads(maps, [t.float() for t in (f1, f2, phi1, phi2, m1, m2)])
    for a, b in zip(out32 + list(grad32), out_s + list(grad_s)):
        torch.testing.assert_close(a.double(), b, atol=2e-5, rtol=1e-4)


def test_shared_exponential_path_falls_back_on_a_large_score_range(gen, monkeypatch):
    f1, f2 = 30 * rand(gen, 20, 4), 30 * rand(gen, 18, 4)  # |S| up to ~1e4 / tau: exp(S - B) would underflow
    phi1, phi2 = rand(gen, 20, 3), rand(gen, 18, 3)
    m1, m2 = torch.ones(20, dtype=DT), torch.ones(18, dtype=DT)
    assert F._shared_exp_shift(f1, f2, 0.07) is None
    monkeypatch.setattr(F._SharedSoftPull, "apply", lambda *a: pytest.fail("fused path taken"))
    c12, c21 = F.soft_proper_fmaps(f1, f2, phi1, phi2, m1, m2, temperature=0.07, dense=True)
    assert torch.isfinite(c12).all() and torch.isfinite(c21).all()
    torch.testing.assert_close(c12, F.soft_proper_fmap(f1, f2, phi1, phi2, m2, temperature=0.07, dense=True))


def _grads(fn, inputs):
    inputs = [x.detach().clone().requires_grad_(True) for x in inputs]
    out = fn(*inputs)
    outs = out if isinstance(out, tuple) else (out,)
    w = [torch.linspace(-1, 1, o.numel(), dtype=DT).reshape(o.shape) for o in outs]
    loss = sum((o * wi).sum() for o, wi in zip(outs, w))
    return [o.detach() for o in outs], torch.autograd.grad(loss, inputs)


@pytest.mark.parametrize("similarity", ["dot", "euclidean"])
def test_chunked_equals_dense_in_value_and_gradient(gen, similarity):
    n1, n2 = 23, 19
    g1, g2, v1 = rand(gen, n1, 5), rand(gen, n2, 5), rand(gen, n1, 4)
    phi1, phi2 = rand(gen, n1, 4), rand(gen, n2, 3)
    m1, m2 = torch.rand(n1, dtype=DT, generator=gen) + 0.1, torch.rand(n2, dtype=DT, generator=gen) + 0.1
    valid1 = torch.ones(n1, dtype=torch.bool)
    valid1[[2, 5, 11]] = False
    kw = {"temperature": 0.6, "similarity": similarity}
    for valid in (None, valid1):
        def transfer(dense, v=valid):
            return lambda a, b, c: F.soft_transfer(a, b, c, dense=dense, chunk_size=4, valid1=v, **kw)

        out_d, grad_d = _grads(transfer(True), [v1, g1, g2])
        out_c, grad_c = _grads(transfer(False), [v1, g1, g2])
        for a, b in zip(out_d + list(grad_d), out_c + list(grad_c)):
            torch.testing.assert_close(a, b, atol=1e-12, rtol=0)

    def pair_maps(dense):
        return lambda *x: F.soft_proper_fmaps(*x, dense=dense, chunk_size=5, **kw)

    out_d, grad_d = _grads(pair_maps(True), [g1, g2, phi1, phi2, m1, m2])
    out_c, grad_c = _grads(pair_maps(False), [g1, g2, phi1, phi2, m1, m2])
    for a, b in zip(out_d + list(grad_d), out_c + list(grad_c)):
        torch.testing.assert_close(a, b, atol=1e-12, rtol=0)


def test_soft_transfer_default_path_switch(gen, monkeypatch):
    """Above ``DENSE_MAX_ENTRIES`` the chunked path is taken (same value)."""
    g1, g2, v1 = rand(gen, 12, 3), rand(gen, 10, 3), rand(gen, 12, 2)
    dense = F.soft_transfer(v1, g1, g2, temperature=0.5)
    monkeypatch.setattr(F, "DENSE_MAX_ENTRIES", 1)
    calls = []
    orig = F._SoftTransfer.apply
    monkeypatch.setattr(F._SoftTransfer, "apply", lambda *a: calls.append(1) or orig(*a))
    chunked = F.soft_transfer(v1, g1, g2, temperature=0.5)
    assert calls, "the chunked path was not taken above DENSE_MAX_ENTRIES"
    torch.testing.assert_close(chunked, dense, atol=1e-13, rtol=0)


def test_soft_p2p_valid1_never_matches_masked_vertices(gen):
    g1, g2 = rand(gen, 8, 3), rand(gen, 6, 3)
    valid1 = torch.tensor([True, False, True, True, False, True, True, False])
    pi = F.soft_p2p(g1, g2, valid1=valid1, temperature=0.2)
    assert torch.all(pi[:, ~valid1] == 0)
    torch.testing.assert_close(pi.sum(-1), torch.ones(6, dtype=DT))
    torch.testing.assert_close(pi[:, valid1], F.soft_p2p(g1[valid1], g2, temperature=0.2))


# ---------------------------------------------------------------- gradcheck (float64, tiny)


def _gradcheck(fn, *inputs):
    inputs = tuple(x.detach().clone().requires_grad_(True) for x in inputs)
    assert torch.autograd.gradcheck(fn, inputs, eps=1e-6, atol=1e-6, rtol=1e-4)


def test_gradcheck_fmap_solve(gen):
    a1, a2 = rand(gen, 3, 6), rand(gen, 4, 6)
    _gradcheck(lambda x, y: F.fmap_solve(x, y), a1, a2)
    e1 = torch.tensor([0.2, 0.9, 1.7], dtype=DT)
    e2 = torch.tensor([0.3, 0.8, 1.5, 2.2], dtype=DT)
    for kw in ({"lap_weight": 0.5}, {"resolvent_weight": 2.0}, {"lap_weight": 0.5, "resolvent_weight": 2.0}):
        _gradcheck(lambda x, y, u, v, kw=kw: F.fmap_solve(x, y, u, v, **kw), a1, a2, e1, e2)
    _gradcheck(lambda x, y, u, v: F.fmap_solve(x, y, u, v, lap_weight=0.5, resolvent_weight=1.0),
               rand(gen, 2, 3, 6), rand(gen, 2, 4, 6), torch.stack([e1, 2 * e1]), torch.stack([e2, e2 / 2]))


@pytest.mark.parametrize("dense", [True, False], ids=["dense", "chunked"])
@pytest.mark.parametrize("similarity", ["dot", "euclidean"])
def test_gradcheck_soft_transfer(gen, similarity, dense):
    v1, g1, g2 = rand(gen, 6, 2), rand(gen, 6, 3), rand(gen, 5, 3)
    valid1 = torch.tensor([True, True, False, True, False, True])
    for valid in (None, valid1):
        _gradcheck(lambda v, a, b, valid=valid: F.soft_transfer(v, a, b, temperature=0.7, similarity=similarity,
                                                                dense=dense, chunk_size=2, valid1=valid),
                   v1, g1, g2)


@pytest.mark.parametrize("dense", [True, False], ids=["dense", "chunked"])
@pytest.mark.parametrize("similarity", ["dot", "euclidean"])
def test_gradcheck_soft_proper_fmap(gen, similarity, dense):
    g1, g2, phi1, phi2 = rand(gen, 6, 3), rand(gen, 5, 3), rand(gen, 6, 3), rand(gen, 5, 2)
    m1, m2 = torch.rand(6, dtype=DT, generator=gen) + 0.2, torch.rand(5, dtype=DT, generator=gen) + 0.2
    kw = {"temperature": 0.7, "similarity": similarity, "dense": dense, "chunk_size": 2}
    _gradcheck(lambda a, b, p, q, m: F.soft_proper_fmap(a, b, p, q, m, **kw), g1, g2, phi1, phi2, m2)
    _gradcheck(lambda a, b, p, q, m, n: F.soft_proper_fmaps(a, b, p, q, m, n, **kw), g1, g2, phi1, phi2, m1, m2)


def test_gradcheck_shared_soft_pull_in_blocks(gen):
    """The fused path by blocks of 2 rows of E and dS (5 rows: blocks 2, 2, 1)."""
    g1, g2, phi1, phi2 = rand(gen, 6, 3), rand(gen, 5, 3), rand(gen, 6, 3), rand(gen, 5, 2)
    shift = F._shared_exp_shift(g1, g2, 0.7)
    assert shift is not None
    _gradcheck(lambda a, b, p, q: F._SharedSoftPull.apply(a, b, p, q, 0.7, shift, 2), g1, g2, phi1, phi2)


def test_shared_exponential_path_serves_large_pairs(gen, monkeypatch):
    """Above DENSE_MAX_ENTRIES unit features still take the fused path (memory by blocks),
    equal in value and gradient to the two chunked calls of ``dense=False``."""
    monkeypatch.setattr(F, "DENSE_MAX_ENTRIES", 10)
    n1, n2 = 30, 26
    f1, f2 = rand(gen, n1, 5), rand(gen, n2, 5)
    f1, f2 = f1 / f1.norm(dim=1, keepdim=True), f2 / f2.norm(dim=1, keepdim=True)
    phi1, phi2 = rand(gen, n1, 4), rand(gen, n2, 3)
    m1, m2 = torch.rand(n1, dtype=DT, generator=gen) + 0.1, torch.rand(n2, dtype=DT, generator=gen) + 0.1
    calls = []
    orig = F._SharedSoftPull.apply
    monkeypatch.setattr(F._SharedSoftPull, "apply", lambda *a: calls.append(a[-1]) or orig(*a))
    inputs = [f1, f2, phi1, phi2, m1, m2]
    out_f, grad_f = _grads(lambda *x: F.soft_proper_fmaps(*x, temperature=0.07, chunk_size=4), inputs)
    assert calls == [4]  # blocks of chunk_size rows
    out_c, grad_c = _grads(lambda *x: F.soft_proper_fmaps(*x, temperature=0.07, dense=False, chunk_size=4), inputs)
    assert calls == [4]  # dense=False: the chunked calls
    for a, b in zip(out_f + list(grad_f), out_c + list(grad_c)):
        torch.testing.assert_close(a, b, atol=1e-12, rtol=1e-10)
    with pytest.raises(ValueError, match="chunk_size"):
        F.soft_proper_fmaps(*inputs, chunk_size=0)


# ---------------------------------------------------------------- properness, losses, gt


@pytest.fixture(scope="module")
def exact_bases(exact_pair):
    mesh1, mesh2, gt = exact_pair
    return laplacian_basis(mesh1, 12), laplacian_basis(mesh2, 12), gt


@pytest.mark.parametrize("rotate", [False, True], ids=["own-basis", "rotated-basis"])
def test_properness_zero_on_proper_fmap(exact_bases, rotate):
    """``C = p2p_to_fmap(p2p)`` of an exact permutation is proper: its adjoint soft map at a tiny
    temperature (euclidean) is the permutation itself, so ``C_proper == C``."""
    b1, b2, gt = exact_bases
    phi1, _, _ = _torch_basis(b1)
    phi2, m2, _ = _torch_basis(b2)
    if rotate:  # any orthonormal change of basis on shape 2 keeps it M2-orthonormal; C is then not ~I
        q, _ = torch.linalg.qr(torch.randn(12, 12, dtype=DT, generator=torch.Generator().manual_seed(3)))
        phi2 = phi2 @ q
    c = F.p2p_to_fmap(torch.as_tensor(gt), phi1, phi2, m2)
    np.testing.assert_allclose(c.numpy(), conversion.p2p_to_fmap(gt, b1, SpectralBasis(b2.evals, phi2.numpy(),
                                                                                        b2.mass)), atol=1e-12)
    e1, e2 = F.adjoint_embeddings(c, phi1, phi2)
    c_proper = F.soft_proper_fmap(e1, e2, phi1, phi2, m2, temperature=1e-6, similarity="euclidean")
    torch.testing.assert_close(c_proper, c, atol=1e-10, rtol=0)
    assert F.properness_loss(c, c_proper) < 1e-10
    assert F.properness_loss(c, c) == 0
    # the soft map is the permutation itself
    pi = F.soft_p2p(e1, e2, temperature=1e-6, similarity="euclidean")
    assert torch.equal(pi.argmax(-1), torch.as_tensor(gt))
    assert pi.max(-1).values.min() > 1 - 1e-12


def test_properness_loss_positive_on_improper_fmap(exact_bases, gen):
    b1, b2, gt = exact_bases
    phi1, _, _ = _torch_basis(b1)
    phi2, m2, _ = _torch_basis(b2)
    c = F.p2p_to_fmap(torch.as_tensor(gt), phi1, phi2, m2) + 0.3 * rand(gen, 12, 12)
    e1, e2 = F.adjoint_embeddings(c, phi1, phi2)
    c_proper = F.soft_proper_fmap(e1, e2, phi1, phi2, m2, temperature=1e-3, similarity="euclidean")
    assert F.properness_loss(c, c_proper) > 1e-2


def _orthogonal(gen, k):
    return torch.linalg.qr(rand(gen, k, k))[0]


def _fro2(x):
    return float(np.sum(np.asarray(x) ** 2))


def test_bijectivity_and_orthogonality_losses(gen):
    q = _orthogonal(gen, 6)
    assert F.bijectivity_loss(q, q.T) < 1e-24
    assert F.orthogonality_loss(q) < 1e-24
    assert F.orthogonality_loss(q, q.T) < 1e-24
    assert F.unsupervised_loss(q, q.T) < 1e-24
    c12, c21 = rand(gen, 4, 6), rand(gen, 6, 4)
    a, b = c12.numpy(), c21.numpy()
    bij = _fro2(a @ b - np.eye(4)) + _fro2(b @ a - np.eye(6))
    orth12 = _fro2(a.T @ a - np.eye(6))
    orth = orth12 + _fro2(b.T @ b - np.eye(4))
    assert F.bijectivity_loss(c12, c21).item() == pytest.approx(bij, rel=1e-12) and bij > 0
    assert F.orthogonality_loss(c12).item() == pytest.approx(orth12, rel=1e-12) and orth12 > 0
    assert F.orthogonality_loss(c12, c21).item() == pytest.approx(orth, rel=1e-12)
    assert F.unsupervised_loss(c12, c21, bijectivity_weight=0.5, orthogonality_weight=3.0).item() == \
        pytest.approx(0.5 * bij + 3.0 * orth, rel=1e-12)
    # a non-orthogonal square map with its exact inverse: bijective but not orthogonal
    s = q @ torch.diag(torch.tensor([1.0, 2.0, 0.5, 1.0, 3.0, 1.0], dtype=DT))
    assert F.bijectivity_loss(s, torch.linalg.inv(s)) < 1e-20
    assert F.orthogonality_loss(s) > 1


def test_supervised_and_laplacian_losses_formulas(gen):
    c, cgt = rand(gen, 4, 5), rand(gen, 4, 5)
    assert F.supervised_loss(c, cgt).item() == pytest.approx(_fro2(c - cgt), rel=1e-12)
    assert F.supervised_loss(c, c) == 0
    e1, e2 = torch.tensor([0.0, 1.0, 2.0, 4.0, 8.0], dtype=DT), torch.tensor([0.0, 1.5, 2.5, 3.0], dtype=DT)
    a, l1, l2 = c.numpy(), np.diag(e1.numpy()), np.diag(e2.numpy())
    raw = _fro2(a @ l1 - l2 @ a)
    got = F.laplacian_commutativity_loss(c, e1, e2, normalize=False).item()
    assert got == pytest.approx(raw, rel=1e-12)
    assert F.laplacian_commutativity_loss(c, e1, e2).item() == pytest.approx(raw / 8.0**2, rel=1e-12)
    # longer eigenvalue vectors are truncated to the map's size
    assert F.laplacian_commutativity_loss(c, torch.cat([e1, e1]), e2, normalize=False).item() == \
        pytest.approx(raw, rel=1e-12)
    # zero for a map that commutes (diagonal, on distinct eigenvalues)
    d = torch.diag(torch.tensor([1.0, 2.0, 3.0], dtype=DT))
    e = torch.tensor([0.5, 1.0, 2.0], dtype=DT)
    assert F.laplacian_commutativity_loss(d, e, e) == 0


@pytest.fixture(scope="module")
def full_bases():
    """Complete eigenbases (k = n) of two tiny meshes, by a dense generalised eigensolve."""
    out = []
    for mesh in (icosphere(1), bumpy_shape(1, seed=2)):
        L, M = laplacian_and_mass(mesh)
        evals, evecs = sla.eigh(L.toarray(), M.toarray())
        out.append(SpectralBasis(evals, evecs, M))
    return out


def test_gt_fmap_equals_p2p_to_fmap_on_full_basis(full_bases):
    b1, b2 = full_bases
    n = b1.n_vertices
    assert b2.n_vertices == n and b1.k == n
    p2p = np.random.default_rng(0).permutation(n)
    phi1, phi2, m2 = T(b1.evecs), T(b2.evecs), T(b2.mass.diagonal())
    c_gt = F.gt_fmap(torch.as_tensor(p2p), torch.arange(n), phi1, phi2)
    expected = conversion.p2p_to_fmap(p2p, b1, b2)
    np.testing.assert_allclose(F.p2p_to_fmap(torch.as_tensor(p2p), phi1, phi2, m2).numpy(), expected, atol=1e-12)
    np.testing.assert_allclose(c_gt.numpy(), expected, atol=1e-9)
    # the template order does not matter
    order = torch.as_tensor(np.random.default_rng(1).permutation(n))
    torch.testing.assert_close(F.gt_fmap(torch.as_tensor(p2p)[order], order, phi1, phi2), c_gt, atol=1e-9, rtol=0)


def test_gt_fmap_is_unweighted_least_squares_on_truncated_basis(full_bases):
    """With ``k < n``, ``gt_fmap`` solves ``Phi2[vts2] C ~ Phi1[vts1]`` in the plain least-squares
    sense, whereas ``p2p_to_fmap`` is the M2-weighted solution ``Phi2^T M2 Phi1[p2p]``: they
    differ unless the mass is uniform. Check the normal equations of each."""
    b1, b2 = (b.truncate(10) for b in full_bases)
    n = b1.n_vertices
    p2p = torch.as_tensor(np.random.default_rng(0).permutation(n))
    phi1, phi2, m2 = T(b1.evecs), T(b2.evecs), T(b2.mass.diagonal())
    c_ls = F.gt_fmap(p2p, torch.arange(n), phi1, phi2)
    c_m = F.p2p_to_fmap(p2p, phi1, phi2, m2)
    residual = phi2 @ c_ls - phi1[p2p]
    assert (phi2.T @ residual).abs().max() < 1e-10  # plain normal equations
    residual = phi2 @ c_m - phi1[p2p]
    assert (phi2.T @ (m2[:, None] * residual)).abs().max() < 1e-10  # M2-weighted normal equations
    assert (c_ls - c_m).abs().max() > 1e-6
    # a subset of template points: still the least-squares fit over those points
    vts2 = torch.arange(0, n, 2)
    vts1 = p2p[vts2]
    c_sub = F.gt_fmap(vts1, vts2, phi1, phi2)
    np.testing.assert_allclose(c_sub.numpy(), np.linalg.lstsq(phi2[vts2].numpy(), phi1[vts1].numpy(), rcond=None)[0],
                               atol=1e-10)


# ---------------------------------------------------------------- input validation

_g = torch.Generator().manual_seed(1)
_r = lambda *s: torch.randn(*s, dtype=DT, generator=_g)  # noqa: E731
_b = lambda n: torch.ones(n, dtype=torch.bool)  # noqa: E731

ERRORS = [
    # fmap_solve
    ("fmap_solve-rank", lambda: F.fmap_solve(_r(6), _r(4, 6)), ValueError, "`coeffs1`"),
    ("fmap_solve-rank2", lambda: F.fmap_solve(_r(4, 6), _r(1, 2, 4, 6)), ValueError, "`coeffs2`"),
    ("fmap_solve-p", lambda: F.fmap_solve(_r(4, 6), _r(4, 5)), ValueError, "`coeffs1` and `coeffs2`"),
    ("fmap_solve-int", lambda: F.fmap_solve(torch.ones(4, 6, dtype=torch.int64), _r(4, 6)), TypeError, "`coeffs1`"),
    ("fmap_solve-numpy", lambda: F.fmap_solve(np.ones((4, 6)), _r(4, 6)), TypeError, "`coeffs1`"),
    ("fmap_solve-lap<0", lambda: F.fmap_solve(_r(4, 6), _r(4, 6), _r(4), _r(4), lap_weight=-1.0), ValueError,
     "`lap_weight`"),
    ("fmap_solve-res-nan", lambda: F.fmap_solve(_r(4, 6), _r(4, 6), _r(4), _r(4), resolvent_weight=float("nan")),
     ValueError, "`resolvent_weight`"),
    ("fmap_solve-no-evals", lambda: F.fmap_solve(_r(4, 6), _r(3, 6), lap_weight=1.0), ValueError, "`evals1`"),
    ("fmap_solve-no-evals2", lambda: F.fmap_solve(_r(4, 6), _r(3, 6), _r(4), resolvent_weight=1.0), ValueError,
     "`evals2`"),
    ("fmap_solve-evals-size", lambda: F.fmap_solve(_r(4, 6), _r(3, 6), _r(3), _r(3), lap_weight=1.0), ValueError,
     "`evals1`"),
    ("fmap_solve-gamma", lambda: F.fmap_solve(_r(4, 6), _r(4, 6), _r(4), _r(4), resolvent_weight=1.0, gamma=0),
     ValueError, "`gamma`"),
    # spectral_project / adjoint_embeddings
    ("project-rows", lambda: F.spectral_project(_r(5, 2), _r(6, 3), _r(6)), ValueError, "`values` and `evecs`"),
    ("project-mass", lambda: F.spectral_project(_r(6, 2), _r(6, 3), _r(5)), ValueError, "`mass`"),
    ("project-rank", lambda: F.spectral_project(_r(6), _r(6, 3), _r(6)), ValueError, "`values`"),
    ("adjoint-cols1", lambda: F.adjoint_embeddings(_r(3, 4), _r(5, 3), _r(6, 3)), ValueError, "`evecs1`"),
    ("adjoint-cols2", lambda: F.adjoint_embeddings(_r(3, 4), _r(5, 4), _r(6, 2)), ValueError, "`evecs2`"),
    ("adjoint-rank", lambda: F.adjoint_embeddings(_r(3), _r(5, 4), _r(6, 2)), ValueError, "`fmap_12`"),
    # soft maps
    ("soft-rank", lambda: F.soft_p2p(_r(5), _r(4, 3)), ValueError, "`emb1`"),
    ("soft-cols", lambda: F.soft_p2p(_r(5, 2), _r(4, 3)), ValueError, "`emb1` and `emb2`"),
    ("soft-ndim", lambda: F.soft_p2p(_r(1, 5, 3), _r(4, 3)), ValueError, "`emb1` and `emb2`"),
    ("soft-temp0", lambda: F.soft_p2p(_r(5, 3), _r(4, 3), temperature=0), ValueError, "`temperature`"),
    ("soft-temp<0", lambda: F.soft_p2p(_r(5, 3), _r(4, 3), temperature=-0.1), ValueError, "`temperature`"),
    ("soft-temp-nan", lambda: F.soft_p2p(_r(5, 3), _r(4, 3), temperature=float("nan")), ValueError, "`temperature`"),
    ("soft-temp-str", lambda: F.soft_p2p(_r(5, 3), _r(4, 3), temperature="0.1"), TypeError, "`temperature`"),
    ("soft-temp-bool", lambda: F.soft_p2p(_r(5, 3), _r(4, 3), temperature=True), TypeError, "`temperature`"),
    ("soft-similarity", lambda: F.soft_p2p(_r(5, 3), _r(4, 3), similarity="cosine"), ValueError, "`similarity`"),
    ("transfer-similarity", lambda: F.soft_transfer(_r(5, 2), _r(5, 3), _r(4, 3), similarity="l2"), ValueError,
     "`similarity`"),
    ("soft-valid-dtype", lambda: F.soft_p2p(_r(5, 3), _r(4, 3), valid1=torch.ones(5)), ValueError, "`valid1`"),
    ("soft-valid-shape", lambda: F.soft_p2p(_r(5, 3), _r(4, 3), valid1=_b(4)), ValueError, "`valid1`"),
    ("soft-valid-list", lambda: F.soft_p2p(_r(5, 3), _r(4, 3), valid1=[True] * 5), ValueError, "`valid1`"),
    ("transfer-valid-batch", lambda: F.soft_transfer(_r(2, 5, 1), _r(2, 5, 3), _r(2, 4, 3), valid1=_b(5), dense=False),
     ValueError, "`valid1`"),
    ("transfer-rows", lambda: F.soft_transfer(_r(4, 2), _r(5, 3), _r(4, 3)), ValueError, "`values1`"),
    ("transfer-rank", lambda: F.soft_transfer(_r(5), _r(5, 3), _r(4, 3)), ValueError, "`values1`"),
    ("transfer-chunk0", lambda: F.soft_transfer(_r(5, 2), _r(5, 3), _r(4, 3), dense=False, chunk_size=0), ValueError,
     "`chunk_size`"),
    ("transfer-chunk-float", lambda: F.soft_transfer(_r(5, 2), _r(5, 3), _r(4, 3), dense=False, chunk_size=2.5),
     TypeError, "`chunk_size`"),
    ("transfer-batch-chunked", lambda: F.soft_transfer(_r(2, 5, 2), _r(2, 5, 3), _r(3, 4, 3), dense=False),
     ValueError, "batch sizes differ: .*`emb2` 3"),
    ("proper-evecs1", lambda: F.soft_proper_fmap(_r(5, 3), _r(4, 3), _r(6, 2), _r(4, 2), _r(4)), ValueError,
     "`evecs1`"),
    ("proper-evecs2", lambda: F.soft_proper_fmap(_r(5, 3), _r(4, 3), _r(5, 2), _r(3, 2), _r(4)), ValueError,
     "`evecs2`"),
    ("proper-temp", lambda: F.soft_proper_fmap(_r(5, 3), _r(4, 3), _r(5, 2), _r(4, 2), _r(4), temperature=0),
     ValueError, "`temperature`"),
    ("propers-3d", lambda: F.soft_proper_fmaps(_r(1, 5, 3), _r(1, 4, 3), _r(1, 5, 2), _r(1, 4, 2), _r(1, 5), _r(1, 4)),
     ValueError, "`feat1`"),
    ("propers-evecs2", lambda: F.soft_proper_fmaps(_r(5, 3), _r(4, 3), _r(5, 2), _r(5, 2), _r(5), _r(4)), ValueError,
     "`evecs2`"),
    ("propers-similarity", lambda: F.soft_proper_fmaps(_r(5, 3), _r(4, 3), _r(5, 2), _r(4, 2), _r(5), _r(4),
                                                       similarity="x"), ValueError, "`similarity`"),
    # p2p and ground truth
    ("p2p-float", lambda: F.p2p_to_fmap(torch.tensor([0.0, 1, 2, 3]), _r(5, 2), _r(4, 2), _r(4)), TypeError,
     "`p2p_21`"),
    ("p2p-list", lambda: F.p2p_to_fmap([0, 1, 2, 3], _r(5, 2), _r(4, 2), _r(4)), TypeError, "`p2p_21`"),
    ("p2p-length", lambda: F.p2p_to_fmap(torch.tensor([0, 1, 2]), _r(5, 2), _r(4, 2), _r(4)), ValueError,
     "`p2p_21`"),
    ("p2p-2d", lambda: F.p2p_to_fmap(torch.tensor([[0, 1, 2, 3]]), _r(5, 2), _r(4, 2), _r(4)), ValueError,
     "`p2p_21`"),
    ("p2p-high", lambda: F.p2p_to_fmap(torch.tensor([0, 1, 2, 5]), _r(5, 2), _r(4, 2), _r(4)), ValueError,
     "`p2p_21`"),
    ("p2p-negative", lambda: F.p2p_to_fmap(torch.tensor([0, -1, 2, 3]), _r(5, 2), _r(4, 2), _r(4)), ValueError,
     "`p2p_21`"),
    ("gt-float", lambda: F.gt_fmap(torch.tensor([0.0, 1.0]), torch.tensor([0, 1]), _r(5, 2), _r(4, 2)), TypeError,
     "`vts1`"),
    ("gt-2d", lambda: F.gt_fmap(torch.tensor([0, 1]), torch.tensor([[0, 1]]), _r(5, 2), _r(4, 2)), TypeError,
     "`vts2`"),
    ("gt-length", lambda: F.gt_fmap(torch.tensor([0, 1, 2]), torch.tensor([0, 1]), _r(5, 2), _r(4, 2)), ValueError,
     "`vts1` and `vts2`"),
    # losses
    ("sup-shape", lambda: F.supervised_loss(_r(4, 4), _r(4, 5)), ValueError, "`fmap_12` and `fmap_12_gt`"),
    ("sup-rank", lambda: F.supervised_loss(_r(4), _r(4)), ValueError, "`fmap_12`"),
    ("proper-loss-shape", lambda: F.properness_loss(_r(4, 4), _r(3, 4)), ValueError, "`fmap_12_proper`"),
    ("proper-loss-rank", lambda: F.properness_loss(_r(4, 4), _r(4)), ValueError, "`fmap_12_proper`"),
    ("bij-shape", lambda: F.bijectivity_loss(_r(4, 5), _r(4, 5)), ValueError, "`fmap_21`"),
    ("orth-rank", lambda: F.orthogonality_loss(_r(4, 4), _r(4)), ValueError, "`fmap_21`"),
    ("unsup-weight", lambda: F.unsupervised_loss(_r(4, 4), _r(4, 4), bijectivity_weight=-1), ValueError,
     "`bijectivity_weight`"),
    ("unsup-weight2", lambda: F.unsupervised_loss(_r(4, 4), _r(4, 4), orthogonality_weight=float("inf")), ValueError,
     "`orthogonality_weight`"),
    ("lap-loss-evals", lambda: F.laplacian_commutativity_loss(_r(4, 5), _r(4), _r(4)), ValueError, "`evals1`"),
    ("lap-loss-rank", lambda: F.laplacian_commutativity_loss(_r(4), _r(4), _r(4)), ValueError, "`fmap_12`"),
    ("resolvent-gamma", lambda: F.resolvent_mask(_r(4), _r(4), gamma=-1.0), ValueError, "`gamma`"),
    ("resolvent-rank", lambda: F.resolvent_mask(_r(1, 1, 4), _r(4)), ValueError, "`evals1`"),
]


@pytest.mark.parametrize("call, exc, match", [e[1:] for e in ERRORS], ids=[e[0] for e in ERRORS])
def test_rejected_inputs_name_the_argument(call, exc, match):
    with pytest.raises(exc, match=match):
        call()


@pytest.mark.parametrize("fn", ["soft_p2p", "soft_transfer"])
def test_infinite_temperature_rejected_like_the_core(fn):
    with pytest.raises(ValueError, match="temperature"):
        conversion.soft_p2p(np.ones((5, 3)), np.ones((4, 3)), temperature=float("inf"))
    args = (_r(5, 3), _r(4, 3)) if fn == "soft_p2p" else (_r(5, 2), _r(5, 3), _r(4, 3))
    try:
        getattr(F, fn)(*args, temperature=float("inf"))
    except ValueError as err:
        assert "`temperature`" in str(err)
    else:
        raise AssertionError(f"{fn} accepted temperature=inf")


@pytest.mark.parametrize("vts1", [[0, 1, -1], [0, 1, 9]], ids=["negative", "too-large"])
def test_gt_fmap_rejects_out_of_range_vertices(vts1):
    with pytest.raises(ValueError, match="`vts1`"):
        F.gt_fmap(torch.tensor(vts1), torch.tensor([0, 1, 2]), _r(5, 2), _r(4, 2))


@pytest.mark.parametrize("case", ["evecs2-1d", "mass2", "propers-mass1"])
def test_soft_proper_fmap_errors_name_its_own_arguments(case):
    g1, g2, p1, p2 = _r(5, 3), _r(4, 3), _r(5, 2), _r(4, 2)
    if case == "evecs2-1d":
        with pytest.raises(ValueError, match="`evecs2`"):
            F.soft_proper_fmap(g1, g2, p1, _r(4), _r(4))
    elif case == "mass2":
        with pytest.raises(ValueError, match="`mass2`"):
            F.soft_proper_fmap(g1, g2, p1, p2, _r(3))
    else:
        with pytest.raises(ValueError, match="`mass1`"):
            F.soft_proper_fmaps(g1, g2, p1, p2, _r(4), _r(4))


@pytest.mark.parametrize("fn", ["fmap_solve", "soft_p2p", "soft_transfer-dense"])
def test_batch_size_mismatch_names_the_arguments(fn):
    with pytest.raises(ValueError, match="batch"):
        if fn == "fmap_solve":
            F.fmap_solve(_r(2, 4, 6), _r(3, 4, 6))
        elif fn == "soft_p2p":
            F.soft_p2p(_r(2, 5, 3), _r(3, 4, 3))
        else:
            F.soft_transfer(_r(2, 5, 2), _r(2, 5, 3), _r(3, 4, 3), dense=True)


# ---------------------------------------------------------------- nn.Module wrappers


def test_module_wrappers_equal_functions(gen):
    a1, a2 = rand(gen, 5, 9), rand(gen, 4, 9)
    e1, e2 = torch.rand(5, dtype=DT, generator=gen).cumsum(0), torch.rand(4, dtype=DT, generator=gen).cumsum(0)
    kw = {"lap_weight": 0.2, "resolvent_weight": 0.7, "gamma": 0.3}
    layer = modules.FunctionalMapLayer(**kw)
    assert list(layer.parameters()) == []
    assert torch.equal(layer(a1, a2, e1, e2), F.fmap_solve(a1, a2, e1, e2, **kw))
    assert torch.equal(modules.FunctionalMapLayer()(a1, a2), F.fmap_solve(a1, a2))

    g1, g2, phi1, phi2 = rand(gen, 9, 3), rand(gen, 7, 3), rand(gen, 9, 4), rand(gen, 7, 3)
    m2 = torch.rand(7, dtype=DT, generator=gen) + 0.1
    valid1 = torch.ones(9, dtype=torch.bool)
    valid1[3] = False
    kw = {"temperature": 0.2, "similarity": "euclidean", "chunk_size": 3}
    spf = modules.SoftProperFmap(**kw)
    assert torch.equal(spf(g1, g2, phi1, phi2, m2), F.soft_proper_fmap(g1, g2, phi1, phi2, m2, **kw))
    assert torch.equal(spf(g1, g2, phi1, phi2, m2, valid1=valid1),
                       F.soft_proper_fmap(g1, g2, phi1, phi2, m2, valid1=valid1, **kw))

    c12, c21, cgt = rand(gen, 4, 5), rand(gen, 5, 4), rand(gen, 4, 5)
    pairs = [
        (modules.SupervisedLoss(), F.supervised_loss, (c12, cgt), {}),
        (modules.ProperLoss(), F.properness_loss, (c12, cgt), {}),
        (modules.BijectivityLoss(), F.bijectivity_loss, (c12, c21), {}),
        (modules.OrthogonalityLoss(), F.orthogonality_loss, (c12,), {}),
        (modules.OrthogonalityLoss(), F.orthogonality_loss, (c12, c21), {}),
        (modules.UnsupervisedLoss(bijectivity_weight=0.3, orthogonality_weight=1.7), F.unsupervised_loss,
         (c12, c21), {"bijectivity_weight": 0.3, "orthogonality_weight": 1.7}),
        (modules.LaplacianCommutativityLoss(normalize=False), F.laplacian_commutativity_loss, (c12, e1, e2),
         {"normalize": False}),
        (modules.LaplacianCommutativityLoss(), F.laplacian_commutativity_loss, (c12, e1, e2), {"normalize": True}),
    ]
    for mod, fn, args, kw in pairs:
        assert torch.equal(mod(*args), fn(*args, **kw)), type(mod).__name__


def test_all_invalid_valid1_rejected():
    valid = torch.zeros(5, dtype=torch.bool)
    with pytest.raises(ValueError, match="`valid1`"):
        F.soft_p2p(_r(5, 3), _r(4, 3), valid1=valid)


@pytest.mark.parametrize("name", ["supervised_loss", "properness_loss", "bijectivity_loss", "orthogonality_loss",
                                  "unsupervised_loss"])
def test_loss_reductions(name):
    g = torch.Generator().manual_seed(3)
    a = torch.randn(4, 5, 5, dtype=torch.float64, generator=g)
    b = torch.randn(4, 5, 5, dtype=torch.float64, generator=g)
    fn = getattr(F, name)
    per = fn(a, b, reduction="none")
    assert per.shape == (4,)
    for i in range(4):
        torch.testing.assert_close(per[i], fn(a[i], b[i]))
    torch.testing.assert_close(fn(a, b), per.mean())
    torch.testing.assert_close(fn(a, b, reduction="sum"), per.sum())
    with pytest.raises(ValueError, match="`reduction`"):
        fn(a, b, reduction="max")
    module = {"supervised_loss": modules.SupervisedLoss, "properness_loss": modules.ProperLoss,
              "bijectivity_loss": modules.BijectivityLoss, "orthogonality_loss": modules.OrthogonalityLoss,
              "unsupervised_loss": modules.UnsupervisedLoss}[name]
    torch.testing.assert_close(module(reduction="none")(a, b), per)


@pytest.mark.parametrize("dense", [True, False])
@pytest.mark.parametrize("chunk_size", [0, -2, 2.5])
def test_bad_chunk_size_is_refused_on_both_paths(gen, dense, chunk_size):
    """A bad ``chunk_size`` was checked on the chunked path only: the dense one (small shapes, or
    ``dense=True``) ignored it silently."""
    g1, g2, v1 = rand(gen, 9, 4), rand(gen, 7, 4), rand(gen, 9, 5)
    phi1, phi2 = rand(gen, 9, 4), rand(gen, 7, 3)
    m2 = torch.rand(7, dtype=DT, generator=gen) + 0.1
    with pytest.raises((ValueError, TypeError), match="chunk_size"):
        F.soft_transfer(v1, g1, g2, dense=dense, chunk_size=chunk_size)
    with pytest.raises((ValueError, TypeError), match="chunk_size"):
        F.soft_proper_fmap(g1, g2, phi1, phi2, m2, dense=dense, chunk_size=chunk_size)
