"""Grid over the WKS pipeline's fmap weights on FAUST_r *training* pairs.

Run from the repository root:

    .venv/bin/python benchmarks/tune_wks.py [--data ../shared/data]

Prints a markdown table: for each (lap_weight, orient_weight), the mean geodesic error x100
of the adjoint map of the fitted 30 x 30 fmap (WKS, 100 energies, normalised weights),
plain and symmetry-aware, on four fixed training pairs. The defaults of
``geofmap.pipeline.WKSPipeline`` come from this table; test pairs are never used.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import numpy as np

PAIRS = [("tr_reg_000", "tr_reg_011"), ("tr_reg_003", "tr_reg_047"), ("tr_reg_020", "tr_reg_065"),
         ("tr_reg_031", "tr_reg_052")]
GRID = [(0.0, 0.0), (10.0, 0.0), (30.0, 0.0), (100.0, 0.0), (30.0, 0.3), (30.0, 1.0), (30.0, 3.0), (100.0, 1.0)]


def main():
    from geofmap import conversion, datasets, evaluation, fmap, spectral

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    default = os.environ.get("GEOFMAP_DATA", str(Path(__file__).resolve().parents[2] / "shared" / "data"))
    ap.add_argument("--data", default=default)
    ap.add_argument("--cache-dir", default=None)
    args = ap.parse_args()
    root = Path(args.data) / "FAUST_r"
    if not root.is_dir():
        print(f"SKIPPED: {root} not found")
        return 0
    d = datasets.faust_r(root)
    names = sorted({n for p in PAIRS for n in p})
    bases = {n: spectral.laplacian_basis(d.mesh(n), 30, cache_dir=args.cache_dir) for n in names}
    descr = {n: spectral.normalize_descriptors(spectral.wks(bases[n], n_energies=100), bases[n]) for n in names}
    print("| lap_weight | orient_weight | mean err x100 | symmetric err x100 |")
    print("|---|---|---|---|")
    for lw, ow in GRID:
        errs, sym = [], []
        for a, b in PAIRS:
            c = fmap.fit(descr[a], descr[b], bases[a], bases[b], lap_weight=lw, orient_weight=ow,
                         mesh1=d.mesh(a), mesh2=d.mesh(b))
            p2p = conversion.fmap_to_p2p(c, bases[a], bases[b])
            errs.append(100 * evaluation.pair_errors(d, a, b, p2p).mean())
            sym.append(100 * evaluation.pair_errors(d, a, b, p2p, symmetric=True).mean())
        print(f"| {lw:g} | {ow:g} | {np.mean(errs):.1f} | {np.mean(sym):.1f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
