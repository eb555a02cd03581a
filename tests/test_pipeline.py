"""Tests of :mod:`geofmap.pipeline`: the WKS pipeline's unit-area bases, its invariance to
the shapes' scale, and its accuracy on a FAUST_r pair (skipped without the data)."""

from __future__ import annotations

import numpy as np
import pytest

from geofmap import Mesh, datasets, evaluation
from geofmap.pipeline import WKSPipeline, get_pipeline, unit_area
from geofmap.shapes import bumpy_shape, demo_pair
from geofmap.spectral import laplacian_basis
from tests.conftest import data_path


def _scaled(mesh, r):
    return Mesh(mesh.vertices * r, mesh.faces)


def test_unit_area_equals_the_basis_of_the_scaled_mesh():
    mesh = bumpy_shape(3)
    basis = laplacian_basis(mesh, 12)
    unit = unit_area(basis)
    ref = laplacian_basis(_scaled(mesh, 1.0 / np.sqrt(mesh.area)), 12)
    np.testing.assert_allclose(unit.mass.sum(), 1.0, rtol=1e-12)
    np.testing.assert_allclose(unit.evals, ref.evals, rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(unit.evecs, ref.evecs, atol=1e-7)
    np.testing.assert_allclose(unit.mass.toarray(), ref.mass.toarray(), rtol=1e-12, atol=0)


@pytest.fixture(scope="module")
def bent_pair():
    mesh1, mesh2, gt = demo_pair(3, bend=0.2, seed=1)
    return mesh1, mesh2, gt


@pytest.mark.parametrize("k_final", [None, 40])
def test_wks_pipeline_does_not_depend_on_the_shapes_scale(bent_pair, k_final):
    """Shape 2 scaled by 1.5 gives the same point-to-point maps, and fmaps scaled by
    sqrt(area ratio) = 1.5 (they are expressed in the given bases). Without unit-area bases
    the fitted map changes (the eigenvalues, the operators and the constant coefficient
    scale with the area)."""
    mesh1, mesh2, _ = bent_pair
    pipe = WKSPipeline(k=20, k_final=k_final, k_descr=60)
    big2 = _scaled(mesh2, 1.5)
    b1, b2, bb2 = (laplacian_basis(m, pipe.basis_size) for m in (mesh1, mesh2, big2))
    r = pipe.run(mesh1, mesh2, b1, b2)
    rb = pipe.run(mesh1, big2, b1, bb2)
    np.testing.assert_array_equal(rb.p2p_21_init, r.p2p_21_init)
    np.testing.assert_array_equal(rb.p2p_21, r.p2p_21)
    np.testing.assert_allclose(rb.fmap_12_init, 1.5 * r.fmap_12_init, atol=1e-7)
    np.testing.assert_allclose(rb.fmap_12, 1.5 * r.fmap_12, atol=1e-7)
    raw = WKSPipeline(k=20, k_final=k_final, k_descr=60, unit_area=False)
    c, cb = raw.run(mesh1, mesh2, b1, b2).fmap_12_init, raw.run(mesh1, big2, b1, bb2).fmap_12_init
    assert np.abs(cb - 1.5 * c).max() > 1e-3


def test_wks_pipeline_fmap_is_in_the_given_bases(bent_pair):
    mesh1, mesh2, _ = bent_pair
    pipe = WKSPipeline(k=20, k_descr=60)
    b1, b2 = laplacian_basis(mesh1, 60), laplacian_basis(mesh2, 60)
    r = pipe.run(mesh1, mesh2, b1, b2)
    # fix_constant: the constant function of shape 1 goes to the constant function of shape 2
    np.testing.assert_allclose(r.fmap_12_init[0, 0], np.sqrt(mesh2.area / mesh1.area), rtol=1e-10)
    np.testing.assert_allclose(r.fmap_12_init[1:, 0], 0.0, atol=1e-15)
    assert r.fmap_12_init.shape == (20, 20)


def test_wks_pipeline_basis_size_and_bad_input(bent_pair):
    mesh1, mesh2, _ = bent_pair
    assert WKSPipeline(k=30).basis_size == 128
    assert WKSPipeline(k=30, k_descr=None, k_final=100).basis_size == 100
    assert get_pipeline("wks-zoomout").basis_size == 128
    b1, b2 = laplacian_basis(mesh1, 40), laplacian_basis(mesh2, 40)
    with pytest.raises(ValueError, match="holds 40 eigenpairs but the pipeline needs 128"):
        WKSPipeline(k=30).run(mesh1, mesh2, b1, b2)
    with pytest.raises(ValueError, match="p2p_method"):
        WKSPipeline(k=20, k_descr=40, p2p_method="nearest").run(mesh1, mesh2, b1, b2)


def test_wks_pipeline_on_a_faust_r_pair_matches_pyfm_accuracy():
    """tr_reg_080 -> tr_reg_095 (areas 0.669 and 0.648): mean geodesic error x100 of the
    fitted map 5.84 and after ZoomOut 1.49 (pyFM's README pipeline: 5.82 and 1.51); the
    previous defaults (WKS from 30 eigenpairs, no descriptor commutativity, Laplacian
    weight 30, adjoint conversion, raw bases) gave 38.7 and 16.8, the left-right flip."""
    ds = datasets.faust_r(data_path("FAUST_r"))
    a, b = "tr_reg_080", "tr_reg_095"
    pipe = WKSPipeline(k=30, k_final=100)
    m1, m2 = ds.mesh(a), ds.mesh(b)
    b1, b2 = laplacian_basis(m1, pipe.basis_size), laplacian_basis(m2, pipe.basis_size)
    res = pipe.run(m1, m2, b1, b2)
    assert 100 * evaluation.pair_errors(ds, a, b, res.p2p_21_init).mean() < 8.0
    assert 100 * evaluation.pair_errors(ds, a, b, res.p2p_21).mean() < 2.5


def test_feature_pipeline_refuses_features_of_the_wrong_shape(bent_pair):
    """Features must have one row per vertex of their mesh: swapped features (shape 2's for
    shape 1) were matched silently into a map of the wrong length."""
    from geofmap.pipeline import FeaturePipeline
    from geofmap.shapes import icosphere

    mesh1 = bent_pair[0]
    mesh3 = icosphere(1)
    rng = np.random.default_rng(0)
    f1, f3 = rng.normal(size=(mesh1.n_vertices, 4)), rng.normal(size=(mesh3.n_vertices, 4))
    assert FeaturePipeline().run(mesh1, mesh3, None, None, f1, f3).p2p_21.shape == (mesh3.n_vertices,)
    for mode in ("nn", "fmap"):
        with pytest.raises(ValueError, match=f"`features1` must have {mesh1.n_vertices} rows"):
            FeaturePipeline(mode=mode, k=10).run(mesh1, mesh3, None, None, f3, f1)


def test_wks_pipeline_refuses_a_zoomout_target_below_k(bent_pair):
    """``k_final < k`` (or not a positive integer) used to skip ZoomOut silently; ``k_final == k``
    skips it, as in :func:`geofmap.pipeline.match`."""
    mesh1, mesh2, _ = bent_pair
    b1, b2 = laplacian_basis(mesh1, 40), laplacian_basis(mesh2, 40)
    for bad in (20, 0, -5):
        with pytest.raises(ValueError, match="`k_final` must be >= 30"):
            WKSPipeline(k=30, k_final=bad, k_descr=40).run(mesh1, mesh2, b1, b2)
    with pytest.raises(TypeError, match="`k_final` must be an integer"):
        WKSPipeline(k=30, k_final=40.0, k_descr=40).run(mesh1, mesh2, b1, b2)
    r = WKSPipeline(k=30, k_final=30, k_descr=40).run(mesh1, mesh2, b1, b2)
    assert "zoomout" not in r.timings and r.fmap_12.shape == (30, 30)
