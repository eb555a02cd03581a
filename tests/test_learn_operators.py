"""geofmap_learn.operators: per-shape torch operators, tangent gradients, caching, padding."""

import warnings

import numpy as np
import pytest

torch = pytest.importorskip("torch")


import geofmap.spectral  # noqa: E402
from geofmap.mesh import Mesh, face_areas  # noqa: E402
from geofmap.shapes import bumpy_shape, icosphere, random_rotation  # noqa: E402
from geofmap.spectral import laplacian_basis  # noqa: E402
from geofmap_learn import operators as O  # noqa: E402
from geofmap_learn.functional import spectral_project  # noqa: E402
from geofmap_learn.operators import (  # noqa: E402
    Operators,
    PaddedOperators,
    compute_operators,
    normalize_mesh,
    pad_operators,
    tangent_gradients,
)

DT = torch.float64


pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.fixture(scope="module")
def moved_mesh():
    """A shape that is neither centred nor of unit area."""
    m = bumpy_shape(2, seed=4)
    return Mesh(3.0 * m.vertices + np.array([1.0, -2.0, 0.5]), m.faces)


@pytest.fixture(scope="module")
def ops64(moved_mesh):
    return compute_operators(moved_mesh, k=16, dtype=DT)


def _dense(g):
    return g.to_dense()


# ---------------------------------------------------------------- compute_operators


def test_operators_unit_area_orthonormal_and_equal_to_core(moved_mesh, ops64):
    ops = ops64
    assert ops.n_vertices == moved_mesh.n_vertices and ops.k == 16 and ops.has_gradients
    assert ops.mass.dtype == DT and ops.faces.dtype == torch.int64
    assert torch.equal(ops.faces, torch.tensor(np.asarray(moved_mesh.faces, dtype=np.int64)))
    # unit area, area-weighted centre at the origin, and the stored scale
    assert float(ops.mass.sum()) == pytest.approx(1.0, abs=1e-12)
    v, f = ops.vertices.numpy(), moved_mesh.faces
    a = face_areas(v, f)
    assert a.sum() == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose((a[:, None] * v[f].mean(axis=1)).sum(0), 0.0, atol=1e-12)
    assert ops.scale == pytest.approx(1.0 / np.sqrt(moved_mesh.area), rel=1e-12)
    # M-orthonormal eigenvectors
    gram = ops.evecs.T @ (ops.mass[:, None] * ops.evecs)
    torch.testing.assert_close(gram, torch.eye(16, dtype=DT), atol=1e-10, rtol=0)
    # the eigenpairs are the core's on the normalised mesh
    norm_mesh, center, scale = normalize_mesh(moved_mesh)
    np.testing.assert_allclose(ops.vertices.numpy(), (moved_mesh.vertices - center) * scale, atol=1e-14)
    basis = laplacian_basis(norm_mesh, 16)
    np.testing.assert_allclose(ops.evals.numpy(), basis.evals, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(ops.evecs.numpy(), basis.evecs, atol=1e-10)
    np.testing.assert_allclose(ops.mass.numpy(), basis.mass.diagonal(), atol=1e-15)
    assert ops.evals[0].abs() < 1e-8 and torch.all(ops.evals[1:] > 0)
    # scale-free: unit-area eigenvalues do not depend on the size of the input
    again = compute_operators(Mesh(moved_mesh.vertices / 7.0, moved_mesh.faces), k=16, dtype=DT, gradients=False)
    torch.testing.assert_close(again.evals, ops.evals, atol=1e-9, rtol=1e-9)


def test_operators_default_dtype_and_no_gradients(moved_mesh):
    ops = compute_operators(moved_mesh, k=8, gradients=False)
    assert ops.evecs.dtype == torch.float32 and ops.mass.dtype == torch.float32
    assert not ops.has_gradients and ops.grad_x is None and ops.grad_y is None
    assert "gradients=False" in repr(ops) and "k=8" in repr(ops)
    ops = compute_operators(moved_mesh, k=8)
    assert ops.grad_x.is_sparse and ops.grad_x.dtype == torch.float32
    assert ops.grad_x.shape == (ops.n_vertices, ops.n_vertices)


def test_operators_match_tangent_gradients_of_normalised_mesh(moved_mesh, ops64):
    gx, gy, _ = tangent_gradients(normalize_mesh(moved_mesh)[0])
    np.testing.assert_allclose(_dense(ops64.grad_x).numpy(), gx.toarray(), atol=1e-12)
    np.testing.assert_allclose(_dense(ops64.grad_y).numpy(), gy.toarray(), atol=1e-12)


def test_non_floating_dtype_is_refused(moved_mesh, ops64):
    """An integer dtype used to truncate the eigenvectors and mass to integers silently."""
    with pytest.raises(TypeError, match="`dtype`"):
        compute_operators(moved_mesh, k=8, dtype=torch.int64, gradients=False)
    with pytest.raises(TypeError, match="`dtype`"):
        ops64.to(dtype=torch.int32)
    assert ops64.to(dtype=torch.float32).evecs.dtype == torch.float32


@pytest.mark.parametrize("k", [0, -1, 17])
def test_k_outside_the_basis_is_refused(ops64, k):
    """``[:k]`` used to give fewer eigenpairs than asked (k > ops.k) or drop the last ones
    (k <= 0) without a word; ops64 holds 16."""
    with pytest.raises(ValueError, match="`k`"):
        O.core_basis(ops64, k)
    with pytest.raises(ValueError, match="`k`"):
        ops64.project(torch.ones(ops64.n_vertices, 1, dtype=DT), k)
    if k <= 0:  # k > 16 was refused already
        with pytest.raises(ValueError, match="`k`"):
            pad_operators([ops64, ops64], k=k)
    assert O.core_basis(ops64, 16).k == 16 and ops64.project(torch.ones(ops64.n_vertices, 1, dtype=DT), 16).shape == (16, 1)


@pytest.mark.parametrize("n_neighbors", [0, 1])
def test_too_few_point_cloud_neighbours_are_refused(n_neighbors):
    """A 2-D least-squares gradient needs at least two neighbours: 0 used to crash with an
    IndexError, 1 to give a rank-deficient fit held up only by the ridge."""
    cloud = Mesh(icosphere(2).vertices)
    with pytest.raises(ValueError, match="`n_neighbors`"):
        tangent_gradients(cloud, n_neighbors=n_neighbors)


@pytest.mark.parametrize("cloud", [False, True])
def test_tangent_gradients_equal_a_per_vertex_least_squares_loop(cloud):
    """Against a brute-force reference: at each vertex the pseudo-inverse of the matrix of
    its projected edges (1-ring, or k nearest points), and normals from the area-weighted
    face normals (or the least-variance direction of the neighbourhood)."""
    from scipy.spatial import cKDTree

    mesh = bumpy_shape(2, seed=3)
    v, n = mesh.vertices, mesh.n_vertices
    if cloud:
        mesh = Mesh(v)
        idx = cKDTree(v).query(v, k=9)[1]
        nbrs = [list(r[1:]) for r in idx]
        normals = np.array([np.linalg.eigh((v[r] - v[r].mean(0)).T @ (v[r] - v[r].mean(0)))[1][:, 0] for r in idx])
    else:
        nbrs = [set() for _ in range(n)]
        normals = np.zeros((n, 3))
        for f in mesh.faces:
            normals[f] += 0.5 * np.cross(v[f[1]] - v[f[0]], v[f[2]] - v[f[0]])
            for a in range(3):
                nbrs[f[a]].update(int(f[b]) for b in range(3) if b != a)
        nbrs = [sorted(s) for s in nbrs]
        normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    gx, gy, frames = tangent_gradients(mesh, n_neighbors=8)
    np.testing.assert_allclose(np.abs(np.einsum("ij,ij->i", frames[:, 2], normals)), 1.0, atol=1e-12)
    ref = np.zeros((2, n, n))
    for i in range(n):
        pinv = np.linalg.pinv((v[nbrs[i]] - v[i]) @ frames[i, :2].T)  # (2, deg)
        ref[:, i, nbrs[i]] += pinv
        ref[:, i, i] -= pinv.sum(axis=1)
    # the ridge (1e-8 of the trace) is the only difference
    np.testing.assert_allclose(gx.toarray(), ref[0], atol=1e-6 * np.abs(ref).max())
    np.testing.assert_allclose(gy.toarray(), ref[1], atol=1e-6 * np.abs(ref).max())


def test_compute_operators_rejects_large_k():
    with pytest.raises(ValueError, match="`k`"):
        compute_operators(icosphere(1), k=42)
    with pytest.raises(TypeError, match="`mesh`"):
        normalize_mesh(np.zeros((4, 3)))


def test_point_cloud_operators():
    pytest.importorskip("robust_laplacian")
    cloud = Mesh(icosphere(2).vertices * 2.0)
    ops = compute_operators(cloud, k=8, n_neighbors=10, dtype=DT)
    assert ops.faces.shape == (0, 3) and ops.has_gradients
    # point clouds are scaled to unit mean distance to their centre
    assert ops.vertices.norm(dim=1).mean() == pytest.approx(1.0, abs=1e-12)
    gram = ops.evecs.T @ (ops.mass[:, None] * ops.evecs)
    torch.testing.assert_close(gram, torch.eye(8, dtype=DT), atol=1e-10, rtol=0)


def test_operators_on_a_real_shape(faust_mesh):
    ops = compute_operators(faust_mesh, k=10, dtype=DT)
    assert float(ops.mass.sum()) == pytest.approx(1.0, abs=1e-10)
    gram = ops.evecs.T @ (ops.mass[:, None] * ops.evecs)
    torch.testing.assert_close(gram, torch.eye(10, dtype=DT), atol=1e-8, rtol=0)
    ones = torch.ones(ops.n_vertices, 1, dtype=DT)
    assert torch.sparse.mm(ops.grad_x, ones).abs().max() < 1e-8  # constants have zero gradient


# ---------------------------------------------------------------- cache


def _assert_same_ops(a, b):
    for name in ("vertices", "faces", "mass", "evals", "evecs"):
        assert torch.equal(getattr(a, name), getattr(b, name)), name
    assert torch.equal(_dense(a.grad_x), _dense(b.grad_x)) and torch.equal(_dense(a.grad_y), _dense(b.grad_y))
    assert a.scale == b.scale


def _forbid_recompute(monkeypatch):
    def boom(*args, **kwargs):
        raise AssertionError("recomputed instead of reading the cache")

    monkeypatch.setattr(O, "tangent_gradients", boom)
    monkeypatch.setattr(geofmap.spectral, "eigenpairs", boom)


def test_cache_reuse_gives_identical_tensors(tmp_path, moved_mesh, monkeypatch):
    first = compute_operators(moved_mesh, k=12, cache_dir=tmp_path)
    assert len(list(tmp_path.glob("basis-*.npz"))) == 1
    assert len(list(tmp_path.glob("grad-*.npz"))) == 1
    _forbid_recompute(monkeypatch)
    second = compute_operators(moved_mesh, k=12, cache_dir=tmp_path)
    _assert_same_ops(first, second)
    monkeypatch.undo()
    _assert_same_ops(first, compute_operators(moved_mesh, k=12))


@pytest.mark.parametrize("damage", ["garbage", "truncated", "empty"])
def test_corrupted_gradient_cache_warns_and_recomputes(tmp_path, moved_mesh, monkeypatch, damage):
    first = compute_operators(moved_mesh, k=12, cache_dir=tmp_path)
    (path,) = tmp_path.glob("grad-*.npz")
    data = path.read_bytes()
    path.write_bytes({"garbage": b"not an npz file at all" * 10, "truncated": data[: len(data) // 2],
                      "empty": b""}[damage])
    calls = []
    orig = O.tangent_gradients
    monkeypatch.setattr(O, "tangent_gradients", lambda *a, **k: calls.append(1) or orig(*a, **k))
    with pytest.warns(UserWarning, match="gradient cache"):
        second = compute_operators(moved_mesh, k=12, cache_dir=tmp_path)
    assert calls == [1]
    _assert_same_ops(first, second)
    # the recomputed gradients were written back: the next call reads them silently
    _forbid_recompute(monkeypatch)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        third = compute_operators(moved_mesh, k=12, cache_dir=tmp_path)
    _assert_same_ops(first, third)


def test_gradient_cache_of_another_shape_is_ignored(tmp_path, moved_mesh, monkeypatch):
    other = bumpy_shape(2, seed=5)
    compute_operators(other, k=8, cache_dir=tmp_path / "other")
    (foreign,) = (tmp_path / "other").glob("grad-*.npz")
    first = compute_operators(moved_mesh, k=8, cache_dir=tmp_path / "mine")
    (path,) = (tmp_path / "mine").glob("grad-*.npz")
    path.write_bytes(foreign.read_bytes())  # same vertex count, wrong key
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        second = compute_operators(moved_mesh, k=8, cache_dir=tmp_path / "mine")
    _assert_same_ops(first, second)


# ---------------------------------------------------------------- tangent gradients


def _plane_frame(rng):
    q = random_rotation(rng)
    return q[:, 0], q[:, 1], q[:, 2]


def _grid_mesh(rng, m=9):
    """A jittered, triangulated m x m grid in a random tilted plane."""
    e1, e2, _ = _plane_frame(rng)
    u, v = np.meshgrid(np.arange(m, dtype=float), np.arange(m, dtype=float), indexing="ij")
    uv = np.stack([u.ravel(), v.ravel()], 1) + rng.uniform(-0.2, 0.2, (m * m, 2))
    verts = 0.3 * (uv[:, :1] * e1 + uv[:, 1:] * e2) + rng.standard_normal(3)
    idx = np.arange(m * m).reshape(m, m)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    faces = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    return Mesh(verts, faces), np.cross(e1, e2)


def _check_linear_exact(mesh, plane_normal, rng, **kw):
    gx, gy, frames = tangent_gradients(mesh, **kw)
    n = mesh.n_vertices
    assert gx.shape == gy.shape == (n, n) and frames.shape == (n, 3, 3)
    # orthonormal, right-handed frames (x, y, n) with n the plane's normal
    np.testing.assert_allclose(np.einsum("nij,nkj->nik", frames, frames), np.broadcast_to(np.eye(3), (n, 3, 3)),
                               atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(frames), 1.0, atol=1e-12)
    np.testing.assert_allclose(np.abs(frames[:, 2] @ plane_normal), 1.0, atol=1e-10)
    for _ in range(3):
        a = rng.standard_normal(3)
        f = mesh.vertices @ a + rng.standard_normal()
        np.testing.assert_allclose(gx @ f, frames[:, 0] @ a, atol=1e-6 * np.linalg.norm(a))
        np.testing.assert_allclose(gy @ f, frames[:, 1] @ a, atol=1e-6 * np.linalg.norm(a))
    np.testing.assert_allclose(gx @ np.ones(n), 0.0, atol=1e-9)
    np.testing.assert_allclose(gy @ np.ones(n), 0.0, atol=1e-9)


def test_tangent_gradients_exact_for_linear_functions_on_flat_mesh(rng):
    mesh, normal = _grid_mesh(rng)
    _check_linear_exact(mesh, normal, rng)


def test_tangent_gradients_exact_for_linear_functions_on_planar_point_cloud(rng):
    e1, e2, normal = _plane_frame(rng)
    uv = rng.uniform(-1, 1, (300, 2))
    cloud = Mesh(uv[:, :1] * e1 + uv[:, 1:] * e2 + rng.standard_normal(3))
    assert cloud.is_point_cloud
    _check_linear_exact(cloud, normal, rng, n_neighbors=12)


def test_tangent_gradients_first_order_on_sphere():
    a = np.array([0.3, -1.2, 0.7])
    errors, sizes = [], []
    for s in (2, 3):
        mesh = icosphere(s)
        gx, gy, frames = tangent_gradients(mesh)
        f = mesh.vertices @ a
        # the surface gradient of a linear function is the tangential part of `a`
        err = np.hypot(gx @ f - frames[:, 0] @ a, gy @ f - frames[:, 1] @ a).max()
        h = np.linalg.norm(mesh.vertices[mesh.faces[:, 0]] - mesh.vertices[mesh.faces[:, 1]], axis=1).mean()
        errors.append(err)
        sizes.append(h)
        # normals are (close to) radial
        assert np.abs(np.einsum("ij,ij->i", frames[:, 2], mesh.vertices)).min() > 1 - h**2
        assert err < 0.25 * h * np.linalg.norm(a)
    rate = np.log(errors[0] / errors[1]) / np.log(sizes[0] / sizes[1])
    assert rate > 0.8, f"convergence rate {rate:.2f} below first order"


# ---------------------------------------------------------------- Operators


def _fields(ops, **changes):
    kw = {f: getattr(ops, f) for f in ("vertices", "faces", "mass", "evals", "evecs", "grad_x", "grad_y", "scale")}
    kw.update(changes)
    return kw


@pytest.mark.parametrize("name, value", [
    ("vertices", lambda o: o.vertices[:, :2]),
    ("vertices", lambda o: o.vertices.reshape(-1)),
    ("mass", lambda o: o.mass[:-1]),
    ("evecs", lambda o: o.evecs[:-1]),
    ("evecs", lambda o: o.evecs[:, 0]),
    ("evals", lambda o: o.evals[:-1]),
    ("grad_x", lambda o: torch.zeros(o.n_vertices, o.n_vertices + 1, dtype=DT)),
    ("grad_y", lambda o: torch.zeros(o.n_vertices - 1, o.n_vertices, dtype=DT)),
    ("grad_y", lambda o: None),  # grad_x without grad_y: has_gradients would claim both
    ("faces", lambda o: o.faces[:, :2]),
])
def test_operators_validation(ops64, name, value):
    with pytest.raises(ValueError, match=f"`{name}`"):
        Operators(**_fields(ops64, **{name: value(ops64)}))


def test_operators_to_float64_and_project(moved_mesh):
    ops = compute_operators(moved_mesh, k=10)
    ops64 = ops.to(dtype=DT)
    assert isinstance(ops64, Operators) and ops64 is not ops
    for name in ("vertices", "mass", "evals", "evecs", "grad_x", "grad_y"):
        a, b = getattr(ops, name), getattr(ops64, name)
        assert b.dtype == DT and getattr(ops, name).dtype == torch.float32, name
        torch.testing.assert_close(b.to_dense() if b.is_sparse else b, (a.to_dense() if a.is_sparse else a).double(),
                                   atol=0, rtol=0)
    assert ops64.faces.dtype == torch.int64 and torch.equal(ops64.faces, ops.faces)
    assert ops64.grad_x.is_sparse and ops64.scale == ops.scale
    assert ops64.to(device="cpu").evecs.device.type == "cpu"
    x = torch.randn(ops.n_vertices, 3, dtype=DT)
    torch.testing.assert_close(ops64.project(x), spectral_project(x, ops64.evecs, ops64.mass))
    torch.testing.assert_close(ops64.project(x, k=4), spectral_project(x, ops64.evecs[:, :4], ops64.mass))
    # a function in the span of the basis is reproduced (to the float32 rounding of the basis)
    c = torch.randn(10, 2, dtype=DT)
    torch.testing.assert_close(ops64.project(ops64.evecs @ c), c, atol=1e-5, rtol=0)


# ---------------------------------------------------------------- padding


@pytest.fixture(scope="module")
def two_ops():
    return [compute_operators(icosphere(1), k=10, dtype=DT, gradients=False),
            compute_operators(bumpy_shape(2, seed=1), k=12, dtype=DT, gradients=False)]


def test_pad_operators_masks_and_zeros(two_ops):
    a, b = two_ops
    pad = pad_operators(two_ops)
    assert isinstance(pad, PaddedOperators)
    assert pad.n_vertices == (42, 162)
    assert pad.mass.shape == (2, 162) and pad.evecs.shape == (2, 162, 10) and pad.evals.shape == (2, 10)
    assert pad.valid.dtype == torch.bool
    assert pad.valid[0, :42].all() and not pad.valid[0, 42:].any() and pad.valid[1].all()
    assert torch.all(pad.mass[0, 42:] == 0) and torch.all(pad.evecs[0, 42:] == 0)
    assert torch.equal(pad.mass[0, :42], a.mass) and torch.equal(pad.evecs[1], b.evecs[:, :10])
    assert torch.equal(pad.evals[1], b.evals[:10])
    assert pad_operators(two_ops, k=4).evecs.shape == (2, 162, 4)


def test_pad_operators_mask_is_on_the_device_of_the_operators(two_ops):
    """``valid`` used to be built on the CPU whatever the device of the operators (CUDA
    operators got a CPU mask); the meta device stands in for a GPU."""
    pad = pad_operators([o.to(device="meta") for o in two_ops])
    assert pad.mass.device.type == "meta"
    assert pad.valid.device == pad.mass.device == pad.evecs.device
    ref = pad_operators(two_ops)
    assert ref.valid.device.type == "cpu" and pad.valid.shape == ref.valid.shape


def test_spectral_project_on_padded_input_equals_unpadded(two_ops):
    gen = torch.Generator().manual_seed(0)
    pad = pad_operators(two_ops, k=8)
    values = [torch.randn(o.n_vertices, 5, dtype=DT, generator=gen) for o in two_ops]
    padded = pad.pad(values)
    assert padded.shape == (2, 162, 5) and torch.all(padded[0, 42:] == 0)
    padded[0, 42:] = 1e3  # whatever sits on padded vertices is ignored (zero mass)
    coeffs = spectral_project(padded, pad.evecs, pad.mass)
    for b, (o, v) in enumerate(zip(two_ops, values)):
        torch.testing.assert_close(coeffs[b], o.project(v, 8), atol=1e-12, rtol=0)
        torch.testing.assert_close(coeffs[b], spectral_project(v, o.evecs[:, :8], o.mass), atol=1e-12, rtol=0)


def test_pad_operators_errors(two_ops):
    with pytest.raises(ValueError, match="`k`"):
        pad_operators(two_ops, k=11)
    with pytest.raises(TypeError, match="`ops`"):
        pad_operators([])
    with pytest.raises(TypeError, match="`ops`"):
        pad_operators([two_ops[0], "not operators"])
    pad = pad_operators(two_ops)
    with pytest.raises(ValueError, match="`values`"):
        pad.pad([torch.zeros(42, 2)])
    with pytest.raises(ValueError, match=r"`values\[1\]`"):
        pad.pad([torch.zeros(42, 2), torch.zeros(161, 2)])


# ---------------------------------------------------------------- sparse_mm


@pytest.mark.parametrize("transpose", [False, True])
def test_sparse_mm_equals_dense_product_with_gradients(ops64, transpose):
    """Against the dense matrix (an independent reference): values, the gradient of x, and
    a second derivative through the backward (which is a product of the same kind)."""
    A = ops64.grad_x
    D = _dense(A).T if transpose else _dense(A)
    g = torch.Generator().manual_seed(0)
    x = torch.randn(A.shape[0], 5, generator=g, dtype=DT, requires_grad=True)
    w = torch.randn(A.shape[0], 5, generator=g, dtype=DT)
    y = O.sparse_mm(A, x, transpose=transpose)
    torch.testing.assert_close(y, D @ x.detach(), rtol=1e-12, atol=1e-12)
    (gx,) = torch.autograd.grad((y * w).sum(), x, create_graph=True)
    torch.testing.assert_close(gx, D.T @ w, rtol=1e-12, atol=1e-12)
    x2 = x[:, :2].detach().clone().requires_grad_()
    assert torch.autograd.gradcheck(lambda x: O.sparse_mm(A, x, transpose=transpose), (x2,))
    assert torch.autograd.gradgradcheck(lambda x: O.sparse_mm(A, x, transpose=transpose), (x2,))  # backward differentiable


def test_sparse_mm_equals_torch_sparse_mm_and_caches_the_csr_pair(ops64):
    A = ops64.grad_y
    x = torch.randn(A.shape[0], 3, dtype=DT)
    # float64, a few dozen terms per row: only summation order differs
    torch.testing.assert_close(O.sparse_mm(A, x), torch.sparse.mm(A, x), rtol=1e-12, atol=1e-12)
    torch.testing.assert_close(O.sparse_mm(A, x, transpose=True), torch.sparse.mm(A.t(), x), rtol=1e-12, atol=1e-12)
    assert O._csr_pair(A) is O._csr_pair(A)
    assert O._csr_pair(A)[0].layout == torch.sparse_csr
    # float32, the training dtype, with a gradient (default float32 tolerances)
    A32, x32 = A.float(), x.float().requires_grad_()
    y = O.sparse_mm(A32, x32)
    torch.testing.assert_close(y, torch.sparse.mm(A32, x32.detach()))
    y.sum().backward()
    torch.testing.assert_close(x32.grad, torch.sparse.mm(A32.t(), torch.ones_like(y)))


def test_sparse_mm_refuses_an_operator_that_requires_grad(ops64):
    A = ops64.grad_x.clone().requires_grad_()
    with pytest.raises(ValueError, match="`A` requires grad"):
        O.sparse_mm(A, torch.ones(A.shape[0], 1, dtype=DT))


def test_sparse_mm_passes_no_beta_warning_to_users():
    """torch warns once per process when a CSR tensor is first built: checked in fresh
    interpreters (in this one an earlier test may have used the warning up), with warnings
    turned into errors."""
    import subprocess
    import sys

    head = "import warnings, torch\nwarnings.simplefilter('error')\nA = torch.eye(4).to_sparse()\n"
    control = subprocess.run([sys.executable, "-c", head + "A.to_sparse_csr()\n"], capture_output=True, text=True)
    assert control.returncode != 0 and "beta" in control.stderr  # the warning exists and the filter raises it
    code = head + ("from geofmap_learn.operators import sparse_mm\n"
                   "assert torch.equal(sparse_mm(A, torch.ones(4, 2)), torch.ones(4, 2))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr


def test_sparse_mm_cache_entry_leaves_with_its_tensor(ops64):
    import gc

    B = ops64.grad_x.clone()
    O.sparse_mm(B, torch.ones(B.shape[0], 1, dtype=DT))
    key = id(B)
    assert key in O._CSR_PAIRS
    del B
    gc.collect()
    assert key not in O._CSR_PAIRS
