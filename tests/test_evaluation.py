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
