"""Match the built-in shape pair step by step: what ``geofmap demo`` does, in code.

Run: ``python examples/match_demo_pair.py``
"""

import numpy as np

from geofmap import conversion, diagnostics, evaluation, fmap, spectral
from geofmap.shapes import demo_pair

# Shape 2 is shape 1 bent, rigidly moved and with its vertices shuffled; p2p_21_gt says,
# for each vertex of shape 2, which vertex of shape 1 it came from.
mesh1, mesh2, p2p_21_gt = demo_pair()

# Laplace-Beltrami eigenbases (L v = lambda M v, ascending, M-orthonormal)
basis1 = spectral.laplacian_basis(mesh1, 100)
basis2 = spectral.laplacian_basis(mesh2, 100)
b1, b2 = basis1.truncate(30), basis2.truncate(30)

# WKS descriptors, scaled to unit M-norm
descr1 = spectral.normalize_descriptors(spectral.wks(b1, n_energies=100), b1)
descr2 = spectral.normalize_descriptors(spectral.wks(b2, n_energies=100), b2)

# the functional map fmap_12 (k2 x k1): descriptor preservation + Laplacian commutativity
fmap_12 = fmap.fit(descr1, descr2, b1, b2, lap_weight=1e-3)

# the point-to-point map p2p_21 by the adjoint method, then ZoomOut to k = 100
p2p_21 = conversion.fmap_to_p2p(fmap_12, b1, b2)
fmap_12_zo = conversion.zoomout(fmap_12, basis1, basis2, k_final=100)
p2p_21_zo = conversion.fmap_to_p2p(fmap_12_zo, basis1, basis2)

print(diagnostics.diagnose(fmap_12, b1, b2, features1=descr1, features2=descr2))
for name, p2p in (("fmap + adjoint", p2p_21), ("+ ZoomOut", p2p_21_zo)):
    err = 100 * evaluation.geodesic_errors(mesh1, p2p, p2p_21_gt)
    print(f"{name:>15}: mean geodesic error x100 = {err.mean():.2f}, exact = {np.mean(p2p == p2p_21_gt):.1%}")
