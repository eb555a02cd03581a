"""geofmap_learn.models: DeltaConv and its vector calculus (grad, div, curl, Hodge Laplacian)."""

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from geofmap.laplacian import mass_matrix  # noqa: E402
from geofmap.mesh import Mesh  # noqa: E402
from geofmap.shapes import bumpy_shape, icosphere  # noqa: E402
from geofmap_learn.models import (  # noqa: E402
    DeltaConv,
    Smoothed,
    build_extractor,
    hodge_laplacian,
    rotate_j,
    tangent_curl,
    tangent_div,
    tangent_grad,
)
from geofmap_learn.operators import Operators, _sparse_to_torch, compute_operators, tangent_gradients  # noqa: E402
from tests.learn_helpers import rotate_frames, with_gradients  # noqa: E402

DT = torch.float64

pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.fixture(autouse=True)
def _seed():
    torch.manual_seed(0)


def _grid(n=31):
    xs = np.linspace(-1.0, 1.0, n)
    X, Y = np.meshgrid(xs, xs)
    v = np.c_[X.ravel(), Y.ravel(), np.zeros(n * n)]
    a = (np.arange(n - 1)[:, None] * n + np.arange(n - 1)[None, :]).ravel()
    f = np.vstack([np.c_[a, a + 1, a + n + 1], np.c_[a, a + n + 1, a + n]])
    return Mesh(v, f)


@pytest.fixture(scope="module")
def flat():
    """Operators of a flat 31 x 31 grid (not normalised), its frames and interior mask."""
    mesh = _grid()
    gx, gy, frames = tangent_gradients(mesh)
    n = mesh.n_vertices
    ops = Operators(torch.tensor(mesh.vertices), torch.tensor(mesh.faces, dtype=torch.int64),
                    torch.tensor(mass_matrix(mesh.vertices, mesh.faces).diagonal()), torch.zeros(1, dtype=DT),
                    torch.zeros(n, 1, dtype=DT), _sparse_to_torch(gx, DT), _sparse_to_torch(gy, DT))
    interior = torch.tensor((np.abs(mesh.vertices[:, :2]) < 0.75).all(axis=1))
    return ops, torch.tensor(frames), interior


def _field(ops, frames, vec3):
    """A 3-D vector field ``(n, 3)`` in frame coordinates, one channel."""
    return (vec3 * frames[:, 0]).sum(1, keepdim=True), (vec3 * frames[:, 1]).sum(1, keepdim=True)


def test_vector_calculus_on_a_flat_grid_matches_the_analytic_values(flat):
    ops, frames, inner = flat
    p = ops.vertices
    radial = _field(ops, frames, p)  # v = (x, y): div 2, curl 0
    swirl = rotate_j(radial)  # v = (-y, x): div 0, curl 2
    torch.testing.assert_close(tangent_div(radial, ops)[inner], torch.full((int(inner.sum()), 1), 2.0, dtype=DT),
                               atol=1e-6, rtol=0)
    assert tangent_curl(radial, ops)[inner].abs().max() < 1e-9
    assert tangent_div(swirl, ops)[inner].abs().max() < 1e-9
    torch.testing.assert_close(tangent_curl(swirl, ops)[inner], torch.full((int(inner.sum()), 1), 2.0, dtype=DT),
                               atol=1e-6, rtol=0)
    x, y = p[:, :1], p[:, 1:2]
    f = x ** 2 + x * y
    g = tangent_grad(f, ops)
    assert tangent_curl(g, ops)[inner].abs().max() < 1e-9  # curl grad = 0
    torch.testing.assert_close(-tangent_div(g, ops)[inner], torch.full((int(inner.sum()), 1), -2.0, dtype=DT),
                               atol=1e-6, rtol=0)  # Delta f = -div grad f = -2
    # Hodge Laplacian of grad(x^3) = grad(Delta x^3) = grad(-6 x) = (-6, 0)
    hx, hy = hodge_laplacian(tangent_grad(x ** 3, ops), ops)
    deep = torch.tensor((np.abs(p[:, :2].numpy()) < 0.6).all(axis=1))
    expect = _field(ops, frames, torch.tensor([-6.0, 0.0, 0.0], dtype=DT).expand(p.shape[0], 3))
    torch.testing.assert_close(hx[deep], expect[0][deep], atol=1e-5, rtol=0)
    torch.testing.assert_close(hy[deep], expect[1][deep], atol=1e-5, rtol=0)


@pytest.fixture(scope="module")
def bumpy():
    return compute_operators(bumpy_shape(2, seed=0), k=24, dtype=DT)


def test_divergence_is_the_negative_adjoint_of_the_gradient(bumpy):
    ops = bumpy
    g = torch.Generator().manual_seed(3)
    f = torch.randn(ops.n_vertices, 4, generator=g, dtype=DT)
    v = (torch.randn(ops.n_vertices, 4, generator=g, dtype=DT), torch.randn(ops.n_vertices, 4, generator=g, dtype=DT))
    m = ops.mass[:, None]
    gx, gy = tangent_grad(f, ops)
    lhs = (m * (gx * v[0] + gy * v[1])).sum(0)
    rhs = -(m * f * tangent_div(v, ops)).sum(0)
    torch.testing.assert_close(lhs, rhs, atol=1e-10, rtol=1e-10)
    # -div grad is positive semi-definite for the mass inner product and kills constants
    lap = -tangent_div(tangent_grad(f, ops), ops)
    assert ((m * f * lap).sum(0) >= -1e-12).all()
    ones = torch.ones(ops.n_vertices, 1, dtype=DT)
    assert tangent_grad(ones, ops)[0].abs().max() < 1e-10


def _small(in_channels=3, out_channels=8, **kw):
    return DeltaConv(in_channels, out_channels, channels=(8, 16), k=6, emb_dims=16, **kw)


def test_deltaconv_scalars_do_not_depend_on_the_tangent_frames(bumpy):
    ops = bumpy
    rotated = rotate_frames(ops, seed=1)
    model = _small().double().eval()
    x = ops.vertices
    with torch.no_grad():
        out = model(x, ops)
        torch.testing.assert_close(model(x, rotated), out, atol=1e-9, rtol=1e-7)
        # the operators themselves: scalars invariant, vectors rotated
        f = x[:, :1] ** 2
        torch.testing.assert_close(tangent_div(tangent_grad(f, rotated), rotated), tangent_div(tangent_grad(f, ops), ops))
        # control: gradients that are not a frame rotation change the output
        stretched = with_gradients(ops, 2.0 * ops.grad_x.to_dense(), ops.grad_y)
        assert (model(x, stretched) - out).abs().max() > 1e-4


def test_deltaconv_output_hooks_smoothing_and_gradients(bumpy):
    ops = bumpy
    model = _small().double()
    assert model.n_hooks == 5
    seen = []
    out = model.eval()(ops.vertices, ops, hook=lambda i, h, o: seen.append((i, h.shape[1])) or h)
    assert out.shape == (ops.n_vertices, 8) and torch.isfinite(out).all()
    assert seen == [(0, 8), (1, 16), (2, 256), (3, 256), (4, 128)]
    wrapped = Smoothed(_small().double(), n_eig=16).train()
    out = wrapped(ops.vertices, ops)
    (out * torch.randn(out.shape, dtype=DT, generator=torch.Generator().manual_seed(2))).sum().backward()
    for name, p in wrapped.named_parameters():
        assert p.grad is not None and torch.isfinite(p.grad).all() and p.grad.abs().sum() > 0, name
    m = build_extractor("deltaconv", out_channels=7, k=5, smooth=True, n_eig=20)
    assert type(m) is Smoothed and type(m.extractor) is DeltaConv and m.extractor.k == 5
    assert len(m.times) == m.extractor.n_hooks == 6  # default channels (64, 128, 256) + 3 head layers


def test_deltaconv_on_a_point_cloud():
    mesh = icosphere(2)
    ops = compute_operators(Mesh(mesh.vertices, np.zeros((0, 3), dtype=np.int64)), k=16)
    model = _small().eval()
    with torch.no_grad():
        out = model(ops.vertices, ops)
    assert out.shape == (162, 8) and torch.isfinite(out).all()


def test_deltaconv_input_errors(bumpy):
    no_grads = compute_operators(icosphere(1), k=8, gradients=False)
    model = _small()
    with pytest.raises(ValueError, match="DeltaConv needs `ops` with gradient operators"):
        model(no_grads.vertices, no_grads)
    with pytest.raises(ValueError, match="`x` must have shape"):
        model.double()(bumpy.vertices[:, :2], bumpy)
    with pytest.raises(ValueError, match="`channels`"):
        DeltaConv(channels=())
    with pytest.raises(ValueError, match="`channels`"):
        DeltaConv(channels=(8, 0))
    with pytest.raises(ValueError, match="`k`"):
        DeltaConv(k=0)
    with pytest.raises(ValueError, match="tangent_div needs `ops` with gradient operators"):
        tangent_div((no_grads.vertices, no_grads.vertices), no_grads)


@pytest.mark.parametrize("chunk", [1024, 7])
def test_neighbor_max_equals_gather_amax_with_its_gradient(chunk):
    from geofmap_learn.models import _NeighborMax

    g = torch.Generator().manual_seed(4)
    y = torch.randn(40, 5, dtype=DT, generator=g, requires_grad=True)
    idx = torch.randint(0, 40, (40, 6), generator=g)
    out = _NeighborMax.apply(y, idx, chunk)
    ref = y[idx].amax(dim=1)
    torch.testing.assert_close(out, ref, rtol=0, atol=0)
    w = torch.randn(40, 5, dtype=DT, generator=g)
    (gy,) = torch.autograd.grad((out * w).sum(), y)
    (gr,) = torch.autograd.grad((ref * w).sum(), y)
    torch.testing.assert_close(gy, gr)
    assert torch.autograd.gradcheck(lambda t: _NeighborMax.apply(t, idx, chunk), (y,))


def test_fixed_graph_is_computed_once_per_operators(bumpy):
    from geofmap_learn.models import _fixed_knn, knn_graph

    a = _fixed_knn(bumpy, 6)
    assert a is _fixed_knn(bumpy, 6)
    torch.testing.assert_close(a, knn_graph(bumpy.vertices, 6))
    other = compute_operators(bumpy_shape(2, seed=1), k=8, dtype=DT)
    assert not torch.equal(_fixed_knn(other, 6), a) and _fixed_knn(bumpy, 4).shape == (162, 4)


def test_gradient_operator_norm_equals_a_loop_over_dense_rows_and_ignores_the_frames(bumpy):
    from geofmap_learn.models import gradient_operator_norm

    gx, gy = bumpy.grad_x.to_dense().numpy(), bumpy.grad_y.to_dense().numpy()
    ref = max(sum(np.hypot(gx[i, j], gy[i, j]) for j in range(gx.shape[1])) for i in range(gx.shape[0]))
    assert gradient_operator_norm(bumpy) == pytest.approx(ref, rel=1e-12)
    assert gradient_operator_norm(rotate_frames(bumpy, seed=3)) == pytest.approx(ref, rel=1e-12)
    assert gradient_operator_norm(with_gradients(bumpy, 3.0 * bumpy.grad_x.to_dense(), 3.0 * bumpy.grad_y.to_dense())) == (
        pytest.approx(3.0 * ref, rel=1e-12))
    # a grad_y with another sparsity pattern (one entry zeroed and dropped)
    gy_d = bumpy.grad_y.to_dense().clone()
    i, j = np.argwhere(gy != 0)[0]
    gy_d[i, j] = 0.0
    gy2 = gy.copy()
    gy2[i, j] = 0.0
    ref2 = max(sum(np.hypot(gx[r, c], gy2[r, c]) for c in range(gx.shape[1])) for r in range(gx.shape[0]))
    assert gradient_operator_norm(with_gradients(bumpy, bumpy.grad_x.to_dense(), gy_d)) == pytest.approx(ref2, rel=1e-12)


def test_scaled_operators(bumpy):
    ops = bumpy
    g = torch.Generator().manual_seed(5)
    f = torch.randn(ops.n_vertices, 3, generator=g, dtype=DT)
    v = tangent_grad(f, ops)
    c = 0.25
    torch.testing.assert_close(torch.stack(tangent_grad(f, ops, operator_scale=c)), c * torch.stack(v))
    torch.testing.assert_close(tangent_div(v, ops, operator_scale=c), c * tangent_div(v, ops))
    torch.testing.assert_close(tangent_curl(v, ops, operator_scale=c), c * tangent_curl(v, ops))
    hodge = c * c * torch.stack(hodge_laplacian(v, ops))
    torch.testing.assert_close(torch.stack(hodge_laplacian(v, ops, operator_scale=c)), hodge)
    # the path DeltaConv takes: div and curl computed once with the same scale, passed in
    div, curl = tangent_div(v, ops, operator_scale=c), tangent_curl(v, ops, operator_scale=c)
    torch.testing.assert_close(torch.stack(hodge_laplacian(v, ops, div=div, curl=curl, operator_scale=c)), hodge)


def test_deltaconv_normalized_gradients_remove_the_operator_scale(bumpy):
    """With G / |G|_inf the output does not change when G is multiplied by a constant
    (another sampling density or scale of the same shape); without it, it does."""
    ops = bumpy
    tripled = with_gradients(ops, 3.0 * ops.grad_x.to_dense(), 3.0 * ops.grad_y.to_dense())
    x = ops.vertices
    with torch.no_grad():
        model = _small().double().eval()
        assert model.normalize_operators
        torch.testing.assert_close(model(x, tripled), model(x, ops), atol=1e-9, rtol=1e-7)
        raw = _small(normalize_operators=False).double().eval()
        assert (raw(x, tripled) - raw(x, ops)).abs().max() > 1e-3
    with pytest.raises(TypeError, match="`normalize_operators`"):
        DeltaConv(normalize_operators="yes")


def test_deltaconv_with_a_zero_gradient_operator_stays_finite(bumpy):
    """A degenerate shape whose gradient is zero: no division by its zero norm."""
    from geofmap_learn.models import gradient_operator_norm

    zero = with_gradients(bumpy, 0.0 * bumpy.grad_x.to_dense(), 0.0 * bumpy.grad_y.to_dense())
    assert gradient_operator_norm(zero) == 0.0
    with torch.no_grad():
        out = _small().double().eval()(zero.vertices, zero)
    assert torch.isfinite(out).all()
