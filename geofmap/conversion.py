"""Conversions between functional maps and point-to-point maps.

Direction conventions (``docs/conventions.md``):

- ``fmap_12`` has shape ``(k2, k1)``: it carries the coefficients of a function on shape 1
  (in ``basis1``) to coefficients on shape 2 (in ``basis2``);
- ``p2p_21`` has shape ``(n2,)``: for each vertex of shape 2 an index into shape 1;
- ``fmap_12 = Phi2^+ Phi1[p2p_21] = Phi2^T M2 Phi1[p2p_21]``.

A function's name and argument names always give the direction; no flag flips it. The
reverse direction is the same function with the shapes swapped, e.g.
``fmap_to_p2p(fmap_21, basis2, basis1)`` gives ``p2p_12``.

Symbols: ``n1, n2`` vertices, ``k1, k2`` basis sizes, ``p`` feature columns.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from geofmap._validation import (
    check_array,
    check_choice,
    check_features_pair,
    check_fmap,
    check_p2p,
    check_positive_int,
    check_temperature,
)
from geofmap.spectral import SpectralBasis

__all__ = [
    "nearest_neighbors",
    "p2p_to_fmap",
    "p2p_12_to_fmap_12",
    "fmap_to_p2p",
    "features_to_p2p",
    "adjoint_embeddings",
    "soft_p2p",
    "soft_transfer",
    "proper_fmap",
    "soft_proper_fmap",
    "zoomout",
    "zoomout_bijective",
    "icp",
]

#: Memory budget (float64 entries) of one block of a brute-force distance computation.
_BLOCK_ENTRIES = 1 << 22
#: Up to this dimension an exact k-d tree is used; above, blocked BLAS brute force, whose
#: speed does not depend on how far the query lies from the reference.
_KDTREE_MAX_DIM = 8


def _check_basis(basis, name):
    if not isinstance(basis, SpectralBasis):
        raise TypeError(f"`{name}` must be a geofmap.spectral.SpectralBasis, got {type(basis).__name__}")
    return basis


def nearest_neighbors(reference, query, *, block_size: int | None = None) -> np.ndarray:
    """For each row of ``query``, the index of its nearest row of ``reference`` (Euclidean).

    Exact search: a k-d tree in dimension <= 8; above, blocked brute force through BLAS
    in single precision, with every row whose winner is not certain under a rigorous
    rounding-error bound re-decided in double precision, both on the data centred on the
    reference mean (the distances are the same; an offset far larger than the points' spread
    costs no precision). The result equals a float64 brute-force argmin: above 8 dimensions
    exact ties go to the lowest index; the k-d tree may return any of several exactly tied
    rows. Memory stays ``O(block_size * n_ref)``, never ``n_query x n_ref``.

    Parameters
    ----------
    reference : (n_ref, d) float array
    query : (n_query, d) float array
    block_size : int, optional
        Query rows per block (default: about 4M distances a block).

    Returns
    -------
    idx : (n_query,) int array

    Examples
    --------
    >>> import numpy as np
    >>> nearest_neighbors(np.array([[0., 0], [1, 1]]), np.array([[0.9, 0.8], [0.1, 0]]))
    array([1, 0])
    """
    ref = check_array(reference, "reference", ndim=2)
    qry = check_array(query, "query", ndim=2)
    if ref.shape[1] != qry.shape[1]:
        raise ValueError(
            f"`reference` and `query` must have the same number of columns, got {ref.shape} and {qry.shape}"
        )
    if ref.shape[0] == 0:
        raise ValueError("`reference` must have at least one row")
    if ref.shape[1] == 0:
        raise ValueError(f"`reference` and `query` must have at least one column, got {ref.shape} and {qry.shape}")
    d = ref.shape[1]
    if d <= _KDTREE_MAX_DIM:
        return cKDTree(ref).query(qry, k=1)[1].astype(np.intp)
    if block_size is None:
        block_size = max(1, _BLOCK_ENTRIES // ref.shape[0])
    block_size = check_positive_int(block_size, "block_size")
    # distances do not change under a translation: centred on the reference mean, the expansion
    # below does not cancel for points far from the origin against their spread
    mu = ref.mean(axis=0)
    ref = ref - mu
    # score_j(q) = |r_j|^2 / 2 - q . r_j = x . y_j with x = [q, 1], y_j = [-r_j, |r_j|^2 / 2]
    half_sq = 0.5 * np.einsum("ij,ij->i", ref, ref)
    y64 = np.hstack([-ref, half_sq[:, None]])
    y32 = np.ascontiguousarray(y64.T, dtype=np.float32)
    y_norm_max = float(np.sqrt(np.einsum("ij,ij->i", y64, y64)).max())
    u = float(np.finfo(np.float32).eps) / 2
    gamma = (d + 3) * u / (1 - (d + 3) * u) + 2 * u  # dot-product bound plus rounding the inputs

    def solve_block(start):
        q = qry[start:start + block_size] - mu
        x64 = np.hstack([q, np.ones((q.shape[0], 1))])
        scores = x64.astype(np.float32) @ y32
        best = scores.argmin(axis=1)
        # two entries whose float32 scores differ by less than 2 * bound could swap
        bound = 2.0 * gamma * np.sqrt(np.einsum("ij,ij->i", x64, x64)) * y_norm_max
        thresh = (scores[np.arange(q.shape[0]), best] + bound).astype(np.float32)
        amb = np.flatnonzero(np.count_nonzero(scores <= thresh[:, None], axis=1) > 1)
        if amb.size:  # rows whose winner float32 cannot certify: decide them in float64
            best[amb] = (x64[amb] @ y64.T).argmin(axis=1)
        out[start:start + q.shape[0]] = best

    out = np.empty(qry.shape[0], dtype=np.intp)
    for start in range(0, qry.shape[0], block_size):
        solve_block(start)
    return out


def p2p_to_fmap(p2p_21, basis1: SpectralBasis, basis2: SpectralBasis) -> np.ndarray:
    """Functional map of a point-to-point map: ``fmap_12 = Phi2^T M2 Phi1[p2p_21]``.

    Parameters
    ----------
    p2p_21 : (n2,) int array
        For each vertex of shape 2, its vertex on shape 1.
    basis1 : SpectralBasis
        On shape 1, ``k1`` functions.
    basis2 : SpectralBasis
        On shape 2, ``k2`` functions.

    Returns
    -------
    fmap_12 : (k2, k1) float array

    Examples
    --------
    >>> import numpy as np
    >>> from geofmap.shapes import icosphere
    >>> from geofmap.spectral import laplacian_basis
    >>> b = laplacian_basis(icosphere(2), 9)
    >>> np.allclose(p2p_to_fmap(np.arange(b.n_vertices), b, b), np.eye(9))
    True
    """
    _check_basis(basis1, "basis1")
    _check_basis(basis2, "basis2")
    p2p = check_p2p(p2p_21, basis1.n_vertices, name="p2p_21", n_target=basis2.n_vertices)
    return basis2.project(basis1.evecs[p2p])


def p2p_12_to_fmap_12(p2p_12, basis1: SpectralBasis, basis2: SpectralBasis) -> np.ndarray:
    """Functional map ``fmap_12`` from a map in the *other* direction, ``p2p_12``.

    The pointwise map ``T12`` (``p2p_12``: for each vertex of shape 1 a vertex of shape 2)
    pushes functions forward from shape 1 to shape 2 by its adjoint:
    ``fmap_12 = Phi2[p2p_12]^T M1 Phi1``, i.e. ``<fmap_12 a, b>`` is the integral over shape 1
    of ``(Phi1 a) * (Phi2 b) o T12``. For a bijection between shapes of equal vertex areas it
    equals ``p2p_to_fmap(p2p_21, basis1, basis2)`` with ``p2p_21`` its inverse.

    Parameters
    ----------
    p2p_12 : (n1,) int array
        For each vertex of shape 1, its vertex on shape 2.
    basis1, basis2 : SpectralBasis

    Returns
    -------
    fmap_12 : (k2, k1) float array
    """
    _check_basis(basis1, "basis1")
    _check_basis(basis2, "basis2")
    p2p = check_p2p(p2p_12, basis2.n_vertices, name="p2p_12", n_target=basis1.n_vertices)
    return basis2.evecs[p2p].T @ (basis1.mass @ basis1.evecs)


def adjoint_embeddings(fmap_12, basis1: SpectralBasis, basis2: SpectralBasis):
    """The two point sets matched by the adjoint conversion: ``Phi1`` and ``Phi2 C12``.

    Parameters
    ----------
    fmap_12 : (k2, k1) float array
        ``k2 <= basis2.k`` and ``k1 <= basis1.k``; the leading functions are used.
    basis1, basis2 : SpectralBasis

    Returns
    -------
    emb1 : (n1, k1) float array
        ``Phi1[:, :k1]``.
    emb2 : (n2, k1) float array
        ``Phi2[:, :k2] @ fmap_12``.
    """
    _check_basis(basis1, "basis1")
    _check_basis(basis2, "basis2")
    c = check_fmap(fmap_12, basis2.k, basis1.k)
    k2, k1 = c.shape
    return basis1.evecs[:, :k1], basis2.evecs[:, :k2] @ c


def fmap_to_p2p(fmap_12, basis1: SpectralBasis, basis2: SpectralBasis, *, method: str = "adjoint") -> np.ndarray:
    """Point-to-point map from a functional map by nearest neighbours in the spectral
    embeddings.

    Parameters
    ----------
    fmap_12 : (k2, k1) float array
    basis1, basis2 : SpectralBasis
        With at least ``k1`` and ``k2`` functions; the leading ones are used.
    method : {'adjoint', 'pullback'}, default='adjoint'
        ``'adjoint'`` (eq. 3 of Attaiki & Ovsjanikov 2023, Ezuz & Ben-Chen 2017): for each
        row of ``Phi2 C12`` its nearest row of ``Phi1``. ``'pullback'`` (the rule of
        Ovsjanikov et al. 2012 and of ZoomOut): for each row of ``Phi2`` its nearest row of
        ``Phi1 C12^T``. Both give ``p2p_21`` and agree when ``C12`` is orthogonal.

    Returns
    -------
    p2p_21 : (n2,) int array

    References
    ----------
    .. [1] Ezuz & Ben-Chen, "Deblurring and denoising of maps between shapes", SGP 2017.
       doi:10.1111/cgf.13241
    .. [2] Pai, Ren, Melzi, Wonka & Ovsjanikov, "Fast Sinkhorn filters", CVPR 2021.
       doi:10.1109/CVPR46437.2021.01134
    """
    check_choice(method, "method", _P2P_METHODS)
    if method == "adjoint":
        return nearest_neighbors(*adjoint_embeddings(fmap_12, basis1, basis2))
    _check_basis(basis1, "basis1")
    _check_basis(basis2, "basis2")
    c = check_fmap(fmap_12, basis2.k, basis1.k)
    k2, k1 = c.shape
    return nearest_neighbors(basis1.evecs[:, :k1] @ c.T, basis2.evecs[:, :k2])


_P2P_METHODS = ("adjoint", "pullback")


def features_to_p2p(features1, features2) -> np.ndarray:
    """Point-to-point map by nearest neighbours in feature space.

    Parameters
    ----------
    features1 : (n1, p) float array
    features2 : (n2, p) float array

    Returns
    -------
    p2p_21 : (n2,) int array
        For each row of ``features2`` the index of its nearest row of ``features1``.
    """
    f1, f2 = check_features_pair(features1, features2)
    return nearest_neighbors(f1, f2)


def _softmax_block(scores, temperature):
    """Row-wise ``softmax(scores / temperature)`` in place. The row maximum goes first, so that
    no quotient overflows to ``+inf`` however small the temperature: the quotients are <= 0,
    and one that overflows to ``-inf`` is a weight of exactly 0."""
    scores -= scores.max(axis=1, keepdims=True)
    with np.errstate(over="ignore"):
        scores /= temperature
    np.exp(scores, out=scores)
    scores /= scores.sum(axis=1, keepdims=True)
    return scores


_SIMILARITIES = ("dot", "euclidean")


def _soft_blocks(emb1, emb2, temperature, similarity, block_size):
    g1, g2 = check_features_pair(emb1, emb2)
    temperature = check_temperature(temperature)
    check_choice(similarity, "similarity", _SIMILARITIES)
    if block_size is None:
        block_size = max(1, _BLOCK_ENTRIES // g1.shape[0])
    block_size = check_positive_int(block_size, "block_size")
    half_sq = 0.5 * np.einsum("ij,ij->i", g1, g1) if similarity == "euclidean" else None
    g1_t = np.ascontiguousarray(g1.T)
    for start in range(0, g2.shape[0], block_size):
        scores = g2[start:start + block_size] @ g1_t
        if half_sq is not None:
            # -|g2 - g1|^2 / 2 = <g2, g1> - |g1|^2 / 2 - |g2|^2 / 2; the last term cancels row-wise
            scores -= half_sq[None, :]
        yield start, _softmax_block(scores, temperature)


def soft_p2p(emb1, emb2, *, temperature: float = 0.07, similarity: str = "dot") -> np.ndarray:
    """Dense soft point-to-point map ``Pi21`` (eq. 6 of Attaiki & Ovsjanikov 2023).

    ``Pi21[i, j] = exp(s(g2_i, g1_j) / tau) / sum_l exp(s(g2_i, g1_l) / tau)``: each row is a
    probability distribution over the vertices of shape 1. Memory is ``n2 x n1``; to apply
    the map without forming it use :func:`soft_transfer`.

    Parameters
    ----------
    emb1 : (n1, p) float array
        ``G1``: ``Phi1`` for the adjoint variant (see :func:`adjoint_embeddings`), the
        features ``F1`` for the feature-based one.
    emb2 : (n2, p) float array
        ``G2``: ``Phi2 C12`` or ``F2``.
    temperature : float, default=0.07
    similarity : {'dot', 'euclidean'}, default='dot'
        ``'dot'``: ``s = <g2, g1>`` (the paper). ``'euclidean'``: ``s = -|g2 - g1|^2 / 2``,
        whose zero-temperature limit is exactly the nearest-neighbour map.

    Returns
    -------
    pi_21 : (n2, n1) float array
        Row-stochastic.
    """
    g1, g2 = check_features_pair(emb1, emb2)
    out = np.empty((g2.shape[0], g1.shape[0]))
    for start, block in _soft_blocks(g1, g2, temperature, similarity, None):
        out[start:start + block.shape[0]] = block
    return out


def soft_transfer(values1, emb1, emb2, *, temperature: float = 0.07, similarity: str = "dot",
                  block_size: int | None = None) -> np.ndarray:
    """Apply the soft map of :func:`soft_p2p` to functions on shape 1: ``Pi21 @ values1``.

    Computed block by block, so memory stays ``O(block_size * n1)`` for any ``n2``.

    Parameters
    ----------
    values1 : (n1,) or (n1, q) float array
    emb1 : (n1, p) float array
    emb2 : (n2, p) float array
    temperature : float, default=0.07
    similarity : {'dot', 'euclidean'}, default='dot'
    block_size : int, optional
        Rows of ``Pi21`` per block (default: about 4M entries a block).

    Returns
    -------
    values2 : (n2,) or (n2, q) float array
    """
    v = check_array(values1, "values1", ndim=(1, 2))
    g1, g2 = check_features_pair(emb1, emb2)
    if v.shape[0] != g1.shape[0]:
        raise ValueError(f"`values1` must have {g1.shape[0]} rows (one per row of `emb1`), got shape {v.shape}")
    out = np.empty((g2.shape[0],) + v.shape[1:])
    for start, block in _soft_blocks(g1, g2, temperature, similarity, block_size):
        out[start:start + block.shape[0]] = block @ v
    return out


def proper_fmap(fmap_12, basis1: SpectralBasis, basis2: SpectralBasis) -> np.ndarray:
    """The proper functional map of ``fmap_12``: ``C_proper = Phi2^+ Pi21 Phi1`` with
    ``Pi21`` the adjoint (hard) point-to-point map of ``fmap_12``.

    Parameters
    ----------
    fmap_12 : (k2, k1) float array
    basis1, basis2 : SpectralBasis

    Returns
    -------
    fmap_12_proper : (k2, k1) float array

    References
    ----------
    .. [1] Ren, Melzi, Wonka & Ovsjanikov, "Discrete optimization for shape matching",
       SGP 2021. doi:10.1111/cgf.14360
    """
    _check_basis(basis1, "basis1")
    _check_basis(basis2, "basis2")
    c = check_fmap(fmap_12, basis2.k, basis1.k)
    k2, k1 = c.shape
    p2p_21 = fmap_to_p2p(c, basis1, basis2)
    return p2p_to_fmap(p2p_21, basis1.truncate(k1), basis2.truncate(k2))


def soft_proper_fmap(emb1, emb2, basis1: SpectralBasis, basis2: SpectralBasis, *, k1: int | None = None,
                     k2: int | None = None, temperature: float = 0.07, similarity: str = "dot") -> np.ndarray:
    """Differentiable-style proper map ``Phi2^+ Pi21 Phi1`` with the soft map of
    :func:`soft_p2p` (the NumPy reference of ``geofmap_learn``'s properness layer).

    Parameters
    ----------
    emb1, emb2 : (n1, p), (n2, p) float arrays
        ``(Phi1, Phi2 C12)`` for the adjoint variant, ``(F1, F2)`` for the feature-based one.
    basis1, basis2 : SpectralBasis
    k1, k2 : int, optional
        Sizes of the result (default: the bases' sizes).
    temperature : float, default=0.07
    similarity : {'dot', 'euclidean'}, default='dot'

    Returns
    -------
    fmap_12_proper : (k2, k1) float array
    """
    _check_basis(basis1, "basis1")
    _check_basis(basis2, "basis2")
    k1 = basis1.k if k1 is None else check_positive_int(k1, "k1", maximum=basis1.k)
    k2 = basis2.k if k2 is None else check_positive_int(k2, "k2", maximum=basis2.k)
    g1, g2 = check_features_pair(emb1, emb2, basis1.n_vertices, basis2.n_vertices)
    pulled = soft_transfer(basis1.evecs[:, :k1], g1, g2, temperature=temperature, similarity=similarity)
    return basis2.truncate(k2).project(pulled)


def _progress(iterable, total, progress, desc):
    if not progress:
        return iterable
    try:
        from tqdm.auto import tqdm
    except ImportError:  # pragma: no cover - tqdm is a core dependency
        return iterable
    return tqdm(iterable, total=total, desc=desc, leave=False)


def _zoomout_sizes(k1: int, k2: int, k_final: int, step: int) -> list:
    """The basis sizes of the ZoomOut iterations from a ``(k2, k1)`` map: ``max(k1, k2) + step,
    ...``, ending at ``k_final``; a non-square map already at ``max(k1, k2) == k_final`` gets one
    iteration at ``k_final`` (the result is always ``(k_final, k_final)``)."""
    k_start = max(k1, k2)
    if k_start == k_final and k1 != k2:
        return [k_final]
    return list(range(k_start + step, k_final, step)) + ([k_final] if k_start < k_final else [])


def zoomout(fmap_12, basis1: SpectralBasis, basis2: SpectralBasis, *, k_final: int, step: int = 1,
            method: str = "pullback", samples1=None, samples2=None, k_full: int | None = None,
            progress: bool = False) -> np.ndarray:
    """ZoomOut refinement (Melzi et al. 2019): alternately convert to a point-to-point map
    and back, growing the basis by ``step`` each time, from ``fmap_12.shape`` to
    ``(k_final, k_final)``.

    Parameters
    ----------
    fmap_12 : (k2, k1) float array
        Initial map, ``k1, k2 <= k_final``.
    basis1, basis2 : SpectralBasis
        With at least ``k_final`` functions each.
    k_final : int
    step : int, default=1
    method : {'pullback', 'adjoint'}, default='pullback'
        The point-to-point conversion of each iteration (see :func:`fmap_to_p2p`);
        ``'pullback'`` is the one of the ZoomOut paper.
    samples1, samples2 : (s1,) and (s2,) int arrays, optional
        Vertex subsets (e.g. from :func:`geofmap.mesh.farthest_point_sampling`) on which
        the iterations run, as in the ZoomOut paper: each iteration matches the samples of
        shape 2 to the samples of shape 1 and fits the map by least squares on them.
        Both or neither; the default uses every vertex and the mass matrix (exact).
    k_full : int, optional
        With samples: the iterations that reach a basis size above ``k_full`` use every
        vertex again (coarse-to-fine: cheap sampled iterations, then exact ones). On five
        FAUST_r pairs (ZoomOut 20 -> 100), 1000 samples and ``k_full=80`` took 0.21-0.28 of
        pyFM's full-resolution time at a mean error of 1.540 against pyFM's 1.542
        (``benchmarks/bench_zoomout.py``, ``docs/benchmarks.md``). ``None``: sampled all the way.
    progress : bool, default=False
        Show a tqdm progress bar.

    Returns
    -------
    fmap_12 : (k_final, k_final) float array
        The refined map. ``fmap_to_p2p(result, basis1, basis2)`` gives its ``p2p_21``.

    References
    ----------
    .. [1] Melzi, Ren, Rodola, Sharma, Wonka & Ovsjanikov, "ZoomOut: Spectral upsampling for
       efficient shape correspondence", ACM TOG 38(6), 2019. doi:10.1145/3355089.3356524
    """
    _check_basis(basis1, "basis1")
    _check_basis(basis2, "basis2")
    k_final = check_positive_int(k_final, "k_final", maximum=min(basis1.k, basis2.k))
    step = check_positive_int(step, "step")
    check_choice(method, "method", _P2P_METHODS)
    c = check_fmap(fmap_12, k_final, k_final)
    if (samples1 is None) != (samples2 is None):
        raise ValueError("`samples1` and `samples2` must be given together (or neither)")
    k2, k1 = c.shape
    full1, full2 = basis1.evecs[:, :k_final], basis2.evecs[:, :k_final]
    sampled = samples1 is not None
    if sampled:
        s1 = check_p2p(samples1, basis1.n_vertices, name="samples1")
        s2 = check_p2p(samples2, basis2.n_vertices, name="samples2")
        k_switch = k_final if k_full is None else check_positive_int(k_full, "k_full", maximum=k_final)
        if s2.size < k_switch:
            raise ValueError(f"`samples2` must hold at least {k_switch} vertices (the sampled basis size), got {s2.size}")
        sub1, sub2 = full1[s1], full2[s2]
    elif k_full is not None:
        raise ValueError("`k_full` only applies with `samples1` and `samples2`")
    sizes = _zoomout_sizes(k1, k2, k_final, step)
    for k in _progress(sizes, len(sizes), progress, "zoomout"):
        use_samples = sampled and k <= k_switch
        phi1, phi2 = (sub1, sub2) if use_samples else (full1, full2)
        if method == "adjoint":
            p2p = nearest_neighbors(phi1[:, :k1], phi2[:, :k2] @ c)
        else:
            p2p = nearest_neighbors(phi1[:, :k1] @ c.T, phi2[:, :k2])
        if use_samples:
            c = np.linalg.lstsq(phi2[:, :k], phi1[p2p, :k], rcond=None)[0]
        else:
            c = phi2[:, :k].T @ (basis2.mass @ phi1[p2p, :k])
        k1 = k2 = k
    return c


def zoomout_bijective(fmap_12, fmap_21, basis1: SpectralBasis, basis2: SpectralBasis, *, k_final: int,
                      step: int = 1, bijectivity_weight: float = 1.0, progress: bool = False):
    """ZoomOut of both directions at once, coupled by a bijectivity term.

    Each iteration minimises, over the two point-to-point maps with the fmaps fixed,

    ``||Pi21 Phi1 C12^T - Phi2||^2 + w ||Pi21 Phi1 C21 - Phi2||^2``
    ``+ ||Pi12 Phi2 C21^T - Phi1||^2 + w ||Pi12 Phi2 C12 - Phi1||^2``

    (``w`` = ``bijectivity_weight``). The plain terms are ZoomOut's pullback energy of each
    direction (:func:`zoomout` with ``method='pullback'``; ``C^T`` stands for ``C^-1`` of a
    near-orthogonal map); the weighted ones ask the maps to invert each other
    (``Pi21 Pi12 Phi2 = Phi2`` with ``Pi12 Phi2 ~ Phi1 C21``). The energy splits into two exact
    nearest-neighbour searches in stacked embeddings: vertex ``i`` of shape 2 goes to the
    row of ``[Phi1 C12^T, sqrt(w) Phi1 C21]`` nearest to ``[Phi2_i, sqrt(w) Phi2_i]``, and
    symmetrically for shape 1. Then the basis grows by ``step`` and each fmap becomes the
    functional map of its new point-to-point map, as in :func:`zoomout`. Coupling the two
    directions through a bijectivity energy on the pointwise maps follows Ren, Melzi, Wonka &
    Ovsjanikov [1]_; with ``bijectivity_weight=0`` this is exactly two independent
    :func:`zoomout` runs. What it buys, measured by ``benchmarks/bench_zoomout_bijective.py``
    (``docs/benchmarks.md``): two maps that invert each other on more vertices.

    Parameters
    ----------
    fmap_12 : (k2, k1) float array
        Initial map from shape 1 to shape 2.
    fmap_21 : (k1, k2) float array
        Initial map from shape 2 to shape 1 (same sizes, transposed).
    basis1, basis2 : SpectralBasis
        With at least ``k_final`` functions each.
    k_final : int
    step : int, default=1
    bijectivity_weight : float, default=1.0
        ``w >= 0`` above.
    progress : bool, default=False

    Returns
    -------
    fmap_12 : (k_final, k_final) float array
    fmap_21 : (k_final, k_final) float array
        ``fmap_to_p2p(fmap_12, basis1, basis2, method='pullback')`` gives ``p2p_21`` and
        ``fmap_to_p2p(fmap_21, basis2, basis1, method='pullback')`` gives ``p2p_12``.

    References
    ----------
    .. [1] Ren, Melzi, Wonka & Ovsjanikov, "Discrete optimization for shape matching",
       Computer Graphics Forum 40(5), 2021. doi:10.1111/cgf.14360
    """
    _check_basis(basis1, "basis1")
    _check_basis(basis2, "basis2")
    k_final = check_positive_int(k_final, "k_final", maximum=min(basis1.k, basis2.k))
    step = check_positive_int(step, "step")
    if (isinstance(bijectivity_weight, bool) or not isinstance(bijectivity_weight, (int, float, np.floating))
            or not np.isfinite(bijectivity_weight) or bijectivity_weight < 0):
        raise ValueError(f"`bijectivity_weight` must be a finite float >= 0, got {bijectivity_weight!r}")
    c12 = check_fmap(fmap_12, k_final, k_final, name="fmap_12")
    c21 = check_fmap(fmap_21, k_final, k_final, name="fmap_21")
    if c21.shape != c12.shape[::-1]:
        raise ValueError(f"`fmap_21` must have shape {c12.shape[::-1]} (the transpose of `fmap_12`'s "
                         f"{c12.shape}), got {c21.shape}")
    sw = float(np.sqrt(bijectivity_weight))
    k2, k1 = c12.shape
    phi1, phi2 = basis1.evecs[:, :k_final], basis2.evecs[:, :k_final]
    sizes = _zoomout_sizes(k1, k2, k_final, step)
    for k in _progress(sizes, len(sizes), progress, "zoomout_bijective"):
        a1, a2 = phi1[:, :k1], phi2[:, :k2]
        pull1, pull2 = a1 @ c12.T, a2 @ c21.T  # Phi1 C12^T (n1, k2), Phi2 C21^T (n2, k1)
        if sw:
            p2p_21 = nearest_neighbors(np.hstack([pull1, sw * (a1 @ c21)]), np.hstack([a2, sw * a2]))
            p2p_12 = nearest_neighbors(np.hstack([pull2, sw * (a2 @ c12)]), np.hstack([a1, sw * a1]))
        else:
            p2p_21, p2p_12 = nearest_neighbors(pull1, a2), nearest_neighbors(pull2, a1)
        c12 = phi2[:, :k].T @ (basis2.mass @ phi1[p2p_21, :k])
        c21 = phi1[:, :k].T @ (basis1.mass @ phi2[p2p_12, :k])
        k1 = k2 = k
    return c12, c21


def icp(fmap_12, basis1: SpectralBasis, basis2: SpectralBasis, *, n_iter: int = 10, tol: float = 1e-10,
        progress: bool = False) -> np.ndarray:
    """Orthogonal refinement of a square functional map (Ovsjanikov et al. 2012).

    Alternates the adjoint point-to-point map and the nearest orthogonal matrix to its
    functional map (``U V^T`` of the SVD), until the map stops changing or ``n_iter``.

    Parameters
    ----------
    fmap_12 : (k, k) float array
    basis1, basis2 : SpectralBasis
    n_iter : int, default=10
    tol : float, default=1e-10
        Stop when ``||C_new - C||_F <= tol``.
    progress : bool, default=False

    Returns
    -------
    fmap_12 : (k, k) float array
        Orthogonal.

    References
    ----------
    .. [1] Ovsjanikov, Ben-Chen, Solomon, Butscher & Guibas, "Functional maps: a flexible
       representation of maps between shapes", ACM TOG 31(4), 2012. doi:10.1145/2185520.2185526
    """
    _check_basis(basis1, "basis1")
    _check_basis(basis2, "basis2")
    c = check_fmap(fmap_12, basis2.k, basis1.k)
    if c.shape[0] != c.shape[1]:
        raise ValueError(f"`fmap_12` must be square for icp, got shape {c.shape}")
    n_iter = check_positive_int(n_iter, "n_iter")
    k = c.shape[0]
    b1, b2 = basis1.truncate(k), basis2.truncate(k)
    for _ in _progress(range(n_iter), n_iter, progress, "icp"):
        w = p2p_to_fmap(fmap_to_p2p(c, b1, b2), b1, b2)
        u, _, vt = np.linalg.svd(w)
        c_new = u @ vt
        done = np.linalg.norm(c_new - c) <= tol
        c = c_new
        if done:
            break
    return c
