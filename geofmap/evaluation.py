"""Evaluation of point-to-point maps by geodesic error.

Errors are geodesic distances on the mesh of shape 1 between the predicted and the true
image of each evaluated point, divided by ``sqrt(area)`` of that mesh when ``normalize``;
papers report the mean times 100.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import dijkstra

from geofmap._validation import check_choice, check_p2p
from geofmap.mesh import Mesh

__all__ = ["edge_graph", "geodesic_errors"]

_METHODS = ("dijkstra",)
#: Sources per Dijkstra batch: memory is ``batch * n`` floats.
_BATCH = 256


def edge_graph(mesh: Mesh) -> sp.csr_matrix:
    """Sparse symmetric graph of the mesh edges weighted by their Euclidean length.

    Parameters
    ----------
    mesh : Mesh

    Returns
    -------
    graph : (n, n) scipy.sparse.csr_matrix
    """
    if not isinstance(mesh, Mesh):
        raise TypeError(f"`mesh` must be a geofmap.Mesh, got {type(mesh).__name__}")
    if mesh.is_point_cloud:
        raise ValueError("`mesh` is a point cloud: geodesic distances need faces")
    f = mesh.faces
    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    e = np.unique(np.sort(e, axis=1), axis=0)
    w = np.linalg.norm(mesh.vertices[e[:, 0]] - mesh.vertices[e[:, 1]], axis=1)
    n = mesh.n_vertices
    g = sp.coo_matrix((np.concatenate([w, w]), (np.concatenate([e[:, 0], e[:, 1]]), np.concatenate([e[:, 1], e[:, 0]]))),
                      shape=(n, n))
    return g.tocsr()


def geodesic_errors(mesh: Mesh, pred, gt, *, method: str = "dijkstra", normalize: bool = True) -> np.ndarray:
    """Geodesic distance on ``mesh`` between ``pred[i]`` and ``gt[i]`` for every ``i``.

    Distances are computed from the distinct ground-truth vertices only, in batches, so
    memory is ``O(batch * n)`` and no dense ``n x n`` matrix is ever built.

    Parameters
    ----------
    mesh : Mesh
        Shape 1, on which both maps land.
    pred : (p,) int array
        Predicted vertices of shape 1 (e.g. ``p2p_21[vts2]``).
    gt : (p,) int array
        True vertices of shape 1.
    method : {'dijkstra'}, default='dijkstra'
        Shortest paths along mesh edges (an upper bound of the surface geodesic).
    normalize : bool, default=True
        Divide by ``sqrt(mesh.area)``.

    Returns
    -------
    errors : (p,) float array

    Examples
    --------
    >>> from geofmap.shapes import icosphere
    >>> m = icosphere(2)
    >>> geodesic_errors(m, [0, 1], [0, 1]).tolist()
    [0.0, 0.0]
    """
    check_choice(method, "method", _METHODS)
    graph = edge_graph(mesh)
    n = mesh.n_vertices
    pred = check_p2p(pred, n, name="pred")
    gt = check_p2p(gt, n, name="gt")
    if pred.shape != gt.shape:
        raise ValueError(f"`pred` and `gt` must have the same length, got {pred.shape[0]} and {gt.shape[0]}")
    sources, inverse = np.unique(gt, return_inverse=True)
    out = np.empty(pred.shape[0])
    order = np.argsort(inverse, kind="stable")
    bounds = np.searchsorted(inverse[order], np.arange(sources.size + 1))
    for start in range(0, sources.size, _BATCH):
        batch = sources[start:start + _BATCH]
        dist = dijkstra(graph, directed=False, indices=batch)
        for local in range(batch.size):
            rows = order[bounds[start + local]:bounds[start + local + 1]]
            out[rows] = dist[local, pred[rows]]
    if normalize:
        out /= np.sqrt(mesh.area)
    return out
