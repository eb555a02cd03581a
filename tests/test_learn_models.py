"""geofmap_learn.models: DiffusionNet, DGCNN, the Smoothed wrapper, inputs and k-NN graphs."""

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from torch import nn  # noqa: E402

from geofmap.mesh import Mesh  # noqa: E402
from geofmap.shapes import bumpy_shape, icosphere, random_rotation  # noqa: E402
from geofmap_learn.models import (  # noqa: E402
    DGCNN,
    EXTRACTORS,
    INPUTS,
    DeltaConv,
    DiffusionNet,
    Smoothed,
    build_extractor,
    input_features,
    knn_graph,
    layer_outputs,
    spectral_diffusion,
)
from geofmap_learn.modules import DeepFmapNet, SoftProperFmap  # noqa: E402
from geofmap_learn.operators import Operators, compute_operators  # noqa: E402
from tests.learn_helpers import rotate_frames, with_gradients  # noqa: E402

DT = torch.float64


pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.fixture(autouse=True)
def _seed():
    torch.manual_seed(0)


@pytest.fixture(scope="module")
def ico_ops():
    """float32 operators of a 162-vertex icosphere, 32 eigenpairs."""
    return compute_operators(icosphere(2), k=32)


@pytest.fixture(scope="module")
def bumpy_ops():
    """float64 operators of a 162-vertex shape without symmetry, and of a rotated, moved copy."""
    mesh = bumpy_shape(2, seed=0)
    rot = random_rotation(np.random.default_rng(0))
    moved = Mesh(mesh.vertices @ rot.T + np.array([0.5, -1.0, 2.0]), mesh.faces)
    return compute_operators(mesh, k=24, dtype=DT), compute_operators(moved, k=24, dtype=DT)


def _small_dnet(in_channels=3, out_channels=8, **kw):
    return DiffusionNet(in_channels, out_channels, width=16, n_blocks=2, **kw)


def _small_dgcnn(in_channels=3, out_channels=8):
    return DGCNN(in_channels, out_channels, k=8, emb_dims=32)


# ---------------------------------------------------------------- shapes and inputs


def test_diffusionnet_and_dgcnn_output_shapes(ico_ops):
    x = input_features(ico_ops, "xyz")
    assert x is ico_ops.vertices
    for model in (DiffusionNet(), DGCNN()):
        out = model(x, ico_ops)
        assert out.shape == (162, 128) and out.dtype == torch.float32
        assert torch.isfinite(out).all()
    model = DiffusionNet(in_channels=32, out_channels=5, width=8, n_blocks=1)
    assert model(input_features(ico_ops, "wks", n_descr=32), ico_ops).shape == (162, 5)


def test_input_features(ico_ops):
    assert INPUTS == ("xyz", "hks", "wks")
    v = torch.zeros(162, 3)
    assert input_features(ico_ops, "xyz", vertices=v) is v
    for kind in ("hks", "wks"):
        d = input_features(ico_ops, kind, n_descr=32)  # WKS needs more than 28 (spectral.wks)
        assert d.shape == (162, 32) and d.dtype == ico_ops.evecs.dtype and torch.isfinite(d).all()
    with pytest.raises(ValueError, match="`kind`"):
        input_features(ico_ops, "normals")


@pytest.mark.parametrize("kind", ["wks", "hks"])
def test_diffusionnet_rotation_invariant_with_intrinsic_input(bumpy_ops, kind):
    ops, ops_moved = bumpy_ops
    x, x_moved = input_features(ops, kind, n_descr=32), input_features(ops_moved, kind, n_descr=32)
    torch.testing.assert_close(x, x_moved, atol=1e-10, rtol=1e-8)
    model = _small_dnet(32).double().eval()
    with torch.no_grad():
        out, out_moved = model(x, ops), model(x_moved, ops_moved)
    torch.testing.assert_close(out, out_moved, atol=1e-9, rtol=1e-8)
    # control: the xyz input is not rotation invariant, and neither is the output on it
    model = _small_dnet(3).double().eval()
    with torch.no_grad():
        diff = (model(ops.vertices, ops) - model(ops_moved.vertices, ops_moved)).abs().max()
    assert diff > 1e-3


@pytest.mark.parametrize("rotations", [True, False], ids=["complex", "real"])
def test_gradient_features_invariant_to_tangent_frames(bumpy_ops, rotations):
    """Rotating every tangent frame by its own angle rotates each vertex's gradient
    coordinates, ``g -> exp(-i theta) g``; the gradient features must not change."""
    ops, _ = bumpy_ops
    rotated = rotate_frames(ops, seed=1)
    model = _small_dnet(3, gradient_rotations=rotations).double().eval()
    x = ops.vertices
    with torch.no_grad():
        out = model(x, ops)
        torch.testing.assert_close(model(x, rotated), out, atol=1e-10, rtol=1e-8)
        # control: a change of the gradients that is not a rotation does change the output
        stretched = with_gradients(ops, 2.0 * ops.grad_x.to_dense(), ops.grad_y.to_dense())
        assert (model(x, stretched) - out).abs().max() > 1e-4


# ---------------------------------------------------------------- hooks and Smoothed


@pytest.mark.parametrize("make", [lambda: DiffusionNet(width=8, n_blocks=3), _small_dgcnn], ids=["dnet", "dgcnn"])
def test_hook_count_equals_n_hooks(ico_ops, make):
    model = make()
    seen = []

    def hook(i, h, ops):
        assert ops is ico_ops and h.shape[0] == 162
        seen.append(i)
        return h

    with torch.no_grad():
        hooked = model.eval()(ico_ops.vertices, ico_ops, hook=hook)
        plain = model(ico_ops.vertices, ico_ops)
    assert seen == list(range(model.n_hooks))
    torch.testing.assert_close(hooked, plain)  # an identity hook changes nothing
    assert (DiffusionNet(n_blocks=3).n_hooks, _small_dgcnn().n_hooks) == (3, 6)
    wrapped = Smoothed(model, n_eig=16)
    assert len(wrapped.times) == model.n_hooks
    calls = []
    original = wrapped.smooth
    wrapped.smooth = lambda i, h, ops: calls.append(i) or original(i, h, ops)
    with torch.no_grad():
        wrapped(ico_ops.vertices, ico_ops)
    assert calls == list(range(model.n_hooks))


@pytest.mark.parametrize("make", [lambda: _small_dnet(), _small_dgcnn], ids=["dnet", "dgcnn"])
def test_smoothed_with_huge_time_is_constant(bumpy_ops, make):
    ops, _ = bumpy_ops
    model = make().double().eval()
    with torch.no_grad():
        plain = model(ops.vertices, ops)
        smooth = Smoothed(model, n_eig=24, init_time=1e4)(ops.vertices, ops)
    assert plain.std(0).max() > 1e-3 * plain.abs().max()
    assert smooth.std(0).max() < 1e-8 * smooth.abs().max()


def test_spectral_diffusion_time_zero_is_projection(ico_ops):
    ops = ico_ops.to(dtype=DT)
    x = torch.randn(162, 4, dtype=DT)
    torch.testing.assert_close(spectral_diffusion(x, ops, torch.zeros(4, dtype=DT)), ops.evecs @ ops.project(x))
    torch.testing.assert_close(spectral_diffusion(x, ops, torch.tensor(0.0, dtype=DT), k=8),
                               ops.evecs[:, :8] @ ops.project(x, 8))
    # per-channel times: Phi exp(-t Lambda) Phi^T M x, column by column
    t = torch.tensor([0.0, 1e-3, 1e-2, 1.0], dtype=DT)
    out = spectral_diffusion(x, ops, t, k=10)
    for j in range(4):
        ref = ops.evecs[:, :10] @ (torch.exp(-t[j] * ops.evals[:10]) * ops.project(x[:, j:j + 1], 10)[:, 0])
        torch.testing.assert_close(out[:, j], ref)
    # a constant is a fixed point
    ones = torch.ones(162, 1, dtype=DT)
    torch.testing.assert_close(spectral_diffusion(ones, ops, torch.tensor(5.0, dtype=DT)), ones, atol=1e-6, rtol=0)


def test_smoothed_layer_output_lies_in_span_of_first_eigenvectors(bumpy_ops, monkeypatch):
    ops, _ = bumpy_ops
    n_eig = 10
    model = Smoothed(_small_dnet().double(), n_eig=n_eig, init_time=1e-4)
    outputs = []
    original = model.smooth

    def recording(i, h, o):
        out = original(i, h, o)
        outputs.append(out.detach())
        return out

    monkeypatch.setattr(model, "smooth", recording)
    model(ops.vertices, ops)
    assert len(outputs) == model.extractor.n_hooks
    phi, m = ops.evecs, ops.mass[:, None]
    for h in outputs:
        coeffs = phi.T @ (m * h)  # (24, c): on all 24 eigenvectors of ops
        assert coeffs[:n_eig].abs().max() > 1e-3
        assert coeffs[n_eig:].abs().max() < 1e-10 * coeffs.abs().max()  # nothing beyond the first n_eig
        torch.testing.assert_close(phi[:, :n_eig] @ coeffs[:n_eig], h, atol=1e-10, rtol=0)  # the span is complete


def test_learned_times_stay_positive_after_a_negative_step(ico_ops):
    model = Smoothed(_small_dnet(), n_eig=16, init_time=1e-3)
    params = list(model.times) + [b.time for b in model.extractor.blocks]
    opt = torch.optim.SGD(params, lr=1.0)
    loss = sum(p.sum() for p in params)  # gradient 1: the step lowers every raw time by 1
    loss.backward()
    opt.step()
    assert all(float(p.detach().max()) < 0 for p in params)
    times = model.diffusion_times()
    assert len(times) == 2 and all(t > 0 for t in times)
    assert times[0] == pytest.approx(abs(1e-3 - 1.0) + 1e-8, rel=1e-6)
    # the smoothing uses that positive time: it contracts, never blows up
    h = torch.randn(162, 16)
    out = model.smooth(0, h, ico_ops)
    torch.testing.assert_close(out, spectral_diffusion(h, ico_ops, torch.tensor([times[0]]), 16))
    assert out.norm() <= spectral_diffusion(h, ico_ops, torch.tensor(0.0), 16).norm()
    with torch.no_grad():
        assert torch.isfinite(model(ico_ops.vertices, ico_ops)).all()


# ---------------------------------------------------------------- DGCNN graph


def _brute_knn(x, k):
    d = ((x[:, None, :] - x[None, :, :]) ** 2).sum(-1)
    return np.argsort(d, axis=1, kind="stable")[:, :k]


@pytest.mark.parametrize("chunk", [2048, 7])
@pytest.mark.parametrize("dim", [4, 3, 2], ids=["dense", "kdtree-3d", "kdtree-2d"])
def test_knn_graph_equals_brute_force(rng, chunk, dim):
    x = rng.standard_normal((60, dim))
    for dtype in (torch.float64, torch.float32):
        idx = knn_graph(torch.tensor(x, dtype=dtype), 9, chunk=chunk)
        assert idx.shape == (60, 9) and idx.dtype == torch.int64
        np.testing.assert_array_equal(idx.numpy(), _brute_knn(x, 9))
        assert np.all(idx[:, 0].numpy() == np.arange(60))  # each point is its own nearest neighbour
    assert knn_graph(torch.tensor(x[:5]), 9).shape == (5, 5)  # k is capped at n
    assert knn_graph(torch.tensor(x[:1]), 9).shape == (1, 1)


@pytest.mark.parametrize("n_layers", [1, 2])
def test_edge_conv_equals_the_edge_input_formula(rng, n_layers):
    """The per-point split of the first linear map gives the textbook EdgeConv
    ``max_j mlp([x_j - x_i, x_i])`` (edge input formed explicitly here), values and gradients."""
    from geofmap_learn.models import _edge_conv, _PointMLP

    sizes = [(2 * 5, 7), (7, 6)][:n_layers]
    layers = [_PointMLP(a, b).double() for a, b in sizes]
    for layer in layers:  # non-trivial BatchNorm affine parameters
        layer.bn.weight.data.uniform_(-1.5, 1.5)
        layer.bn.bias.data.uniform_(-0.5, 0.5)
    x = torch.tensor(rng.standard_normal((40, 5)), requires_grad=True)
    idx = torch.tensor(rng.integers(0, 40, size=(40, 6)))
    out = _edge_conv(layers, x, idx)

    edge_in = torch.cat([x[idx] - x[:, None, :], x[:, None, :].expand(-1, 6, -1)], dim=-1)
    ref = nn.Sequential(*layers)(edge_in).amax(dim=1)
    assert out.shape == (40, sizes[-1][1])
    torch.testing.assert_close(out, ref, rtol=1e-12, atol=1e-12)
    params = [x] + [p for layer in layers for p in layer.parameters()]
    g = torch.tensor(rng.standard_normal(out.shape))
    for a, b in zip(torch.autograd.grad((out * g).sum(), params), torch.autograd.grad((ref * g).sum(), params)):
        torch.testing.assert_close(a, b, rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("make", [_small_dgcnn, lambda: DeltaConv(3, 8, channels=(8, 12), k=6, emb_dims=32)],
                         ids=["dgcnn", "deltaconv"])
@pytest.mark.parametrize("training", [True, False])
def test_segmentation_head_equals_the_concatenation_formula(rng, make, training):
    """The head's first layer on ``[g, local]`` with ``g``'s product computed once equals the
    layer applied to the explicit concatenation, in values and gradients (with dropout in
    training mode: the same masks from the same seed)."""
    from geofmap_learn.models import _segmentation_head

    net = make().double().train(training)
    for layer in net.head:
        layer.bn.weight.data.uniform_(-1.5, 1.5)
    width = net.glob.lin.in_features
    local = torch.tensor(rng.standard_normal((30, width)), requires_grad=True)

    def reference(local):
        g = net.glob(local).amax(dim=0, keepdim=True).expand(local.shape[0], -1)
        h = torch.cat([g, local], dim=-1)
        for i, layer in enumerate(net.head):
            h = layer(h)
            if i < 2:
                h = net.drop(h)
        return net.last(h)

    torch.manual_seed(3)
    out = _segmentation_head(net, local, None, lambda i, h, o: h, 0)
    torch.manual_seed(3)
    ref = reference(local)
    torch.testing.assert_close(out, ref, rtol=1e-12, atol=1e-12)
    params = [local] + list(net.glob.parameters()) + list(net.head.parameters()) + list(net.last.parameters())
    g = torch.tensor(rng.standard_normal(out.shape))
    got = torch.autograd.grad((out * g).sum(), params, allow_unused=True)
    want = torch.autograd.grad((ref * g).sum(), params, allow_unused=True)
    for a, b in zip(got, want):
        assert (a is None) == (b is None)
        if a is not None:
            torch.testing.assert_close(a, b, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("make", [lambda: DGCNN(3, 8, k=8, emb_dims=32, dropout=0.0),
                                  lambda: DeltaConv(3, 8, channels=(8, 12), k=6, emb_dims=32, dropout=0.0)],
                         ids=["dgcnn", "deltaconv"])
def test_batchnorm_uses_the_shapes_own_statistics(bumpy_ops, make):
    """Per-shape normalisation: without dropout, evaluation gives what training gives, and
    a shape's features do not depend on the shapes seen before (no running state)."""
    ops_a = bumpy_ops[0]
    ops_b = compute_operators(icosphere(2), k=24, dtype=DT)
    net = make().double()
    assert not any(isinstance(b, nn.BatchNorm1d) and b.track_running_stats for b in net.modules())
    x_a, x_b = ops_a.vertices, ops_b.vertices
    with torch.no_grad():
        train_out = net.train()(x_b, ops_b)
        fresh = net.eval()(x_b, ops_b)
        for _ in range(3):  # training passes on another shape change no state
            net.train()(x_a * 3.0 + 1.0, ops_a)
        after = net.eval()(x_b, ops_b)
    torch.testing.assert_close(fresh, train_out, rtol=1e-12, atol=1e-12)
    torch.testing.assert_close(after, fresh, rtol=0, atol=0)
    assert not torch.allclose(net.eval()(x_a, ops_a)[:5], fresh[:5])  # control: another shape differs


# ---------------------------------------------------------------- errors, builder, gradients


def test_model_input_errors(ico_ops):
    dnet, dgcnn = _small_dnet(), _small_dgcnn()
    for model in (dnet, dgcnn):
        with pytest.raises(ValueError, match="`x`"):
            model(torch.zeros(162, 4), ico_ops)
        with pytest.raises(ValueError, match="`x`"):
            model(torch.zeros(161, 3), ico_ops)
        with pytest.raises(ValueError, match="`x`"):
            model(torch.zeros(162), ico_ops)
        with pytest.raises(ValueError, match="`x`"):
            model(np.zeros((162, 3)), ico_ops)
        with pytest.raises(TypeError, match="`ops`"):
            model(ico_ops.vertices, {"evecs": ico_ops.evecs})
    no_grad_ops = compute_operators(icosphere(2), k=8, gradients=False)
    with pytest.raises(ValueError, match="gradient operators"):
        dnet(no_grad_ops.vertices, no_grad_ops)
    assert _small_dnet(gradient_features=False)(no_grad_ops.vertices, no_grad_ops).shape == (162, 8)
    assert dgcnn(no_grad_ops.vertices, no_grad_ops).shape == (162, 8)  # DGCNN needs no gradients
    with pytest.raises(ValueError, match="n_eig"):
        Smoothed(_small_dnet(), n_eig=33)(ico_ops.vertices, ico_ops)


def test_constructor_errors():
    with pytest.raises(TypeError, match="`extractor`"):
        Smoothed(nn.Linear(3, 3))
    with pytest.raises(ValueError, match="`n_eig`"):
        Smoothed(_small_dnet(), n_eig=0)
    with pytest.raises(TypeError, match="`n_eig`"):
        Smoothed(_small_dnet(), n_eig=12.5)
    with pytest.raises(ValueError, match="`init_time`"):
        Smoothed(_small_dnet(), init_time=-1e-3)
    with pytest.raises(ValueError, match="`width`"):
        DiffusionNet(width=0)
    with pytest.raises(ValueError, match="`n_blocks`"):
        DiffusionNet(n_blocks=-1)
    with pytest.raises(ValueError, match="`k`"):
        DGCNN(k=0)
    with pytest.raises(TypeError, match="`out_channels`"):
        DGCNN(out_channels=2.0)
    with pytest.raises(ValueError, match="`extractor`"):
        build_extractor("pointnet")


def test_build_extractor_names():
    assert EXTRACTORS == ("diffusionnet", "dgcnn", "deltaconv")
    m = build_extractor("diffusionnet", in_channels=16, out_channels=32, width=8, n_blocks=2)
    assert type(m) is DiffusionNet and (m.in_channels, m.out_channels, len(m.blocks)) == (16, 32, 2)
    m = build_extractor("dgcnn", out_channels=7, k=5)
    assert type(m) is DGCNN and (m.in_channels, m.out_channels, m.k) == (3, 7, 5)
    for name, cls in (("diffusionnet", DiffusionNet), ("dgcnn", DGCNN)):
        m = build_extractor(name, smooth=True, n_eig=20)
        assert type(m) is Smoothed and type(m.extractor) is cls and m.n_eig == 20
        assert (m.in_channels, m.out_channels) == (3, 128) and len(m.times) == m.extractor.n_hooks


@pytest.mark.parametrize("make", [
    lambda: _small_dnet(),
    lambda: _small_dgcnn(),
    lambda: Smoothed(_small_dnet(), n_eig=16),
    lambda: Smoothed(_small_dgcnn(), n_eig=16),
], ids=["dnet", "dgcnn", "smoothed-dnet", "smoothed-dgcnn"])
def test_every_parameter_receives_a_gradient(ico_ops, make):
    model = make().train()
    out = model(ico_ops.vertices, ico_ops)
    weights = torch.randn(out.shape, generator=torch.Generator().manual_seed(2))
    (out * weights).sum().backward()
    for name, p in model.named_parameters():
        assert p.grad is not None, name
        assert torch.isfinite(p.grad).all(), name
        assert p.grad.abs().sum() > 0, name


def test_diffusionnet_k_diffusion_larger_than_ops_rejected():
    ops = compute_operators(icosphere(2), k=16)
    net = DiffusionNet(3, 8, width=8, n_blocks=1, k_diffusion=32)
    with pytest.raises(ValueError, match="k_diffusion=32"):
        net(ops.vertices, ops)


@pytest.mark.parametrize("p", [0.5, 0.3])
def test_fast_dropout_statistics(p):
    """Both mask paths (the bits of random words for p = 0.5, a uniform draw otherwise):
    the drop rate, unbiasedness, no correlation between neighbouring entries or between
    entries 32 apart (the same bit of consecutive words), the gradient is the mask."""
    from geofmap_learn.models import _Dropout

    torch.manual_seed(0)
    d = _Dropout(p)
    x = torch.ones(400, 1000, requires_grad=True)  # 400k entries: 3 sigma of a rate ~ 0.0023
    y = d(x)
    scale = 1.0 / (1.0 - p)
    vals = torch.unique(y.detach())
    assert torch.allclose(vals, torch.tensor([0.0, scale]))
    kept = (y != 0).float()
    assert abs(float(1 - kept.mean()) - p) < 0.0025
    assert abs(float(y.detach().mean()) - 1.0) < 0.005 * scale  # unbiased
    flat = kept.reshape(-1)
    q = 1 - p
    for lag in (1, 31, 32, 33, 1000):  # P(both kept) = q^2 for independent entries
        assert abs(float((flat[:-lag] * flat[lag:]).mean()) - q * q) < 0.004, lag
    y.sum().backward()
    torch.testing.assert_close(x.grad, (y != 0).float() * scale)
    d.eval()
    assert torch.equal(d(x), x)
    assert torch.equal(_Dropout(0.0).train()(x), x)


@pytest.mark.parametrize("make", [lambda: _small_dnet(), _small_dgcnn], ids=["dnet", "dgcnn"])
def test_layer_outputs_records_every_inner_layer_before_and_after_smoothing(bumpy_ops, make):
    ops, _ = bumpy_ops
    plain = make().double().eval()
    with torch.no_grad():
        layers, out = layer_outputs(plain, ops.vertices, ops)
        torch.testing.assert_close(out, plain(ops.vertices, ops))
    assert len(layers) == plain.n_hooks
    assert all(b is a for b, a in layers)  # nothing smooths them
    wrapped = Smoothed(plain, n_eig=10, init_time=1e-2)
    with torch.no_grad():
        layers, out = layer_outputs(wrapped, ops.vertices, ops)
        torch.testing.assert_close(out, wrapped(ops.vertices, ops))
    assert len(layers) == plain.n_hooks
    for i, (before, after) in enumerate(layers):
        torch.testing.assert_close(after, wrapped.smooth(i, before, ops))
        assert (after - before).abs().max() > 1e-6 * before.abs().max()  # the smoothing did something
    # `after` of layer i is what layer i + 1 read: replaying the hooks by hand gives the same
    seen = []
    with torch.no_grad():
        plain(ops.vertices, ops, hook=lambda i, h, o: (seen.append(h.clone()), wrapped.smooth(i, h, o))[1])
    for (before, _), ref in zip(layers, seen):
        torch.testing.assert_close(before, ref)


def test_layer_outputs_refuses_an_extractor_without_hooks(ico_ops):
    with pytest.raises(TypeError, match="`extractor` must be a layered extractor"):
        layer_outputs(nn.Linear(3, 4), ico_ops.vertices, ico_ops)


# ---------------------------------------------------------------- review: invariants and argument checks


def _permuted(ops, perm):
    """``ops`` of the same mesh with its vertices reordered: new vertex ``i`` is old ``perm[i]``."""
    inv = torch.argsort(perm)
    gx, gy = (g.to_dense()[perm][:, perm] for g in (ops.grad_x, ops.grad_y))
    return Operators(ops.vertices[perm], inv[ops.faces], ops.mass[perm], ops.evals, ops.evecs[perm],
                     gx.to_sparse(), gy.to_sparse(), ops.scale)


@pytest.mark.parametrize("make", [
    lambda: _small_dnet(),
    lambda: _small_dgcnn(),
    lambda: DeltaConv(3, 8, channels=(8, 12), k=6, emb_dims=32),
    lambda: Smoothed(_small_dgcnn(), n_eig=16),
    lambda: Smoothed(DeltaConv(3, 8, channels=(8, 12), k=6, emb_dims=32), n_eig=16),
], ids=["dnet", "dgcnn", "deltaconv", "smoothed-dgcnn", "smoothed-deltaconv"])
def test_models_are_permutation_equivariant_and_deterministic_in_eval(bumpy_ops, make):
    """Reordering the vertices of a mesh and of its operators reorders the features the same
    way (no k-NN ties on this shape); two evaluation passes agree bit for bit."""
    ops, _ = bumpy_ops
    perm = torch.randperm(ops.n_vertices, generator=torch.Generator().manual_seed(3))
    model = make().double().eval()
    with torch.no_grad():
        out = model(ops.vertices, ops)
        again = model(ops.vertices, ops)
        permuted = model(ops.vertices[perm], _permuted(ops, perm))
    assert torch.equal(out, again)
    torch.testing.assert_close(permuted, out[perm], atol=1e-12, rtol=1e-10)


def _lin(a, b, bias=True):
    return a * b + (b if bias else 0)


def _point(a, b):  # _PointMLP: linear without bias, BatchNorm weight and bias
    return a * b + 2 * b


def _n_params(model):
    return sum(p.numel() for p in model.parameters())


def test_parameter_counts_and_state_dict_keys_are_stable():
    """The default configurations, counted by hand from the published architectures; no
    BatchNorm running statistics in the state dict (per-shape normalisation)."""
    w = 128
    block = w + 2 * w * w + _lin(3 * w, w) + _lin(w, w) + _lin(w, w)  # time, A_re, A_im, MLP
    assert _n_params(DiffusionNet()) == _lin(3, w) + 4 * block + _lin(w, 128)
    head = _point(256, 256) + _point(256, 128) + _lin(128, 128)
    dgcnn = (_point(6, 64) + _point(64, 64) + _point(128, 64) + _point(64, 64) + _point(128, 64)
             + _point(192, 1024) + _point(1024 + 192, 256) + head)
    assert _n_params(DGCNN()) == dgcnn

    def vec(sizes):
        return sum(a * b + 2 * b for a, b in zip(sizes[:-1], sizes[1:]))

    layers = (_point(3 + 9, 64) + _point(64, 64) + vec([12, 64, 64])
              + _point(64 + 192, 128) + _point(128, 128) + vec([256, 128, 128])
              + _point(128 + 384, 256) + _point(256, 256))
    assert _n_params(DeltaConv()) == layers + _point(448, 1024) + _point(1024 + 448, 256) + head
    for model in (DiffusionNet(), DGCNN(), DeltaConv()):
        keys = list(Smoothed(model).state_dict())
        assert not any("running" in k or "num_batches" in k for k in keys)
        times = [k for k in keys if not k.startswith("extractor.")]
        assert times == [f"times.{i}" for i in range(model.n_hooks)]
    assert list(DGCNN().state_dict())[:3] == ["edge1.0.lin.weight", "edge1.0.bn.weight", "edge1.0.bn.bias"]


def test_smoothing_equals_a_dense_mass_weighted_least_squares_projection(bumpy_ops):
    """``Phi_j exp(-t Lambda_j) Phi_j^+ f`` with ``Phi_j^+`` the M-weighted least squares
    solution (``lstsq`` of ``sqrt(M) Phi_j``), not ``Phi^T M`` itself."""
    ops, _ = bumpy_ops
    model = Smoothed(_small_dnet(), n_eig=12, init_time=3e-3).double()
    with torch.no_grad():
        model.times[0].fill_(3e-3)  # in float64 (init_time went through float32)
        model.times[1].fill_(-2e-2)  # a negative raw value: the time used is |t| + 1e-8
    h = torch.randn(ops.n_vertices, 5, dtype=DT, generator=torch.Generator().manual_seed(4))
    sq = ops.mass.sqrt()[:, None]
    phi, lam = ops.evecs[:, :12], ops.evals[:12]
    coeffs = torch.linalg.lstsq(sq * phi, sq * h).solution
    for i, t in ((0, 3e-3), (1, 2e-2)):
        ref = phi @ (torch.exp(-(t + 1e-8) * lam)[:, None] * coeffs)
        torch.testing.assert_close(model.smooth(i, h, ops), ref, atol=1e-12, rtol=1e-9)


def test_deep_fmap_net_proper_fmaps_equal_the_dense_soft_maps(bumpy_ops):
    """``C12_proper = Phi2^T M2 softmax(G2 G1^T / tau) Phi1`` with ``(G1, G2) = (Phi1, Phi2 C12)``
    (adjoint) or the (unit) features, and the reverse direction, from dense matrices."""
    ops1, ops2 = bumpy_ops
    for properness, unit in (("adjoint", False), ("feature", True), ("feature", False)):
        net = DeepFmapNet(_small_dnet().double(), k=10, properness=properness, normalize_features=unit).eval()
        out = net(ops1.vertices, ops2.vertices, ops1, ops2)
        f1, f2 = net.extractor(ops1.vertices, ops1), net.extractor(ops2.vertices, ops2)
        if unit:
            f1, f2 = f1 / f1.norm(dim=1, keepdim=True), f2 / f2.norm(dim=1, keepdim=True)
        torch.testing.assert_close(out["feat1"], f1)
        p1, p2 = ops1.evecs[:, :10], ops2.evecs[:, :10]
        if properness == "adjoint":
            g1, g2, h2, h1 = p1, p2 @ out["fmap_12"], p2, p1 @ out["fmap_21"]
        else:
            g1, g2, h2, h1 = f1, f2, f2, f1
        pi21 = torch.softmax(g2 @ g1.T / 0.07, dim=1)
        pi12 = torch.softmax(h1 @ h2.T / 0.07, dim=1)
        torch.testing.assert_close(out["fmap_12_proper"], p2.T @ (ops2.mass[:, None] * (pi21 @ p1)))
        torch.testing.assert_close(out["fmap_21_proper"], p1.T @ (ops1.mass[:, None] * (pi12 @ p2)))


def test_bad_hyperparameters_raise_naming_the_argument(ico_ops):
    """Values the models used to take silently: a dropout probability outside [0, 1) (1.0
    divided by zero in training), a non-bool DiffusionNet ``dropout`` (0.3 meant 0.5), a
    negative or zero ``k_diffusion`` (-3 dropped the last 3 eigenpairs), a non-bool
    ``normalize_features``, a zero ``chunk_size`` (ignored by the dense soft map), a
    ``vertices`` override with an intrinsic input (ignored)."""
    for bad in (1.0, 1.5, -0.1, True):
        for make in (lambda: DGCNN(dropout=bad), lambda: DeltaConv(dropout=bad)):
            with pytest.raises(ValueError, match="`dropout`"):
                make()
    assert DGCNN(dropout=0).drop.p == 0.0
    with pytest.raises(TypeError, match="`dropout`"):
        DiffusionNet(dropout=0.3)
    with pytest.raises(TypeError, match="`gradient_features`"):
        DiffusionNet(gradient_features=1)
    for bad in (0, -3):
        with pytest.raises(ValueError, match="`k_diffusion`"):
            DiffusionNet(k_diffusion=bad)
    with pytest.raises(TypeError, match="`k_diffusion`"):
        DiffusionNet(k_diffusion=16.0)
    with pytest.raises(ValueError, match="`mlp_hidden`"):
        DiffusionNet(mlp_hidden=(8, 0))
    with pytest.raises(TypeError, match="`normalize_features`"):
        DeepFmapNet(_small_dnet(), properness="feature", normalize_features="no")
    with pytest.raises(ValueError, match="`chunk_size`"):
        DeepFmapNet(_small_dnet(), properness="adjoint", chunk_size=0)
    with pytest.raises(ValueError, match="`chunk_size`"):
        SoftProperFmap(chunk_size=-1)
    with pytest.raises(ValueError, match="`vertices`"):
        input_features(ico_ops, "hks", n_descr=4, vertices=ico_ops.vertices + 1)
    assert input_features(ico_ops, "xyz", vertices=ico_ops.vertices + 1).shape == (162, 3)
