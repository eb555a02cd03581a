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
    if properness == "feature":  # the soft map compares exactly these features too
        from geofmap_learn.functional import soft_proper_fmap

        phi = ops.evecs[:, :6]
        ref = soft_proper_fmap(f, f, phi, phi, ops.mass, temperature=net.proper_layer.temperature)
        np.testing.assert_allclose(out["fmap_12_proper"].detach().numpy(), ref.detach().numpy(), atol=1e-10)


def test_evaluate_model_reads_both_maps_in_the_21_direction(tmp_path):
    """Shape ``b`` is shape ``a`` with its vertices shuffled (a permutation that is not its
    own inverse): features of the same geometry are the same up to that shuffle, so the NN
    map is exact and its error 0, in the ``p2p_21`` convention; read as ``p2p_12`` it would
    not be. Both orders of the pair."""
    from geofmap.datasets import folder
    from geofmap.io import save_mesh
    from geofmap.mesh import Mesh
    from geofmap.shapes import bumpy_shape
    from geofmap_learn.config import TrainConfig
    from geofmap_learn.evaluate import evaluate_model
    from geofmap_learn.training import ShapeStore, build_model

    mesh = bumpy_shape(2, seed=1)
    n = mesh.n_vertices
    perm = np.random.default_rng(0).permutation(n)  # vertex i of b is vertex perm[i] of a
    assert not np.array_equal(perm[perm], np.arange(n))
    inv = np.empty_like(perm)
    inv[perm] = np.arange(n)
    shuffled = Mesh(mesh.vertices[perm], inv[mesh.faces])
    (tmp_path / "s").mkdir()
    (tmp_path / "c").mkdir()
    for name, m, vts in (("a", mesh, np.arange(n)), ("b", shuffled, inv)):
        save_mesh(m, tmp_path / "s" / f"{name}.off")
        np.savetxt(tmp_path / "c" / f"{name}.vts", vts + 1, fmt="%d")
    cfg = TrainConfig(dataset="folder", root=str(tmp_path / "s"), corres_dir=str(tmp_path / "c"), split="all",
                      n_eig=32, k=10, width=16, n_blocks=1, out_channels=16)
    ds = folder(tmp_path / "s", tmp_path / "c")
    store = ShapeStore(ds, ["a", "b"], cfg, cache_dir=tmp_path / "cache")
    torch.manual_seed(0)
    model = build_model(cfg).eval()
    res = evaluate_model(model, store, [("a", "b"), ("b", "a")])
    for row in res.rows:
        assert row["nn_error"] == pytest.approx(0.0, abs=1e-9), row
        assert row["fm_error"] < 5.0, row  # the fmap of identical geometry is near a signed identity
    # the control: the same NN map read in the other direction is far off
    from geofmap import conversion
    from geofmap.evaluation import pair_errors
    from geofmap_learn.evaluate import descriptors, extract_features

    d = {s: descriptors(model, extract_features(model, store.network_input(s), store.ops[s])) for s in "ab"}
    p2p_12 = conversion.features_to_p2p(d["b"], d["a"])
    assert 100 * np.mean(pair_errors(ds, "a", "b", p2p_12)) > 10


def test_evaluate_model_symmetric_errors(tiny_dataset_root, tmp_path):
    """``symmetric=True`` adds the symmetry-aware errors: equal to the plain ones when the
    flipped ground truth is the ground truth itself, never above them otherwise, and a
    dataset without ``.sym.vts`` is refused."""
    import shutil

    from geofmap.datasets import folder
    from geofmap_learn.config import TrainConfig
    from geofmap_learn.evaluate import SYMMETRIC_COLUMNS, evaluate_model
    from geofmap_learn.training import ShapeStore, build_model

    shutil.copytree(tiny_dataset_root / "shapes", tmp_path / "s")
    shutil.copytree(tiny_dataset_root / "corres", tmp_path / "c")
    cfg = TrainConfig(dataset="folder", root=str(tmp_path / "s"), corres_dir=str(tmp_path / "c"), split="all",
                      n_eig=32, k=10, width=16, n_blocks=1, out_channels=16)
    torch.manual_seed(0)
    model = build_model(cfg).eval()
    pairs = [("a", "b"), ("c", "a")]
    ds = folder(tmp_path / "s", tmp_path / "c")
    store = ShapeStore(ds, ["a", "b", "c"], cfg, cache_dir=tmp_path / "cache")
    with pytest.raises(ValueError, match=r"no symmetric ground truth \(.sym.vts\) for 'a'"):
        evaluate_model(model, store, pairs, symmetric=True)
    plain = evaluate_model(model, store, pairs)
    assert not set(SYMMETRIC_COLUMNS) & set(plain.rows[0]) and not set(SYMMETRIC_COLUMNS) & set(plain.mean())
    for name in "abc":  # a "flip" that is the identity
        shutil.copy(tmp_path / "c" / f"{name}.vts", tmp_path / "c" / f"{name}.sym.vts")
    ds = folder(tmp_path / "s", tmp_path / "c")
    same = evaluate_model(model, ShapeStore(ds, ["a", "b", "c"], cfg, cache_dir=tmp_path / "cache"), pairs,
                          symmetric=True)
    for r, p in zip(same.rows, plain.rows):
        assert r["fm_error_sym"] == pytest.approx(p["fm_error"]) and r["nn_error_sym"] == pytest.approx(p["nn_error"])
    rng = np.random.default_rng(0)
    for name in "abc":  # any other flip: the point-wise minimum is at most the plain error
        vts = np.loadtxt(tmp_path / "c" / f"{name}.vts", dtype=int)
        np.savetxt(tmp_path / "c" / f"{name}.sym.vts", rng.permutation(vts), fmt="%d")
    ds = folder(tmp_path / "s", tmp_path / "c")
    other = evaluate_model(model, ShapeStore(ds, ["a", "b", "c"], cfg, cache_dir=tmp_path / "cache"), pairs,
                           symmetric=True)
    for r, p in zip(other.rows, plain.rows):
        assert r["fm_error_sym"] <= p["fm_error"] + 1e-9 and r["nn_error_sym"] <= p["nn_error"] + 1e-9
    assert sum(r["fm_error_sym"] < p["fm_error"] - 1e-6 for r, p in zip(other.rows, plain.rows)) >= 1
    assert other.mean()["fm_error_sym"] == pytest.approx(np.mean([r["fm_error_sym"] for r in other.rows]))
    # against the core's per-map reference (one pair_errors call per map and truth)
    from geofmap import conversion
    from geofmap.evaluation import pair_errors
    from geofmap_learn.evaluate import descriptors, extract_features
    from geofmap_learn.operators import core_basis

    st = ShapeStore(ds, ["a", "b", "c"], cfg, cache_dir=tmp_path / "cache")
    for (n1, n2), r in zip(pairs, other.rows):
        f = {n: extract_features(model, st.network_input(n), st.ops[n]) for n in (n1, n2)}
        with torch.no_grad():
            c12 = model.fmap_12(f[n1], f[n2], st.ops[n1], st.ops[n2]).double().numpy()
        maps = {"fm": conversion.fmap_to_p2p(c12, core_basis(st.ops[n1], model.k), core_basis(st.ops[n2], model.k)),
                "nn": conversion.features_to_p2p(descriptors(model, f[n1]), descriptors(model, f[n2]))}
        for key, p2p in maps.items():
            assert r[f"{key}_error"] == pytest.approx(100 * np.mean(pair_errors(ds, n1, n2, p2p)), rel=1e-12)
            assert r[f"{key}_error_sym"] == pytest.approx(
                100 * np.mean(pair_errors(ds, n1, n2, p2p, symmetric=True)), rel=1e-12)


def test_evaluate_model_reads_pairs_from_an_iterator(tiny_dataset_root, tmp_path):
    """``pairs`` is read twice (the store check, then the loop): an iterator used to be used
    up by the check, leaving no rows and no error. Reference: the same pairs as a list."""
    from geofmap.datasets import folder
    from geofmap_learn.config import TrainConfig
    from geofmap_learn.evaluate import evaluate_model
    from geofmap_learn.training import ShapeStore, build_model

    root = tiny_dataset_root
    cfg = TrainConfig(dataset="folder", root=str(root / "shapes"), corres_dir=str(root / "corres"), split="all",
                      n_eig=32, k=10, width=16, n_blocks=1, out_channels=16)
    torch.manual_seed(0)
    model = build_model(cfg).eval()
    store = ShapeStore(folder(root / "shapes", root / "corres"), ["a", "b", "c"], cfg, cache_dir=tmp_path / "cache")
    pairs = [("a", "b"), ("c", "a")]
    ref = evaluate_model(model, store, pairs)
    res = evaluate_model(model, store, iter(pairs))
    assert len(res.rows) == len(ref.rows) == 2
    for r, p in zip(res.rows, ref.rows):
        assert {c: v for c, v in r.items() if c != "seconds"} == {c: v for c, v in p.items() if c != "seconds"}
    assert res.curves == ref.curves


def test_evaluating_sets_eval_no_grad_and_restores_each_submodule_mode():
    from geofmap_learn.evaluate import evaluating

    model = torch.nn.Sequential(torch.nn.Linear(3, 4), torch.nn.Dropout(0.5), torch.nn.BatchNorm1d(4))
    model.train()
    model[2].eval()  # a frozen BatchNorm inside a training model must stay frozen
    x = torch.randn(8, 3)
    with evaluating(model) as m:
        assert m is model
        assert not any(mod.training for mod in model.modules())
        y = model(x)
        assert not y.requires_grad
        assert torch.equal(model(x), y)  # dropout off: deterministic
    assert [mod.training for mod in model.modules()] == [True, True, True, False]
    assert model(x).requires_grad


def test_evaluating_restores_the_mode_when_the_block_raises():
    from geofmap_learn.evaluate import evaluating

    model = torch.nn.Sequential(torch.nn.Linear(3, 4), torch.nn.Dropout(0.5))
    model.train()
    with pytest.raises(RuntimeError, match="boom"):
        with evaluating(model):
            raise RuntimeError("boom")
    assert all(mod.training for mod in model.modules())
    assert torch.is_grad_enabled()


def test_evaluating_rejects_a_non_module():
    from geofmap_learn.evaluate import evaluating

    with pytest.raises(TypeError, match="`model` must be a torch.nn.Module"):
        with evaluating(object()):
            pass
