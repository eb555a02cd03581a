import heapq

import numpy as np
import pytest

from geofmap import Mesh
from geofmap.evaluation import edge_graph, geodesic_errors
from geofmap.shapes import icosphere


def _heap_dijkstra(mesh, source):
    """Independent reference: textbook Dijkstra with a heap over the mesh edges."""
    adj = {i: set() for i in range(mesh.n_vertices)}
    for a, b, c in mesh.faces:
        for u, v in ((a, b), (b, c), (c, a)):
            adj[u].add(v)
            adj[v].add(u)
    dist = np.full(mesh.n_vertices, np.inf)
    dist[source] = 0.0
    heap = [(0.0, source)]
    while heap:
        d, u = heapq.heappop(heap)
        if d > dist[u]:
            continue
        for v in adj[u]:
            nd = d + np.linalg.norm(mesh.vertices[u] - mesh.vertices[v])
            if nd < dist[v]:
                dist[v] = nd
                heapq.heappush(heap, (nd, v))
    return dist


def test_against_heap_dijkstra(rng):
    m = icosphere(2)
    gt = rng.integers(0, m.n_vertices, 60)
    pred = rng.integers(0, m.n_vertices, 60)
    got = geodesic_errors(m, pred, gt, normalize=False)
    ref = np.array([_heap_dijkstra(m, g)[p] for g, p in zip(gt, pred)])
    np.testing.assert_allclose(got, ref, rtol=1e-12)
    np.testing.assert_allclose(geodesic_errors(m, pred, gt), ref / np.sqrt(m.area), rtol=1e-12)


def test_sphere_distances_approach_great_circles():
    m = icosphere(4)
    v = m.vertices
    gt = np.zeros(20, dtype=int)
    pred = np.arange(100, 2000, 95)
    arc = np.arccos(np.clip(v[pred] @ v[0], -1, 1))
    got = geodesic_errors(m, pred, gt, normalize=False)
    # edge paths overestimate the surface geodesic, by under 15% on this mesh
    assert np.all(got >= arc - 1e-12) and np.all(got <= 1.2 * arc)


def test_zero_for_identity_and_symmetry(rng):
    m = icosphere(2)
    idx = rng.integers(0, m.n_vertices, 30)
    np.testing.assert_array_equal(geodesic_errors(m, idx, idx), 0.0)
    a, b = rng.integers(0, m.n_vertices, (2, 30))
    np.testing.assert_allclose(geodesic_errors(m, a, b), geodesic_errors(m, b, a), rtol=1e-12)


def test_edge_graph_is_symmetric():
    m = icosphere(1)
    g = edge_graph(m)
    assert abs(g - g.T).max() == 0
    assert g.nnz == 2 * (3 * m.n_faces // 2)  # a closed mesh: every edge in two faces


def test_bad_input():
    m = icosphere(1)
    with pytest.raises(ValueError, match="same length"):
        geodesic_errors(m, [0, 1], [0])
    with pytest.raises(ValueError, match=r"pred.*\[0, 42\)"):
        geodesic_errors(m, [0, 42], [0, 1])
    with pytest.raises(ValueError, match="gt.*index"):
        geodesic_errors(m, [0, 1], [0, -1])
    with pytest.raises(ValueError, match="method"):
        geodesic_errors(m, [0], [0], method="exact-ish")
    with pytest.raises(ValueError, match="point cloud"):
        geodesic_errors(Mesh(m.vertices), [0], [0])


def test_exact_and_heat_methods_bound_dijkstra(rng):
    pytest.importorskip("igl")
    pytest.importorskip("potpourri3d")
    m = icosphere(3)
    gt = rng.integers(0, m.n_vertices, 25)
    pred = rng.integers(0, m.n_vertices, 25)
    d = geodesic_errors(m, pred, gt, normalize=False)
    e = geodesic_errors(m, pred, gt, method="exact", normalize=False)
    h = geodesic_errors(m, pred, gt, method="heat", normalize=False)
    arc = np.arccos(np.clip(np.sum(m.vertices[pred] * m.vertices[gt], axis=1), -1, 1))
    # exact polyhedral geodesics lie between the chord and the edge-path length, near the arc
    assert np.all(e <= d + 1e-9)
    np.testing.assert_allclose(e, arc, rtol=0.02, atol=1e-9)
    np.testing.assert_allclose(h, arc, rtol=0.1, atol=0.05)  # the heat method is approximate


@pytest.mark.parametrize("method", ["dijkstra", "exact", "heat"])
def test_stacked_predictions_equal_one_call_each(rng, method):
    """(m, p) predictions share one distance computation and equal m separate calls, with
    repeated truth vertices and targets beyond Dijkstra's first search radius."""
    if method == "exact":
        pytest.importorskip("igl")
    if method == "heat":
        pytest.importorskip("potpourri3d")
    m = icosphere(2)
    gt = rng.integers(0, m.n_vertices, 60)
    gt[:10] = gt[10:20]  # repeated sources
    preds = rng.integers(0, m.n_vertices, (3, 60))
    preds[1, :5] = gt[:5]  # exact hits: zero whatever the method's round-off
    got = geodesic_errors(m, preds, gt, method=method)
    assert got.shape == (3, 60)
    for j in range(3):
        np.testing.assert_allclose(got[j], geodesic_errors(m, preds[j], gt, method=method), rtol=1e-12, atol=0)
    assert np.all(got[1, :5] == 0.0)
    # a list of lists is a stack too; a stack of one is not squeezed
    np.testing.assert_allclose(geodesic_errors(m, preds.tolist(), gt, method=method), got, rtol=1e-12)
    assert geodesic_errors(m, preds[:1], gt, method=method).shape == (1, 60)


def test_stacked_predictions_bad_input():
    m = icosphere(1)
    with pytest.raises(ValueError, match="same length"):
        geodesic_errors(m, [[0, 1], [1, 0]], [0])
    with pytest.raises(ValueError, match=r"pred\[1\].*\[0, 42\)"):
        geodesic_errors(m, [[0, 1], [0, 42]], [0, 1])
    with pytest.raises(ValueError, match="`pred` must be 1-D or 2-D"):
        geodesic_errors(m, np.zeros((2, 2, 2), dtype=int), [0, 1])
    with pytest.raises(ValueError, match="`pred` must be 1-D or 2-D"):
        geodesic_errors(m, 3, [0, 1])
    with pytest.raises(ValueError, match="`pred` must hold at least one map"):
        geodesic_errors(m, np.zeros((0, 2), dtype=int), [0, 1])
    with pytest.raises(TypeError, match="pred"):
        geodesic_errors(m, [[0.5, 1.0]], [0, 1])


def test_symmetric_errors_take_the_minimum(rng):
    from geofmap.evaluation import symmetric_geodesic_errors

    m = icosphere(2)
    pred, gt, sym = rng.integers(0, m.n_vertices, (3, 40))
    got = symmetric_geodesic_errors(m, pred, gt, sym)
    np.testing.assert_allclose(got, np.minimum(geodesic_errors(m, pred, gt), geodesic_errors(m, pred, sym)))
    np.testing.assert_array_equal(symmetric_geodesic_errors(m, sym, gt, sym), 0.0)
    stacked = symmetric_geodesic_errors(m, np.stack([pred, sym]), gt, sym)
    np.testing.assert_allclose(stacked[0], got, rtol=1e-12)
    np.testing.assert_array_equal(stacked[1], 0.0)


@pytest.mark.parametrize("batch", [7, 256])
@pytest.mark.parametrize("normalize", [True, False])
def test_symmetric_errors_capped_search_equals_full(rng, normalize, batch, monkeypatch):
    """The flipped search stops at the plain error (Dijkstra): the same values as two full
    computations, for maps near the truth (most searches stop early), random maps, exact
    hits and maps that land on the flipped truth; precomputed plain errors give the same."""
    from scipy.sparse.csgraph import dijkstra

    import geofmap.evaluation as ev
    from geofmap.evaluation import edge_graph, symmetric_geodesic_errors

    monkeypatch.setattr(ev, "_BATCH", batch)  # 7: many batches, each with its own cap
    m = icosphere(3)
    n = m.n_vertices
    gt = rng.integers(0, n, 300)
    sym = rng.integers(0, n, 300)
    graph = edge_graph(m)
    near = np.array([graph[g].indices[0] for g in gt])  # a neighbour of each true vertex
    preds = np.stack([near, rng.integers(0, n, 300), gt, sym])
    full = dijkstra(graph, directed=False)
    ref = np.minimum(full[preds, gt[None]], full[preds, sym[None]]) / (np.sqrt(m.area) if normalize else 1.0)
    got = symmetric_geodesic_errors(m, preds, gt, sym, normalize=normalize)
    np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-15)
    plain = geodesic_errors(m, preds, gt, normalize=normalize)
    np.testing.assert_allclose(symmetric_geodesic_errors(m, preds, gt, sym, normalize=normalize, errors=plain),
                               ref, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(symmetric_geodesic_errors(m, preds[1], gt, sym, normalize=normalize,
                                                         errors=plain[1]), ref[1], rtol=1e-12, atol=1e-15)
    assert np.all(np.isfinite(got))
    # a near map alone: its searches stop after about one edge (the capped pass leaves most
    # flipped distances unknown), and the minimum is still exact
    from geofmap.evaluation import _stacked_distances

    scale = np.sqrt(m.area) if normalize else 1.0
    capped = _stacked_distances(m, "dijkstra", preds[:1], sym, caps=plain[:1] * scale)
    assert np.mean(np.isinf(capped)) > 0.5
    np.testing.assert_allclose(symmetric_geodesic_errors(m, preds[0], gt, sym, normalize=normalize), ref[0],
                               rtol=1e-12, atol=1e-15)


def test_symmetric_errors_at_the_cap_and_with_given_errors_bit_for_bit(rng):
    """Given errors equal to the flipped distances (a tie at every cap) or just above them:
    the result is exactly ``min(errors, flipped)``, the given values where they win; +inf
    plain errors (another component) are allowed."""
    from scipy.sparse.csgraph import dijkstra

    from geofmap.evaluation import edge_graph, symmetric_geodesic_errors

    m = icosphere(2)
    n = m.n_vertices
    pred, gt, sym = rng.integers(0, n, (3, 200))
    full = dijkstra(edge_graph(m), directed=False)
    flipped = full[pred, sym] / np.sqrt(m.area)
    flipped[pred == sym] = 0.0
    for given in (flipped.copy(), flipped * (1 + 1e-6), flipped * (1 - 1e-6), np.full(200, np.inf)):
        got = symmetric_geodesic_errors(m, pred, gt, sym, errors=given)
        want = np.where(flipped < given, flipped, given)
        np.testing.assert_allclose(got, want, rtol=1e-14, atol=0)
    # given values below the flipped distances come back bit for bit
    below = flipped * (1 - 1e-6)
    np.testing.assert_array_equal(symmetric_geodesic_errors(m, pred, gt, sym, errors=below), below)


def test_symmetric_errors_bad_input():
    from geofmap.evaluation import symmetric_geodesic_errors

    m = icosphere(1)
    with pytest.raises(ValueError, match="gt_sym.*same length"):
        symmetric_geodesic_errors(m, [0, 1], [0, 1], [0])
    with pytest.raises(ValueError, match=r"gt_sym.*\[0, 42\)"):
        symmetric_geodesic_errors(m, [0, 1], [0, 1], [0, 42])
    with pytest.raises(ValueError, match=r"`errors` must have the shape of `pred`, \(2,\)"):
        symmetric_geodesic_errors(m, [0, 1], [0, 1], [1, 0], errors=[0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="`errors` must be non-negative"):
        symmetric_geodesic_errors(m, [0, 1], [0, 1], [1, 0], errors=[0.0, -1.0])
    with pytest.raises(ValueError, match="`errors` must be non-negative.*NaN"):
        symmetric_geodesic_errors(m, [0, 1], [0, 1], [1, 0], errors=[0.0, np.nan])
    with pytest.raises(TypeError, match="`errors` must be float"):
        symmetric_geodesic_errors(m, [0, 1], [0, 1], [1, 0], errors=[True, False])
    with pytest.raises(ValueError, match="`pred` must hold at least one map"):
        symmetric_geodesic_errors(m, np.zeros((0, 2), dtype=int), [0, 1], [1, 0])
    with pytest.raises(ValueError, match="method"):
        symmetric_geodesic_errors(m, [0, 1], [0, 1], [1, 0], method="fast")


def test_error_curve_and_auc():
    from geofmap.evaluation import auc, error_curve

    errors = np.array([0.0, 0.1, 0.1, 0.3])
    t, frac = error_curve(errors, [0.0, 0.05, 0.1, 0.2, 0.4])
    np.testing.assert_allclose(frac, [0.25, 0.25, 0.75, 0.75, 1.0])
    assert auc(np.zeros(10)) == pytest.approx(1.0)
    assert auc(np.full(10, 1.0)) == 0.0
    # a uniform error in [0, 0.25] covers half of the unit square
    assert auc(np.linspace(0, 0.25, 100001)) == pytest.approx(0.5, abs=1e-4)
    with pytest.raises(ValueError, match="thresholds.*ascending"):
        error_curve(errors, [0.2, 0.1])
    with pytest.raises(ValueError, match="errors.*empty"):
        auc(np.array([]))


@pytest.fixture(scope="module")
def copy_dataset(tmp_path_factory):
    from geofmap import datasets, io
    from geofmap.shapes import demo_pair

    root = tmp_path_factory.mktemp("copies")
    (root / "shapes").mkdir()
    m1, m2, gt = demo_pair(3, bend=0.0, seed=4)
    io.save_mesh(m1, root / "shapes" / "a.off")
    io.save_mesh(m2, root / "shapes" / "b.off")
    (root / "corres").mkdir()
    tmpl = np.arange(m1.n_vertices)
    np.savetxt(root / "corres" / "a.vts", tmpl + 1, fmt="%d")
    np.savetxt(root / "corres" / "b.vts", np.argsort(gt) + 1, fmt="%d")
    return datasets.folder(root / "shapes", root / "corres")


def test_evaluate_pairs_on_exact_copies(copy_dataset, tmp_path):
    from geofmap.evaluation import evaluate_pairs
    from geofmap.pipeline import get_pipeline

    pairs = copy_dataset.pairs("test", "ordered")
    pipe = get_pipeline("wks-zoomout", k_final=60, orient_weight=0.0)
    res = evaluate_pairs(copy_dataset, pairs, pipe, cache_dir=tmp_path)
    assert res.summary["n_pairs"] == 2
    assert res.summary["mean_x100"] < 0.5 and res.summary["auc"] > 0.99  # an exact copy
    assert res.curve.shape[1] == 2 and res.curve[-1, 1] == 1.0
    again = evaluate_pairs(copy_dataset, pairs, pipe, cache_dir=tmp_path, n_jobs=2)
    # cached operators and parallel pairs give identical numbers
    assert [r["mean_x100"] for r in again.records] == [r["mean_x100"] for r in res.records]
    csv = res.to_csv()
    assert csv.splitlines()[0] == "name1,name2,mean_x100,median_x100,auc,time_s" and len(csv.splitlines()) == 3
    assert "mean geodesic error x100" in res.table()
    # the summary records the configured pipeline's settings, not only its class name
    import dataclasses
    import json

    conf = res.summary["pipeline_config"]
    assert res.summary["pipeline"] == "WKSPipeline" and conf["k_final"] == 60 and conf["orient_weight"] == 0.0
    assert set(conf) == {f.name for f in dataclasses.fields(pipe)}
    assert json.loads(json.dumps(res.summary))["pipeline_config"] == conf


def test_evaluate_pairs_bad_input(copy_dataset):
    from geofmap.evaluation import evaluate_pairs

    with pytest.raises(ValueError, match="needs `features1`"):
        evaluate_pairs(copy_dataset, [("a", "b")], "features-nn")
    with pytest.raises(ValueError, match="unknown shape 'z'"):
        evaluate_pairs(copy_dataset, [("a", "z")], "wks-fmap")
    with pytest.raises(ValueError, match="`pipeline` must be one of"):
        evaluate_pairs(copy_dataset, [("a", "b")], "magic")
    with pytest.raises(ValueError, match="`pairs` is empty"):
        evaluate_pairs(copy_dataset, [], "wks-fmap")


def test_empty_points_raise():
    from geofmap.evaluation import symmetric_geodesic_errors

    m = icosphere(1)
    with pytest.raises(ValueError, match="`gt` must not be empty"):
        geodesic_errors(m, [], [])
    with pytest.raises(ValueError, match="`gt` must not be empty"):
        geodesic_errors(m, np.zeros((2, 0), dtype=int), [])
    with pytest.raises(ValueError, match="`gt` must not be empty"):
        symmetric_geodesic_errors(m, [], [], [])


def test_plane_distances_are_euclidean():
    """On a flat grid, edge paths along the grid and its diagonals are exact, and the exact
    polyhedral geodesic is the straight-line distance."""
    xs, ys = np.meshgrid(np.linspace(0, 1, 11), np.linspace(0, 1, 11))
    v = np.c_[xs.ravel(), ys.ravel(), np.zeros(121)]
    f = [[a, a + 1, a + 12] for a in (i * 11 + j for i in range(10) for j in range(10))]
    f += [[a, a + 12, a + 11] for a in (i * 11 + j for i in range(10) for j in range(10))]
    m = Mesh(v, np.array(f))
    pred, gt = [120, 5, 60], [0, 60, 5]
    np.testing.assert_allclose(geodesic_errors(m, pred, gt), [np.sqrt(2), 0.5, 0.5], rtol=1e-12)  # area 1
    pytest.importorskip("igl")
    np.testing.assert_allclose(geodesic_errors(m, [117], [3], method="exact"), [np.hypot(0.4, 1.0)], rtol=1e-9)


def test_error_curve_brute_force_and_bad_input(rng):
    from geofmap.evaluation import DEFAULT_THRESHOLDS, auc, error_curve

    err = rng.random(500) * 0.3
    err[:40] = DEFAULT_THRESHOLDS[rng.integers(0, 251, 40)]  # ties with thresholds count as at or below
    t, frac = error_curve(err)
    ref = np.array([np.mean(err <= x) for x in t])
    np.testing.assert_array_equal(frac, ref)
    area = sum((ref[i] + ref[i + 1]) / 2 * (t[i + 1] - t[i]) for i in range(t.size - 1)) / (t[-1] - t[0])
    assert auc(err) == pytest.approx(area, abs=1e-14)
    # the returned thresholds are the caller's to change: the default stays as it was
    t *= 2
    np.testing.assert_array_equal(DEFAULT_THRESHOLDS, np.linspace(0.0, 0.25, 251))
    with pytest.raises(ValueError, match="`errors` must be non-negative"):
        error_curve([0.1, -0.2])
    with pytest.raises(ValueError, match="`errors` must be non-negative.*NaN"):
        error_curve([0.1, np.nan])
    with pytest.raises(ValueError, match="`thresholds` must be non-negative"):
        error_curve([0.1], [-0.1, 0.2])
    # +inf (another component of the mesh) is above every threshold
    np.testing.assert_array_equal(error_curve([0.0, np.inf], [0.0, 1.0])[1], [0.5, 0.5])


def test_errors_on_shape_1_direction(copy_dataset):
    """``pair_errors`` compares ``p2p_21[vts2]`` with ``vts1`` on shape 1."""
    from geofmap.evaluation import pair_errors

    vts1, vts2 = copy_dataset.ground_truth("a", "b")
    m1 = copy_dataset.mesh("a")
    p2p = np.empty(copy_dataset.mesh("b").n_vertices, dtype=int)
    p2p[vts2] = vts1
    np.testing.assert_array_equal(pair_errors(copy_dataset, "a", "b", p2p), 0.0)
    shifted = np.roll(p2p, 1)
    np.testing.assert_allclose(pair_errors(copy_dataset, "a", "b", shifted), geodesic_errors(m1, shifted[vts2], vts1))


def test_evaluate_pairs_checks_before_running(copy_dataset, monkeypatch):
    import geofmap.evaluation as ev

    def boom(*a, **k):
        raise AssertionError("a pair ran")

    monkeypatch.setattr(ev, "_run_pair", boom)
    with pytest.raises(ValueError, match="`thresholds` must be non-negative"):
        ev.evaluate_pairs(copy_dataset, [("a", "b")], "wks-fmap", thresholds=[-0.1, 0.1])
    with pytest.raises(ValueError, match="`thresholds` must hold at least two"):
        ev.evaluate_pairs(copy_dataset, [("a", "b")], "wks-fmap", thresholds=[0.2, 0.1])
    with pytest.raises(ValueError, match=r"`pairs` must hold \(name1, name2\) pairs"):
        ev.evaluate_pairs(copy_dataset, [("a", "b", "a")], "wks-fmap")
    with pytest.raises(TypeError, match="`pairs` must be a list"):
        ev.evaluate_pairs(copy_dataset, "ab", "wks-fmap")


def test_csv_quotes_names():
    import csv
    import io

    from geofmap.evaluation import EvaluationResult

    rec = {"name1": "a,1", "name2": 'b"2', "mean_x100": 1.0, "median_x100": 2.0, "auc": 0.5, "time_s": 0.1}
    rows = list(csv.reader(io.StringIO(EvaluationResult([rec], {}, np.zeros((2, 2))).to_csv())))
    assert rows[1] == ["a,1", 'b"2', "1.000000", "2.000000", "0.500000", "0.100000"]


def test_normalize_must_be_a_bool():
    """``normalize="no"`` is truthy and normalised; a non-bool is refused by name."""
    from geofmap.evaluation import geodesic_errors, symmetric_geodesic_errors
    from geofmap.shapes import icosphere

    m = icosphere(1)
    for bad in ("no", 0, None):
        with pytest.raises(TypeError, match="`normalize` must be a bool"):
            geodesic_errors(m, [0, 1], [0, 1], normalize=bad)
        with pytest.raises(TypeError, match="`normalize` must be a bool"):
            symmetric_geodesic_errors(m, [0, 1], [0, 1], [1, 0], normalize=bad)
    assert geodesic_errors(m, [0, 1], [0, 1], normalize=False).tolist() == [0.0, 0.0]
