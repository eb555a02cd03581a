"""geofmap_learn.evaluate: which features NN matching uses, and the core basis of an Operators."""

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from geofmap.shapes import icosphere  # noqa: E402
from geofmap.spectral import laplacian_basis  # noqa: E402
from geofmap_learn.evaluate import core_basis, descriptors  # noqa: E402
from geofmap_learn.models import DiffusionNet  # noqa: E402
from geofmap_learn.modules import DeepFmapNet  # noqa: E402
from geofmap_learn.operators import compute_operators, normalize_mesh  # noqa: E402


@pytest.mark.parametrize("properness, normalize, expect_unit", [
    ("none", True, False), ("adjoint", True, False), ("feature", True, True), ("feature", False, False)])
def test_nn_descriptors(properness, normalize, expect_unit):
    net = DeepFmapNet(DiffusionNet(3, 4, width=4, n_blocks=1), k=5, properness=properness,
                      normalize_features=normalize)
    f = torch.randn(7, 4, generator=torch.Generator().manual_seed(0)) * 3
    d = descriptors(net, f)
    if expect_unit:  # the features the feature-based soft map compared
        np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1.0, rtol=1e-6)
    else:  # raw features: the paper's min ||Pi F1 - F2||
        np.testing.assert_allclose(d, f.double().numpy())


def test_core_basis_equals_the_core():
    mesh = icosphere(2)
    ops = compute_operators(mesh, k=12, dtype=torch.float64, gradients=False)
    b = core_basis(ops, 8)
    ref = laplacian_basis(normalize_mesh(mesh)[0], 12).truncate(8)
    np.testing.assert_allclose(b.evals, ref.evals, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(b.evecs, ref.evecs, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(b.mass.diagonal(), ref.mass.diagonal(), rtol=1e-12)


@pytest.mark.parametrize("properness, normalize", [("feature", True), ("feature", False), ("none", True)])
def test_fmap_layer_soft_map_and_nn_see_the_same_features(properness, normalize):
    mesh = icosphere(2)
    ops = compute_operators(mesh, k=12, dtype=torch.float64, gradients=True)
    torch.manual_seed(0)
    net = DeepFmapNet(DiffusionNet(3, 6, width=8, n_blocks=1).double(), k=6, properness=properness,
                      normalize_features=normalize).eval()
    x = ops.vertices
    raw = net.extractor(x, ops)
    f = net.features(x, ops)
    unit = properness == "feature" and normalize
    assert net.unit_features == unit
    np.testing.assert_allclose(f.detach().numpy(), (torch.nn.functional.normalize(raw, dim=-1) if unit else raw)
                               .detach().numpy(), atol=1e-12)
    out = net(x, x, ops, ops)
    a = ops.project(f, 6)
    np.testing.assert_allclose(out["fmap_12"].detach().numpy(),
                               net.fmap_layer(a, a, ops.evals[:6], ops.evals[:6]).detach().numpy(), atol=1e-12)
    np.testing.assert_allclose(descriptors(net, f.detach()), f.detach().numpy(), atol=1e-12)
