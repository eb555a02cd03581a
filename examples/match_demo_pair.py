"""Match the built-in shape pair step by step: what ``geofmap demo`` does, in code.

Run: ``python examples/match_demo_pair.py``. It prints the same diagnostics and the same
accuracy table as ``geofmap demo`` (whose steps are :func:`geofmap.pipeline.match` and
:class:`geofmap.pipeline.WKSPipeline` with their defaults), without the timings.
"""

import numpy as np

from geofmap import conversion, diagnostics, evaluation, fmap, spectral
from geofmap.pipeline import unit_area
from geofmap.shapes import demo_pair

# Shape 2 is shape 1 bent, rigidly moved and with its vertices shuffled; p2p_21_gt says,
# for each vertex of shape 2, which vertex of shape 1 it came from.
mesh1, mesh2, p2p_21_gt = demo_pair()

# Laplace-Beltrami eigenbases (L v = lambda M v, ascending, M-orthonormal): 128 eigenpairs,
# as many as the WKS below is computed from
basis1 = spectral.laplacian_basis(mesh1, 128)
basis2 = spectral.laplacian_basis(mesh2, 128)

# every step runs on the bases of the shapes scaled to total area 1 (no new eigensolve)
u1, u2 = unit_area(basis1), unit_area(basis2)
b1, b2 = u1.truncate(30), u2.truncate(30)

# WKS descriptors (100 energies from the 128 eigenpairs), scaled to unit M-norm
descr1 = spectral.normalize_descriptors(spectral.wks(u1, n_energies=100), u1)
descr2 = spectral.normalize_descriptors(spectral.wks(u2, n_energies=100), u2)

# the functional map fmap_12 (k2 x k1 = 30 x 30): descriptor preservation and commutativity,
# Laplacian commutativity, orientation preservation, constant functions kept constant
fmap_12 = fmap.fit(descr1, descr2, b1, b2, lap_weight=0.05, descr_comm_weight=1.0, orient_weight=1.0,
                   mesh1=mesh1, mesh2=mesh2, weight_norm="expected", fix_constant=True)

# the point-to-point map p2p_21 (n2,) by the pullback rule, then ZoomOut to k = 100
p2p_21 = conversion.fmap_to_p2p(fmap_12, b1, b2, method="pullback")
fmap_12_zo = conversion.zoomout(fmap_12, u1, u2, k_final=100)
p2p_21_zo = conversion.fmap_to_p2p(fmap_12_zo, u1, u2, method="pullback")

# the maps in the bases of the shapes as given: C = sqrt(area2 / area1) C_unit
s = np.sqrt(basis2.mass.sum() / basis1.mass.sum())
print("diagnostics of the fitted 30 x 30 fmap (WKS features):")
print(diagnostics.diagnose(s * fmap_12, basis1.truncate(30), basis2.truncate(30), features1=descr1, features2=descr2))
print("\ndiagnostics after ZoomOut to 100:")
print(diagnostics.diagnose(s * fmap_12_zo, basis1, basis2))

print("\naccuracy against the known ground truth (geodesic error on shape 1 / sqrt(area), x100):")
print(f"  {'map':<22} {'mean':>8} {'median':>8} {'exact':>8}")
for name, p2p in (("fitted fmap (pullback)", p2p_21), ("+ ZoomOut to 100", p2p_21_zo)):
    err = 100 * evaluation.geodesic_errors(mesh1, p2p, p2p_21_gt)
    print(f"  {name:<22} {err.mean():8.3f} {np.median(err):8.3f} {100 * np.mean(p2p == p2p_21_gt):7.1f}%")
