"""Matching pipelines: named, configured steps from two shapes to ``p2p_21``.

Each pipeline is a frozen dataclass of hyperparameters (sklearn style) whose ``run``
method takes the two meshes, their eigenbases and optional per-vertex features, and
returns a :class:`MatchResult`. :func:`match` runs the default axiomatic pipeline end to
end; ``geofmap demo``, ``geofmap match`` and ``geofmap evaluate`` all call these.

Names (:data:`PIPELINES`, :func:`get_pipeline`):

- ``"wks-fmap"``: WKS descriptors -> fmap (``k x k``, Laplacian commutativity and
  orientation preservation) -> adjoint point-to-point map;
- ``"wks-zoomout"``: the same, then ZoomOut to ``k_final``;
- ``"features-nn"``: nearest neighbours in a given feature space;
- ``"features-fmap"``: an fmap fitted on given features -> adjoint map.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import numpy as np

from geofmap import conversion, fmap, spectral
from geofmap._validation import check_choice, check_positive_int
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
        The final functional map (None for ``features-nn``).
    fmap_12_init : (k, k) float array or None
        The fitted map before refinement.
    p2p_21_init : (n2,) int array or None
        Its adjoint map.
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


@dataclass(frozen=True)
class WKSPipeline:
    """WKS descriptors -> fmap -> adjoint map [-> ZoomOut].

    Parameters
    ----------
    k : int, default=30
        Size of the fitted fmap.
    k_final : int or None, default=None
        ZoomOut target size; ``None`` skips ZoomOut.
    n_descr : int, default=100
        WKS energies.
    lap_weight : float, default=30.0
        Laplacian commutativity, relative to the descriptor term (``fit``'s
        ``normalize_weights``); tuned on FAUST_r training pairs (``benchmarks/tune_wks.py``).
    orient_weight : float, default=1.0
        Orientation preservation (Ren et al. 2018), relative likewise.
    """

    k: int = 30
    k_final: int | None = None
    n_descr: int = 100
    lap_weight: float = 30.0
    orient_weight: float = 1.0

    @property
    def basis_size(self) -> int:
        """Eigenpairs each shape needs."""
        return max(self.k, self.k_final or 0)

    def run(self, mesh1: Mesh, mesh2: Mesh, basis1, basis2, features1=None, features2=None,
            progress: bool = False) -> MatchResult:
        """Match shape 1 to shape 2 (``features1/2`` are ignored)."""
        k = check_positive_int(self.k, "k")
        _check_bases(basis1, basis2, self.basis_size)
        timings = {}
        t = time.perf_counter()
        b1, b2 = basis1.truncate(k), basis2.truncate(k)
        d1 = spectral.normalize_descriptors(spectral.wks(b1, n_energies=self.n_descr), b1)
        d2 = spectral.normalize_descriptors(spectral.wks(b2, n_energies=self.n_descr), b2)
        timings["descriptors"] = time.perf_counter() - t
        t = time.perf_counter()
        c0 = fmap.fit(d1, d2, b1, b2, lap_weight=self.lap_weight, orient_weight=self.orient_weight,
                      mesh1=mesh1, mesh2=mesh2)
        timings["fmap"] = time.perf_counter() - t
        t = time.perf_counter()
        p0 = conversion.fmap_to_p2p(c0, b1, b2)
        timings["adjoint p2p"] = time.perf_counter() - t
        c, p = c0, p0
        if self.k_final is not None and self.k_final > k:
            t = time.perf_counter()
            c = conversion.zoomout(c0, basis1, basis2, k_final=self.k_final, progress=progress)
            p = conversion.fmap_to_p2p(c, basis1, basis2)
            timings["zoomout"] = time.perf_counter() - t
        return MatchResult(p, c, c0, p0, d1, d2, timings)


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
    lap_weight: float = 30.0,
    orient_weight: float = 1.0,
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
    n_descr, lap_weight, orient_weight
        As in :class:`WKSPipeline`.
    laplacian : {'cotan', 'robust'}, default='cotan'
    cache_dir : path, optional
        Eigenbasis cache (see :func:`geofmap.spectral.laplacian_basis`).
    progress : bool, default=False

    Returns
    -------
    basis1, basis2 : SpectralBasis
        ``max(k, k_final)`` eigenpairs of each shape.
    result : MatchResult
    """
    k = check_positive_int(k, "k")
    k_final = check_positive_int(k_final, "k_final", minimum=k)
    t = time.perf_counter()
    basis1 = spectral.laplacian_basis(mesh1, k_final, laplacian=laplacian, cache_dir=cache_dir)
    basis2 = spectral.laplacian_basis(mesh2, k_final, laplacian=laplacian, cache_dir=cache_dir)
    t_bases = time.perf_counter() - t
    pipe = WKSPipeline(k=k, k_final=k_final if k_final > k else None, n_descr=n_descr, lap_weight=lap_weight,
                       orient_weight=orient_weight)
    result = pipe.run(mesh1, mesh2, basis1, basis2, progress=progress)
    result.timings["bases"] = t_bases
    return basis1, basis2, result
