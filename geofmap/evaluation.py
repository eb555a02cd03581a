"""Evaluation of point-to-point maps by geodesic error.

Errors are geodesic distances on the mesh of shape 1 between the predicted and the true
image of each evaluated point, divided by ``sqrt(area)`` of that mesh when ``normalize``;
papers report the mean times 100.
"""

from __future__ import annotations

import dataclasses
import json
import time
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import dijkstra

from geofmap._validation import check_array, check_choice, check_p2p, check_positive_int
from geofmap.mesh import Mesh

__all__ = [
    "edge_graph",
    "geodesic_errors",
    "symmetric_geodesic_errors",
    "error_curve",
    "auc",
    "pair_errors",
    "evaluate_pairs",
    "EvaluationResult",
    "DEFAULT_THRESHOLDS",
]

_METHODS = ("dijkstra", "exact", "heat")
#: Thresholds of the cumulative error curve, in units of sqrt(area) (0 to 0.25, 251 points).
DEFAULT_THRESHOLDS = np.linspace(0.0, 0.25, 251)
#: Sources per Dijkstra batch: memory is ``batch * n`` floats.
_BATCH = 256
#: Radius of the first, bounded Dijkstra pass, in units of sqrt(area).
_FIRST_RADIUS = 0.08


def edge_graph(mesh: Mesh) -> sp.csr_matrix:
    """Sparse symmetric graph of the mesh edges weighted by their Euclidean length.

    Parameters
    ----------
    mesh : Mesh

    Returns
    -------
    graph : (n, n) scipy.sparse.csr_matrix
    """
    _check_mesh(mesh)
    f = mesh.faces
    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    e = np.unique(np.sort(e, axis=1), axis=0)
    w = np.linalg.norm(mesh.vertices[e[:, 0]] - mesh.vertices[e[:, 1]], axis=1)
    n = mesh.n_vertices
    g = sp.coo_matrix((np.concatenate([w, w]), (np.concatenate([e[:, 0], e[:, 1]]), np.concatenate([e[:, 1], e[:, 0]]))),
                      shape=(n, n))
    return g.tocsr()


def _distance_rows(mesh, method, sources, targets_per_source, limits=None):
    """Yield ``(source_index, distances to its targets)`` for each source.

    ``limits`` (Dijkstra only; one per source): a target farther than its source's limit
    may come back as ``inf`` (the search stops there); the others are exact.
    """
    if method == "dijkstra" and limits is not None:
        graph = edge_graph(mesh)
        order = np.argsort(limits, kind="stable")  # batches of similar limits
        for start in range(0, order.size, _BATCH):
            idx = order[start:start + _BATCH]
            # scipy's limit is inclusive, and a limit is the very value the distance competes
            # with, so a cut-off target always loses the minimum; the margin only guards the
            # zero limit of an exact hit
            cap = float(limits[idx].max()) * (1 + 1e-9) + 1e-12
            dist = dijkstra(graph, directed=False, indices=sources[idx], limit=cap)
            for local, i in enumerate(idx):
                yield i, dist[local, targets_per_source[i]]
        return
    if method == "dijkstra":
        graph = edge_graph(mesh)
        # a first pass stops each search at a radius that holds most errors of a decent map;
        # the sources with a target beyond it are searched again without a limit
        radius = _FIRST_RADIUS * np.sqrt(mesh.area)
        again = []
        for start in range(0, sources.size, _BATCH):
            batch = sources[start:start + _BATCH]
            dist = dijkstra(graph, directed=False, indices=batch, limit=radius)
            for local in range(batch.size):
                i = start + local
                d = dist[local, targets_per_source[i]]
                if np.all(np.isfinite(d)):
                    yield i, d
                else:
                    again.append(i)
        again = np.asarray(again, dtype=np.intp)
        for start in range(0, again.size, _BATCH):
            batch = again[start:start + _BATCH]
            dist = dijkstra(graph, directed=False, indices=sources[batch])
            for local, i in enumerate(batch):
                yield i, dist[local, targets_per_source[i]]
    elif method == "exact":
        try:
            import igl
        except ImportError as err:
            raise ImportError("method='exact' needs libigl: pip install libigl") from err
        v = np.asarray(mesh.vertices, dtype=np.float64)
        f = np.asarray(mesh.faces, dtype=np.int64)
        for i, s in enumerate(sources):
            tg = np.asarray(targets_per_source[i], dtype=np.int64)
            yield i, igl.exact_geodesic(v, f, VS=np.array([s], dtype=np.int64), VT=tg)
    else:
        try:
            import potpourri3d as pp3d
        except ImportError as err:
            raise ImportError("method='heat' needs potpourri3d: pip install potpourri3d") from err
        solver = pp3d.MeshHeatMethodDistanceSolver(np.asarray(mesh.vertices), np.asarray(mesh.faces))
        for i, s in enumerate(sources):
            yield i, solver.compute_distance(int(s))[targets_per_source[i]]


def geodesic_errors(mesh: Mesh, pred, gt, *, method: str = "dijkstra", normalize: bool = True) -> np.ndarray:
    """Geodesic distance on ``mesh`` between ``pred[i]`` and ``gt[i]`` for every ``i``.

    Distances are computed from the distinct ground-truth vertices only (in batches for
    Dijkstra), so memory is ``O(batch * n)`` and no dense ``n x n`` matrix is ever built.

    Parameters
    ----------
    mesh : Mesh
        Shape 1, on which both maps land.
    pred : (p,) or (m, p) int array
        Predicted vertices of shape 1 (e.g. ``p2p_21[vts2]``); ``(m, p)``: ``m`` maps scored
        against the same truth (an fmap's and a feature map's, say), which share one distance
        computation from the ground-truth vertices (up to ``m`` times cheaper than ``m``
        calls; less when one map's far targets send a source to the unbounded search).
    gt : (p,) int array
        True vertices of shape 1.
    method : {'dijkstra', 'exact', 'heat'}, default='dijkstra'
        ``'dijkstra'``: shortest paths along mesh edges (an upper bound of the surface
        geodesic; see ``docs/benchmarks.md`` for how much it overestimates on FAUST_r).
        ``'exact'``: the exact polyhedral geodesic of libigl (Mitchell-Mount-Papadimitriou;
        slow, one call per distinct source). ``'heat'``: the heat method of potpourri3d
        (fast, approximate, smooth).
    normalize : bool, default=True
        Divide by ``sqrt(mesh.area)``.

    Returns
    -------
    errors : (p,) or (m, p) float array
        The shape of ``pred``.

    Examples
    --------
    >>> from geofmap.shapes import icosphere
    >>> m = icosphere(2)
    >>> geodesic_errors(m, [0, 1], [0, 1]).tolist()
    [0.0, 0.0]
    >>> geodesic_errors(m, [[0, 1], [1, 1]], [0, 1], normalize=False)[0].tolist()
    [0.0, 0.0]
    """
    check_choice(method, "method", _METHODS)
    _check_normalize(normalize)
    preds, gt, single = _check_pred_gt(mesh, pred, gt)
    out = _stacked_distances(mesh, method, preds, gt)
    if normalize:
        out /= np.sqrt(mesh.area)
    return out[0] if single else out


def _check_normalize(normalize):
    if not isinstance(normalize, (bool, np.bool_)):  # "no" is truthy: it would normalise
        raise TypeError(f"`normalize` must be a bool, got {normalize!r}")


def _check_pred_gt(mesh, pred, gt, gt_name="gt"):
    """``pred`` as an ``(m, p)`` index array, ``gt`` as ``(p,)``, and whether ``pred`` was 1-D."""
    _check_mesh(mesh)
    n = mesh.n_vertices
    single = np.ndim(pred) == 1
    if single:
        preds = check_p2p(pred, n, name="pred")[None]
    else:
        preds = check_array(pred, "pred", ndim=(1, 2), dtype_kind="i")
        if preds.shape[0] == 0:
            raise ValueError(f"`pred` must hold at least one map, got shape {preds.shape}")
        for j, row in enumerate(preds):
            check_p2p(row, n, name=f"pred[{j}]")
    gt = check_p2p(gt, n, name=gt_name)
    if gt.size == 0:
        raise ValueError(f"`{gt_name}` must not be empty: there is no point to evaluate")
    if preds.shape[1] != gt.shape[0]:
        raise ValueError(f"`pred` and `{gt_name}` must have the same length, got {preds.shape[1]} and {gt.shape[0]}")
    return preds, gt, single


def _check_mesh(mesh):
    if not isinstance(mesh, Mesh):
        raise TypeError(f"`mesh` must be a geofmap.Mesh, got {type(mesh).__name__}")
    if mesh.is_point_cloud:
        raise ValueError("`mesh` is a point cloud: geodesic distances need faces")


def _stacked_distances(mesh, method, preds, gt, caps=None):
    """Unnormalised ``d(preds[j, i], gt[i])``, ``(m, p)``, from one pass over the distinct
    ``gt`` vertices. ``caps`` ``(m, p)`` (Dijkstra): a distance above its cap may be ``inf``."""
    m = preds.shape[0]
    sources, inverse = np.unique(gt, return_inverse=True)
    inverse = inverse.ravel()
    order = np.argsort(inverse, kind="stable")
    bounds = np.searchsorted(inverse[order], np.arange(sources.size + 1))
    rows_of = [order[bounds[i]:bounds[i + 1]] for i in range(sources.size)]
    out = np.empty(preds.shape)
    # every map's targets of a source in one row lookup: (m, r) flattened, split back below
    targets = [preds[:, r].ravel() for r in rows_of]
    limits = None if caps is None else np.array([caps[:, r].max() for r in rows_of])
    for i, dist in _distance_rows(mesh, method, sources, targets, limits):
        out[:, rows_of[i]] = np.asarray(dist).reshape(m, -1)
    # a vertex's distance to itself is 0 whatever the method's round-off
    out[preds == gt[None]] = 0.0
    return out


def symmetric_geodesic_errors(mesh: Mesh, pred, gt, gt_sym, *, method: str = "dijkstra",
                              normalize: bool = True, errors=None) -> np.ndarray:
    """Symmetry-aware error: the smaller of the errors against ``gt`` and against its
    left-right flip ``gt_sym`` (from ``.sym.vts`` files), point by point.

    This forgives maps that swap left and right; report it separately from
    :func:`geodesic_errors`, never in its place.

    With Dijkstra, the search from each flipped truth vertex stops at the plain error it
    must beat, so a mostly right map costs little more than its plain errors; the result is
    the same as two full computations.

    Parameters
    ----------
    mesh : Mesh
        Shape 1.
    pred : (p,) or (m, p) int array
        Predicted vertices of shape 1, as in :func:`geodesic_errors`.
    gt, gt_sym : (p,) int array
        True vertices of shape 1 and their left-right flip.
    method : {'dijkstra', 'exact', 'heat'}, default='dijkstra'
    normalize : bool, default=True
        Divide by ``sqrt(mesh.area)``.
    errors : (p,) or (m, p) float array, optional
        ``geodesic_errors(mesh, pred, gt, method=method, normalize=normalize)`` if already
        computed: they are not computed again.

    Returns
    -------
    errors : (p,) or (m, p) float array
    """
    check_choice(method, "method", _METHODS)
    _check_normalize(normalize)
    preds, gt, single = _check_pred_gt(mesh, pred, gt)
    gt_sym = check_p2p(gt_sym, mesh.n_vertices, name="gt_sym")  # pred is checked above
    if gt_sym.shape != gt.shape:
        raise ValueError(f"`pred` and `gt_sym` must have the same length, got {preds.shape[1]} and {gt_sym.shape[0]}")
    scale = np.sqrt(mesh.area) if normalize else 1.0
    if errors is None:
        plain = _stacked_distances(mesh, method, preds, gt)
    else:
        if np.asarray(errors).dtype == bool:
            raise TypeError("`errors` must be float distances, got dtype bool")
        # +inf is a legitimate plain error (a target in another component of the mesh)
        given = check_array(errors, "errors", ndim=(1, 2), finite=False)
        want = (preds.shape[1],) if single else preds.shape
        if given.shape != want:
            raise ValueError(f"`errors` must have the shape of `pred`, {want}, got {given.shape}")
        if np.any(np.isnan(given)) or np.any(given < 0):
            raise ValueError("`errors` must be non-negative distances (NaN or negative values found)")
        given = given.reshape(preds.shape)
        plain = given * scale
    flipped = _stacked_distances(mesh, method, preds, gt_sym, caps=plain if method == "dijkstra" else None)
    if errors is None:
        out = np.minimum(plain, flipped) / scale
    else:  # the given values where they win, bit for bit
        out = np.where(flipped < plain, flipped / scale, given)
    return out[0] if single else out


def error_curve(errors, thresholds=None):
    """Cumulative error curve: the fraction of points whose error is ``<=`` each threshold.

    Parameters
    ----------
    errors : (p,) float array
        Normalised geodesic errors (not multiplied by 100), non-negative; ``+inf`` (a point
        mapped to another component of the mesh) is above every threshold.
    thresholds : (t,) float array, optional
        Finite, non-negative, strictly ascending; default :data:`DEFAULT_THRESHOLDS` (0 to 0.25).

    Returns
    -------
    thresholds : (t,) float array
    fractions : (t,) float array
        Non-decreasing, in ``[0, 1]``.
    """
    e = check_array(errors, "errors", ndim=1, finite=False)
    if e.size == 0:
        raise ValueError("`errors` must not be empty")
    if np.any(np.isnan(e)) or np.any(e < 0):
        raise ValueError("`errors` must be non-negative distances (NaN or negative values found)")
    t = _check_thresholds(thresholds)
    e_sorted = np.sort(e)
    return t, np.searchsorted(e_sorted, t, side="right") / e.size


def _check_thresholds(thresholds):
    """A fresh float array of finite, non-negative, strictly ascending thresholds."""
    t = DEFAULT_THRESHOLDS.copy() if thresholds is None else check_array(thresholds, "thresholds", ndim=1).copy()
    if t.size < 2 or np.any(np.diff(t) <= 0):
        raise ValueError("`thresholds` must hold at least two strictly ascending values")
    if t[0] < 0:
        raise ValueError(f"`thresholds` must be non-negative, got {t[0]}")
    return t


def auc(errors, thresholds=None) -> float:
    """Area under the cumulative error curve, normalised by the threshold range (in [0, 1],
    higher is better).

    Parameters
    ----------
    errors : (p,) float array
    thresholds : (t,) float array, optional
        Default :data:`DEFAULT_THRESHOLDS`.

    Returns
    -------
    value : float
    """
    t, frac = error_curve(errors, thresholds)
    return float(np.trapezoid(frac, t) / (t[-1] - t[0]))


def pair_errors(dataset, name1: str, name2: str, p2p_21, *, method: str = "dijkstra", symmetric: bool = False):
    """Normalised geodesic errors of ``p2p_21`` on one dataset pair (at the template points).

    Parameters
    ----------
    dataset : geofmap.datasets.ShapeCollection
    name1, name2 : str
        Shape 1 and shape 2.
    p2p_21 : (n2,) int array
        For each vertex of shape 2, a vertex of shape 1.
    method : {'dijkstra', 'exact', 'heat'}, default='dijkstra'
    symmetric : bool, default=False
        Use :func:`symmetric_geodesic_errors` with shape 1's ``.sym.vts``.

    Returns
    -------
    errors : (t,) float array
        One per template point, divided by ``sqrt(area of shape 1)``.
    """
    mesh1, mesh2 = dataset.mesh(name1), dataset.mesh(name2)
    p2p = check_p2p(p2p_21, mesh1.n_vertices, name="p2p_21", n_target=mesh2.n_vertices)
    vts1, vts2 = dataset.ground_truth(name1, name2)
    if symmetric:
        sym1 = dataset.vts(name1, symmetric=True)
        return symmetric_geodesic_errors(mesh1, p2p[vts2], vts1, sym1, method=method)
    return geodesic_errors(mesh1, p2p[vts2], vts1, method=method)


@dataclass(frozen=True, eq=False)
class EvaluationResult:
    """Per-pair records and their summary.

    Attributes
    ----------
    records : list of dict
        One per pair: ``name1``, ``name2``, ``mean_x100``, ``median_x100``, ``auc``,
        ``time_s`` (pipeline time, bases excluded).
    summary : dict
        Means over pairs, the pair count and the settings.
    curve : (t, 2) float array
        Thresholds and, under each, the mean over pairs of each pair's fraction of points
        (every pair counts alike: the same as pooling all points when every pair has the
        same number of ground-truth points, as in every built-in dataset).
    """

    records: list
    summary: dict
    curve: np.ndarray

    def table(self) -> str:
        """The summary as a small text table."""
        s = self.summary
        rows = [("pairs", f"{s['n_pairs']}"), ("mean geodesic error x100", f"{s['mean_x100']:.3f}"),
                ("median of per-pair means x100", f"{s['median_x100']:.3f}"), ("AUC", f"{s['auc']:.4f}"),
                ("time per pair (s)", f"{s['time_per_pair_s']:.3f}")]
        w = max(len(r[0]) for r in rows)
        head = f"{s['dataset']} / {s['pipeline']} / {s['protocol']} ({s['geodesic']}" + \
            (", symmetric" if s["symmetric"] else "") + ")"
        return "\n".join([head] + [f"  {a:<{w}}  {b}" for a, b in rows])

    def to_csv(self) -> str:
        """Per-pair records as CSV text."""
        import csv
        import io

        cols = ["name1", "name2", "mean_x100", "median_x100", "auc", "time_s"]
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")  # quotes a name holding a comma or a quote
        w.writerow(cols)
        for r in self.records:
            w.writerow([f"{r[c]:.6f}" if isinstance(r[c], float) else str(r[c]) for c in cols])
        return buf.getvalue()


def _run_pair(dataset, name1, name2, pipeline, basis_kw, features, method, symmetric, thresholds, bases=None):
    from geofmap.spectral import laplacian_basis

    mesh1, mesh2 = dataset.mesh(name1), dataset.mesh(name2)
    bases = {} if bases is None else bases  # shape name -> basis, shared by the pairs of one process
    for name, mesh in ((name1, mesh1), (name2, mesh2)):
        if name not in bases:
            bases[name] = laplacian_basis(mesh, pipeline.basis_size, **basis_kw)
    b1, b2 = bases[name1], bases[name2]
    f1 = f2 = None
    if features is not None:
        f1, f2 = features(name1), features(name2)
    t = time.perf_counter()
    res = pipeline.run(mesh1, mesh2, b1, b2, f1, f2)
    elapsed = time.perf_counter() - t
    err = pair_errors(dataset, name1, name2, res.p2p_21, method=method, symmetric=symmetric)
    _, frac = error_curve(err, thresholds)
    return {"name1": name1, "name2": name2, "mean_x100": float(100 * err.mean()),
            "median_x100": float(100 * np.median(err)), "auc": auc(err, thresholds), "time_s": float(elapsed),
            "_frac": frac}


def evaluate_pairs(dataset, pairs, pipeline, *, features=None, laplacian: str = "cotan", cache_dir=None,
                   method: str = "dijkstra", symmetric: bool = False, n_jobs: int = 1, thresholds=None,
                   progress: bool = False, protocol: str = "custom") -> EvaluationResult:
    """Run a pipeline on every pair and evaluate it against the dataset's ground truth.

    Parameters
    ----------
    dataset : geofmap.datasets.ShapeCollection
    pairs : list of (str, str)
        E.g. ``dataset.pairs("test", "unordered")``.
    pipeline : str or pipeline object
        A name of :data:`geofmap.pipeline.PIPELINES` or a configured pipeline.
    features : callable, optional
        ``features(name) -> (n, p) array``, for the feature pipelines.
    laplacian : {'cotan', 'robust'}, default='cotan'
    cache_dir : path, optional
        Eigenbasis cache: each shape's basis is computed once and reused by every pair,
        every worker and every later run.
    method : {'dijkstra', 'exact', 'heat'}, default='dijkstra'
    symmetric : bool, default=False
    n_jobs : int, default=1
        Pairs run in parallel with joblib (processes) when > 1.
    thresholds : (t,) float array, optional
    progress : bool, default=False
    protocol : str, default='custom'
        Recorded in the summary.

    Returns
    -------
    result : EvaluationResult
    """
    from geofmap.pipeline import get_pipeline

    pipe = get_pipeline(pipeline) if isinstance(pipeline, str) else pipeline
    name = pipeline if isinstance(pipeline, str) else type(pipeline).__name__
    n_jobs = check_positive_int(n_jobs, "n_jobs")
    check_choice(method, "method", _METHODS)
    if isinstance(pairs, (str, bytes)):
        raise TypeError("`pairs` must be a list of (name1, name2) pairs, got a string")
    pairs = [tuple(p) for p in pairs]
    if not pairs:
        raise ValueError("`pairs` is empty")
    bad = [p for p in pairs if len(p) != 2]
    if bad:
        raise ValueError(f"`pairs` must hold (name1, name2) pairs, got {bad[0]!r}")
    t_grid = _check_thresholds(thresholds)  # before any pair runs
    for a, b in pairs:
        dataset._check_name(a)
        dataset._check_name(b)
    basis_kw = {"laplacian": laplacian, "cache_dir": cache_dir}
    t0 = time.perf_counter()
    if n_jobs > 1 and cache_dir is not None:
        # compute every basis once, in parallel, before the pairs share them through the cache
        from joblib import Parallel, delayed

        shapes = sorted({s for p in pairs for s in p})
        Parallel(n_jobs=n_jobs)(delayed(_basis_only)(dataset, s, pipe.basis_size, basis_kw) for s in shapes)
    args = (pipe, basis_kw, features, method, symmetric, thresholds)
    if n_jobs == 1:
        it = pairs
        if progress:
            from tqdm.auto import tqdm

            it = tqdm(pairs, desc="pairs")
        bases = {}
        records = [_run_pair(dataset, a, b, *args, bases=bases) for a, b in it]
    else:
        from joblib import Parallel, delayed

        records = Parallel(n_jobs=n_jobs, verbose=5 if progress else 0)(
            delayed(_run_pair)(dataset, a, b, *args) for a, b in pairs)
    wall = time.perf_counter() - t0
    frac = np.mean([r.pop("_frac") for r in records], axis=0)
    means = np.array([r["mean_x100"] for r in records])
    summary = {
        "dataset": dataset.name, "pipeline": name, "pipeline_config": _pipeline_config(pipe),
        "protocol": protocol, "geodesic": method, "symmetric": symmetric,
        "laplacian": laplacian, "n_pairs": len(records), "mean_x100": float(means.mean()),
        "median_x100": float(np.median(means)), "auc": float(np.mean([r["auc"] for r in records])),
        "time_per_pair_s": float(np.mean([r["time_s"] for r in records])), "wall_s": float(wall), "n_jobs": n_jobs,
    }
    return EvaluationResult(records, summary, np.stack([t_grid, frac], axis=1))


def _pipeline_config(pipe) -> dict:
    """The settings of a pipeline object (its dataclass fields, JSON-ready), so that a summary
    says how a configured pipeline was set and not only its class name."""
    if not dataclasses.is_dataclass(pipe):
        return {}
    return json.loads(json.dumps(dataclasses.asdict(pipe), default=repr))


def _basis_only(dataset, name, k, basis_kw):
    from geofmap.spectral import laplacian_basis

    laplacian_basis(dataset.mesh(name), k, **basis_kw)
