"""The axiomatic matching pipeline: bases, WKS, fmap, adjoint map, ZoomOut.

One function, :func:`match`, used by ``geofmap demo``, ``geofmap match`` and the examples;
each step is a public function of the lower layers, so a script can run any part alone.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from geofmap import conversion, fmap, spectral
from geofmap._validation import check_positive_int
from geofmap.mesh import Mesh

__all__ = ["MatchResult", "match"]


@dataclass(frozen=True, eq=False)
class MatchResult:
    """Everything :func:`match` computed.

    Attributes
    ----------
    basis1, basis2 : SpectralBasis
        ``k_final`` (or ``k``) eigenpairs of each shape.
    fmap_12_init : (k, k) float array
        The fitted map, before refinement.
    p2p_21_init : (n2,) int array
        Its adjoint point-to-point map.
    fmap_12 : (k_final, k_final) float array
        After ZoomOut (equal to ``fmap_12_init`` when ``k_final == k``).
    p2p_21 : (n2,) int array
        The final point-to-point map: for each vertex of shape 2 a vertex of shape 1.
    descr1, descr2 : (n1, p), (n2, p) float arrays
        The WKS descriptors used.
    timings : dict
        Seconds per step.
    """

    basis1: spectral.SpectralBasis
    basis2: spectral.SpectralBasis
    fmap_12_init: np.ndarray
    p2p_21_init: np.ndarray
    fmap_12: np.ndarray
    p2p_21: np.ndarray
    descr1: np.ndarray
    descr2: np.ndarray
    timings: dict = field(default_factory=dict)


def match(
    mesh1: Mesh,
    mesh2: Mesh,
    *,
    k: int = 30,
    k_final: int = 100,
    n_descr: int = 100,
    lap_weight: float = 1e-3,
    orient_weight: float = 0.0,
    laplacian: str = "cotan",
    cache_dir=None,
    progress: bool = False,
) -> MatchResult:
    """Match two shapes: WKS descriptors -> fmap (k x k) -> adjoint map -> ZoomOut.

    Parameters
    ----------
    mesh1, mesh2 : Mesh
        Shape 1 (source) and shape 2 (target).
    k : int, default=30
        Size of the fitted functional map.
    k_final : int, default=100
        Size after ZoomOut; ``k_final == k`` skips ZoomOut.
    n_descr : int, default=100
        WKS energies (descriptor columns).
    lap_weight : float, default=1e-3
        Laplacian commutativity weight in :func:`geofmap.fmap.fit`.
    orient_weight : float, default=0.0
        Orientation-preservation weight (Ren et al. 2018).
    laplacian : {'cotan', 'robust'}, default='cotan'
    cache_dir : path, optional
        Eigenbasis cache (see :func:`geofmap.spectral.laplacian_basis`).
    progress : bool, default=False

    Returns
    -------
    result : MatchResult
    """
    k = check_positive_int(k, "k")
    k_final = check_positive_int(k_final, "k_final", minimum=k)
    timings = {}
    t = time.perf_counter()
    basis1 = spectral.laplacian_basis(mesh1, k_final, laplacian=laplacian, cache_dir=cache_dir)
    basis2 = spectral.laplacian_basis(mesh2, k_final, laplacian=laplacian, cache_dir=cache_dir)
    timings["bases"] = time.perf_counter() - t
    t = time.perf_counter()
    b1, b2 = basis1.truncate(k), basis2.truncate(k)
    descr1 = spectral.normalize_descriptors(spectral.wks(b1, n_energies=n_descr), b1)
    descr2 = spectral.normalize_descriptors(spectral.wks(b2, n_energies=n_descr), b2)
    timings["descriptors"] = time.perf_counter() - t
    t = time.perf_counter()
    fmap_init = fmap.fit(descr1, descr2, b1, b2, lap_weight=lap_weight, orient_weight=orient_weight,
                         mesh1=mesh1, mesh2=mesh2)
    timings["fmap"] = time.perf_counter() - t
    t = time.perf_counter()
    p2p_init = conversion.fmap_to_p2p(fmap_init, b1, b2)
    timings["adjoint p2p"] = time.perf_counter() - t
    t = time.perf_counter()
    if k_final > k:
        fmap_12 = conversion.zoomout(fmap_init, basis1, basis2, k_final=k_final, progress=progress)
        p2p_21 = conversion.fmap_to_p2p(fmap_12, basis1, basis2)
    else:
        fmap_12, p2p_21 = fmap_init, p2p_init
    timings["zoomout"] = time.perf_counter() - t
    return MatchResult(basis1, basis2, fmap_init, p2p_init, fmap_12, p2p_21, descr1, descr2, timings)
