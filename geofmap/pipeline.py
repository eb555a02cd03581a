"""Matching pipelines: named, configured steps from two shapes to ``p2p_21``.

Each pipeline is a frozen dataclass of hyperparameters (sklearn style) whose ``run``
method takes the two meshes, their eigenbases and optional per-vertex features, and
returns a :class:`MatchResult`. :func:`match` runs the default axiomatic pipeline end to
end; ``geofmap demo``, ``geofmap match`` and ``geofmap evaluate`` all call these.

Names (:data:`PIPELINES`, :func:`get_pipeline`):

- ``"wks-fmap"``: WKS descriptors -> fmap (``k x k``; descriptor preservation and
  commutativity, Laplacian commutativity, orientation preservation, on unit-area bases)
  -> pullback point-to-point map;
- ``"wks-zoomout"``: the same, then ZoomOut to ``k_final``;
- ``"features-nn"``: nearest neighbours in a given feature space;
- ``"features-fmap"``: an fmap fitted on given features -> adjoint map.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import numpy as np

from geofmap import conversion, fmap, spectral
from geofmap._validation import check_choice, check_features_pair, check_positive_int
from geofmap.mesh import Mesh

__all__ = ["MatchResult", "WKSPipeline", "FeaturePipeline", "PIPELINES", "get_pipeline", "match"]


@dataclass(frozen=True, eq=False)
class MatchResult:
    """What a pipeline computed.

    Attributes
    ----------
    p2p_21 : (n2,) int array
        The final map: for each vertex of shape 2 a vertex of shape 1.
    fmap_12 : (k2, k1) float array or None
        The final functional map (None for ``features-nn``), in the bases given to ``run``.
    fmap_12_init : (k, k) float array or None
        The fitted map before refinement, likewise.
    p2p_21_init : (n2,) int array or None
        Its point-to-point map (the pipeline's conversion; for :class:`WKSPipeline` on
        unit-area bases, see there).
    descr1, descr2 : (n1, p), (n2, p) float arrays or None
        The descriptors or features used.
    timings : dict
        Seconds per step.
    """

    p2p_21: np.ndarray
    fmap_12: np.ndarray | None = None
    fmap_12_init: np.ndarray | None = None
    p2p_21_init: np.ndarray | None = None
    descr1: np.ndarray | None = None
    descr2: np.ndarray | None = None
    timings: dict = field(default_factory=dict)


def _check_bases(basis1, basis2, k):
    for name, b in (("basis1", basis1), ("basis2", basis2)):
        if not isinstance(b, spectral.SpectralBasis):
            raise TypeError(f"`{name}` must be a SpectralBasis, got {type(b).__name__}")
        if b.k < k:
            raise ValueError(f"`{name}` holds {b.k} eigenpairs but the pipeline needs {k}")


def unit_area(basis: spectral.SpectralBasis) -> spectral.SpectralBasis:
    """The same eigenbasis on the shape scaled to total area 1.

    Scaling a surface by ``r`` leaves the cotangent Laplacian unchanged and multiplies the
    mass matrix by ``r^2``, so with ``a = mass.sum()`` (the area) the unit-area basis is
    ``(evals * a, evecs * sqrt(a), mass / a)``: exactly what
    :func:`geofmap.spectral.laplacian_basis` gives on the scaled mesh, without a new
    eigensolve. A coefficient vector ``c`` in ``basis`` is ``c / sqrt(a)`` in the result.
    """
    a = float(basis.mass.sum())
    return spectral.SpectralBasis(basis.evals * a, basis.evecs * np.sqrt(a), basis.mass / a)


_P2P_METHODS = ("pullback", "adjoint")


@dataclass(frozen=True)
class WKSPipeline:
    """WKS descriptors -> fmap -> point-to-point map [-> ZoomOut].

    Every step runs on the unit-area versions of the two bases (:func:`unit_area`,
    ``unit_area=True``), as in the functional-map literature and pyFM, which area-normalise
    the meshes. That matters for shapes of different areas: the descriptors are
    normalised per shape, so the fitted map is close to orthogonal, while the eigenvalues,
    the multiplication and orientation operators and the map of the constant function
    scale with the area; the pullback conversion ``Phi1 C^T ~ Phi2`` (the one of ZoomOut)
    is consistent only for an orthogonal map between unit-area bases. The returned fmaps
    are expressed in the given bases (``C = sqrt(area2 / area1) C_unit``).

    Parameters
    ----------
    k : int, default=30
        Size of the fitted fmap.
    k_final : int or None, default=None
        ZoomOut target size, at least ``k``; ``None`` (or ``k``) skips ZoomOut.
    n_descr : int, default=100
        WKS energies.
    k_descr : int or None, default=128
        Eigenpairs the WKS is computed from (``None``: ``k``). The fmap size ``k`` is far
        too few: on FAUST_r, WKS from 30 eigenpairs raised the fitted map's error by 60 % and
        doubled the error after ZoomOut (``benchmarks/baseline_ablation.py``, ``docs/benchmarks.md``).
    lap_weight : float, default=0.05
        Laplacian commutativity ``||C L1 - L2 C||^2``; all weights are relative, through
        ``fit``'s ``normalize_weights`` with ``weight_norm='expected'``.
    orient_weight : float, default=1.0
        Orientation preservation (Ren et al. 2018).
    descr_comm_weight : float, default=1.0
        Descriptor commutativity (Nogneng & Ovsjanikov 2017).
    resolvent_weight : float, default=0.0
        Resolvent Laplacian commutativity (Ren et al. 2019).
    fix_constant : bool, default=True
        Constant functions map to constant functions (``fit``'s ``fix_constant``).
    unit_area : bool, default=True
        Work on unit-area bases (see above); ``False`` uses the given bases as they are.
    p2p_method : {'pullback', 'adjoint'}, default='pullback'
        The conversion of the fitted and of the ZoomOut map to ``p2p_21``
        (:func:`geofmap.conversion.fmap_to_p2p`). The fitted map is far from orthogonal,
        and the adjoint conversion of it was three times less accurate on FAUST_r.

    Notes
    -----
    The defaults follow the pipeline of pyFM's README (WKS of 100 energies from 128
    eigenpairs, unit-area shapes, descriptor preservation, commutativity and orientation
    terms of equal weight, a small Laplacian term, the constant function preserved,
    pullback conversion); ``lap_weight`` 0.05 with the standard mask stands for pyFM's 0.1
    with its resolvent mask and its extra division by the effective number of
    descriptors (about 2.2 on FAUST_r).
    """

    k: int = 30
    k_final: int | None = None
    n_descr: int = 100
    k_descr: int | None = 128
    lap_weight: float = 0.05
    orient_weight: float = 1.0
    descr_comm_weight: float = 1.0
    resolvent_weight: float = 0.0
    fix_constant: bool = True
    unit_area: bool = True
    p2p_method: str = "pullback"

    @property
    def basis_size(self) -> int:
        """Eigenpairs each shape needs."""
        return max(self.k, self.k_final or 0, self.k_descr or 0)

    def run(self, mesh1: Mesh, mesh2: Mesh, basis1, basis2, features1=None, features2=None,
            progress: bool = False) -> MatchResult:
        """Match shape 1 to shape 2 (``features1/2`` are ignored)."""
        k = check_positive_int(self.k, "k")
        k_descr = k if self.k_descr is None else check_positive_int(self.k_descr, "k_descr")
        if self.k_final is not None:
            check_positive_int(self.k_final, "k_final", minimum=k)
        check_choice(self.p2p_method, "p2p_method", _P2P_METHODS)
        _check_bases(basis1, basis2, self.basis_size)
        timings = {}
        t = time.perf_counter()
        u1, u2 = (unit_area(basis1), unit_area(basis2)) if self.unit_area else (basis1, basis2)
        # coefficients in the given bases = sqrt(area) x unit-area ones: C = s C_unit
        s = np.sqrt(float(basis2.mass.sum()) / float(basis1.mass.sum())) if self.unit_area else 1.0
        b1, b2 = u1.truncate(k), u2.truncate(k)
        d1 = spectral.normalize_descriptors(spectral.wks(u1.truncate(k_descr), n_energies=self.n_descr), u1)
        d2 = spectral.normalize_descriptors(spectral.wks(u2.truncate(k_descr), n_energies=self.n_descr), u2)
        timings["descriptors"] = time.perf_counter() - t
        t = time.perf_counter()
        c0 = fmap.fit(d1, d2, b1, b2, lap_weight=self.lap_weight, resolvent_weight=self.resolvent_weight,
                      descr_comm_weight=self.descr_comm_weight, orient_weight=self.orient_weight,
                      mesh1=mesh1, mesh2=mesh2, weight_norm="expected", fix_constant=self.fix_constant)
        timings["fmap"] = time.perf_counter() - t
        t = time.perf_counter()
        p0 = conversion.fmap_to_p2p(c0, b1, b2, method=self.p2p_method)
        timings["p2p"] = time.perf_counter() - t
        c, p = c0, p0
        if self.k_final is not None and self.k_final > k:
            t = time.perf_counter()
            c = conversion.zoomout(c0, u1, u2, k_final=self.k_final, progress=progress)
            p = conversion.fmap_to_p2p(c, u1, u2, method=self.p2p_method)
            timings["zoomout"] = time.perf_counter() - t
        return MatchResult(p, s * c, s * c0, p0, d1, d2, timings)


@dataclass(frozen=True)
class FeaturePipeline:
    """Point-to-point maps from given per-vertex features.

    Parameters
    ----------
    mode : {'nn', 'fmap'}, default='nn'
        ``'nn'``: nearest neighbours in feature space. ``'fmap'``: fit a ``k x k`` fmap on
        the features (Laplacian commutativity ``lap_weight``), then the adjoint map.
    k : int, default=30
    lap_weight : float, default=0.0
    """

    mode: str = "nn"
    k: int = 30
    lap_weight: float = 0.0

    @property
    def basis_size(self) -> int:
        """Eigenpairs each shape needs."""
        return self.k

    def run(self, mesh1: Mesh, mesh2: Mesh, basis1, basis2, features1=None, features2=None,
            progress: bool = False) -> MatchResult:
        """Match shape 1 to shape 2 from ``features1`` (n1, p) and ``features2`` (n2, p)."""
        check_choice(self.mode, "mode", ("nn", "fmap"))
        if features1 is None or features2 is None:
            raise ValueError(f"the features-{self.mode} pipeline needs `features1` and `features2`")
        check_features_pair(features1, features2, mesh1.n_vertices, mesh2.n_vertices)
        t = time.perf_counter()
        if self.mode == "nn":
            p = conversion.features_to_p2p(features1, features2)
            return MatchResult(p, descr1=features1, descr2=features2, timings={"nn": time.perf_counter() - t})
        _check_bases(basis1, basis2, self.k)
        b1, b2 = basis1.truncate(self.k), basis2.truncate(self.k)
        c = fmap.fit(features1, features2, b1, b2, lap_weight=self.lap_weight)
        p = conversion.fmap_to_p2p(c, b1, b2)
        return MatchResult(p, c, c, p, features1, features2, {"fmap + adjoint": time.perf_counter() - t})


PIPELINES = {
    "wks-fmap": WKSPipeline(k=30),
    "wks-zoomout": WKSPipeline(k=30, k_final=100),
    "features-nn": FeaturePipeline(mode="nn"),
    "features-fmap": FeaturePipeline(mode="fmap"),
}


def get_pipeline(name: str, **params):
    """A named pipeline, with hyperparameters overridden by ``params``."""
    if name not in PIPELINES:
        raise ValueError(f"`pipeline` must be one of {sorted(PIPELINES)}, got {name!r}")
    return replace(PIPELINES[name], **params)


def match(
    mesh1: Mesh,
    mesh2: Mesh,
    *,
    k: int = 30,
    k_final: int = 100,
    n_descr: int = 100,
    lap_weight: float = 0.05,
    orient_weight: float = 1.0,
    k_descr: int | None = 128,
    descr_comm_weight: float = 1.0,
    laplacian: str = "cotan",
    cache_dir=None,
    progress: bool = False,
):
    """Match two shapes end to end: bases, then :class:`WKSPipeline`.

    Parameters
    ----------
    mesh1, mesh2 : Mesh
        Shape 1 (source) and shape 2 (target).
    k : int, default=30
    k_final : int, default=100
        ZoomOut target; ``k_final == k`` skips ZoomOut.
    n_descr, lap_weight, orient_weight, k_descr, descr_comm_weight
        As in :class:`WKSPipeline`; ``k_descr`` is lowered to what a shape with few
        vertices holds (``n - 1`` eigenpairs) and raised to ``k_final`` where it is below
        (the bases hold ``k_final`` pairs anyway): here ``k_descr < k_final`` is not kept;
        build a :class:`WKSPipeline` for that.
    laplacian : {'cotan', 'robust'}, default='cotan'
    cache_dir : path, optional
        Eigenbasis cache (see :func:`geofmap.spectral.laplacian_basis`).
    progress : bool, default=False

    Returns
    -------
    basis1, basis2 : SpectralBasis
        ``pipe.basis_size`` eigenpairs of each shape (``max(k, k_final, k_descr)``).
    result : MatchResult
    """
    k = check_positive_int(k, "k")
    k_final = check_positive_int(k_final, "k_final", minimum=k)
    if k_descr is not None:
        k_descr = check_positive_int(k_descr, "k_descr")
        k_descr = max(min(k_descr, mesh1.n_vertices - 1, mesh2.n_vertices - 1), k_final)
    pipe = WKSPipeline(k=k, k_final=k_final if k_final > k else None, n_descr=n_descr, k_descr=k_descr,
                       lap_weight=lap_weight, orient_weight=orient_weight, descr_comm_weight=descr_comm_weight)
    t = time.perf_counter()
    n_basis = pipe.basis_size
    basis1 = spectral.laplacian_basis(mesh1, n_basis, laplacian=laplacian, cache_dir=cache_dir)
    basis2 = spectral.laplacian_basis(mesh2, n_basis, laplacian=laplacian, cache_dir=cache_dir)
    t_bases = time.perf_counter() - t
    result = pipe.run(mesh1, mesh2, basis1, basis2, progress=progress)
    result.timings["bases"] = t_bases
    return basis1, basis2, result
