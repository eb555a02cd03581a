"""Grid over the WKS pipeline's fmap weights on FAUST_r *training* pairs.

Run from the repository root:

    .venv/bin/python benchmarks/tune_wks.py [--data ../shared/data]

Prints a markdown table (``--out`` also writes it): for each (lap_weight, orient_weight), the
mean geodesic error x100 of the adjoint map of the fitted 30 x 30 fmap (WKS, 100 energies from
the 30 fmap eigenpairs, raw bases, ``fmap.fit``'s other defaults), plain and symmetry-aware, on
four fixed training pairs; test pairs are never used. The former defaults of
``geofmap.pipeline.WKSPipeline`` (``lap_weight=30``, ``orient_weight=1``) came from this grid; the
current ones follow pyFM's recipe (``benchmarks/baseline_ablation.py``, docs/benchmarks.md).
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import _common as cm
import numpy as np

PAIRS = [("tr_reg_000", "tr_reg_011"), ("tr_reg_003", "tr_reg_047"), ("tr_reg_020", "tr_reg_065"),
         ("tr_reg_031", "tr_reg_052")]
GRID = [(0.0, 0.0), (10.0, 0.0), (30.0, 0.0), (100.0, 0.0), (30.0, 0.3), (30.0, 1.0), (30.0, 3.0), (100.0, 1.0)]


def main(argv=None):
    from geofmap import conversion, datasets, evaluation, fmap, spectral

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    default = os.environ.get("GEOFMAP_DATA", str(Path(__file__).resolve().parents[2] / "shared" / "data"))
    ap.add_argument("--data", default=default)
    ap.add_argument("--cache-dir", default=None)
    ap.add_argument("--out", default=None, help="also write the table here")
    args = ap.parse_args(argv)
    root = Path(args.data) / "FAUST_r"
    if not root.is_dir():
        print(f"SKIPPED: {root} not found")
        return 0
    d = datasets.faust_r(root)
    names = sorted({n for p in PAIRS for n in p})
    bases = {n: spectral.laplacian_basis(d.mesh(n), 30, cache_dir=args.cache_dir) for n in names}
    descr = {n: spectral.normalize_descriptors(spectral.wks(bases[n], n_energies=100), bases[n]) for n in names}
    rows = []
    for lw, ow in GRID:
        errs, sym = [], []
        for a, b in PAIRS:
            c = fmap.fit(descr[a], descr[b], bases[a], bases[b], lap_weight=lw, orient_weight=ow,
                         mesh1=d.mesh(a), mesh2=d.mesh(b))
            p2p = conversion.fmap_to_p2p(c, bases[a], bases[b])
            errs.append(100 * evaluation.pair_errors(d, a, b, p2p).mean())
            sym.append(100 * evaluation.pair_errors(d, a, b, p2p, symmetric=True).mean())
        rows.append([f"{lw:g}", f"{ow:g}", f"{np.mean(errs):.1f}", f"{np.mean(sym):.1f}"])
    lines = ["# tune_wks", "",
             "command: python benchmarks/tune_wks.py " + " ".join(sys.argv[1:] if argv is None else argv),
             cm.versions("numpy", "scipy"), "",
             "pairs: " + ", ".join(f"{a}-{b}" for a, b in PAIRS), "",
             cm.markdown_table(["lap_weight", "orient_weight", "mean err x100", "symmetric err x100"], rows)]
    cm.emit("\n".join(lines), args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
