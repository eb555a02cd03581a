"""geofmap: spectral bases, functional maps, conversions and map diagnostics.

``import geofmap`` loads NumPy and SciPy only. Submodules:

- :mod:`geofmap.mesh` (``Mesh``), :mod:`geofmap.io`, :mod:`geofmap.laplacian`
- :mod:`geofmap.spectral` (``SpectralBasis``, ``laplacian_basis``, HKS, WKS)
- :mod:`geofmap.fmap` (``fit``), :mod:`geofmap.conversion` (``p2p_to_fmap``,
  ``fmap_to_p2p``, soft maps, ``proper_fmap``, ``zoomout``, ``icp``)
- :mod:`geofmap.diagnostics`, :mod:`geofmap.evaluation`, :mod:`geofmap.datasets`,
  :mod:`geofmap.pipeline`, :mod:`geofmap.viz` (optional pyvista / matplotlib)
- :mod:`geofmap.shapes` (generated shapes and the demo pair)

Conventions: ``fmap_12`` is ``(k2, k1)`` and maps functions on shape 1 to shape 2;
``p2p_21`` is ``(n2,)`` and gives, for each vertex of shape 2, a vertex of shape 1;
``fmap_12 = Phi2^T M2 Phi1[p2p_21]``. Laplacians are positive semi-definite.
"""

from geofmap import conversion, datasets, diagnostics, evaluation, fmap, io, laplacian, mesh, pipeline, shapes, spectral
from geofmap.mesh import Mesh
from geofmap.spectral import SpectralBasis

__version__ = "0.1.0"

__all__ = [
    "Mesh",
    "SpectralBasis",
    "conversion",
    "datasets",
    "diagnostics",
    "evaluation",
    "fmap",
    "io",
    "laplacian",
    "mesh",
    "pipeline",
    "shapes",
    "spectral",
    "__version__",
]
